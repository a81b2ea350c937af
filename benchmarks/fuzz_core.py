"""Randomised cases against the core's promises: planning properties, bad inputs, damaged files.

    python benchmarks/fuzz_core.py [--cases 2000] [--seed 9] [--timeout 60] [--workers 1]

Each case is made from ``(seed, case number)`` alone, so a run is repeatable and one case
can be replayed (``--only K``). Three kinds of case:

- **scene** (60 %): a small random 2-D or 3-D maze with random demonstrations and
  queries, planned with a random planner (isotropic or direction-aware, every stencil);
  the properties of ``tests/planning_properties.py`` are checked: a path iff start and
  goal are face-connected, no segment crosses an obstacle cell (exact traversal), exact
  ends, the same path after other queries and after save -> load, incremental
  auto-learning equal to a full relearn;
- **input** (30 %): one public entry point (the constructor and every option, ``Grid``,
  ``learn``, ``add_path``, ``add_obstacles``, ``plan``, ``kappa``, ``trajectory``,
  ``arrival_time_field``, ``save``, the metrics) called with a random bad or edge value;
  it must either work, or raise its documented exception (``ValueError``, ``TypeError``,
  ``NoPathError``, ``OSError`` for paths) and leave the learner as it was; a value the
  constructor accepts must then plan without a crash;
- **file** (10 %): a saved experience, truncated, overwritten in places or with bytes
  flipped; ``load`` must give a working learner or ``ValueError`` naming the file, and
  close it.

Every case runs in a worker process with a time limit. It prints, last,
``N tried, C crashes, H hangs, S state-corruptions, P property-failures``: a crash is an
exception outside the contract, a hang a case over the time limit, a state corruption a
refused call that changed the learner, a property failure a broken promise.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fml_drake import FastMarchingLearner, Grid, NoPathError, metrics  # noqa: E402
from planning_properties import (  # noqa: E402
    check_scene,
    free_point,
    learner_state,
    planners_for,
    random_scene,
    same_state,
)

CRASH, HANG, CORRUPTION, PROPERTY, OK = "crash", "hang", "state-corruption", "property-failure", "ok"

# values a caller might pass where a number, a point, an array or a flag is expected
_EDGE_VALUES = [
    None, "0.1", b"x", float("nan"), float("inf"), -float("inf"), -1, 0, 1, 2, 1e-300, 1e-12, 1e-9, 0.5, 1e300,
    1e19, -1e19, 10**30, True, False, [], [1, 2, 3], (), object(), complex(1, 1), 2.5, np.float32(0.25),
    np.int64(3), np.array([]), np.zeros((0, 2)), np.full((2, 2), np.nan), np.array(["a", "b"]), {"a": 1},
]
_ALLOWED = (ValueError, TypeError, NoPathError)


def option_names() -> list[str]:
    """The learner's options (read from its configuration, or from older constructors)."""
    try:
        from fml_drake.config import option_names as names
    except ImportError:  # a build without FmlConfig: the constructor's keywords
        import inspect

        return [p for p in inspect.signature(FastMarchingLearner).parameters if p not in ("grid", "obstacles")]
    return names()


def _edge_value(rng):
    return _EDGE_VALUES[int(rng.integers(0, len(_EDGE_VALUES)))]


def _open_descriptors() -> int:
    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0


# -- scene cases ----------------------------------------------------------------------------
def _scene_case(rng):
    ndim = 2 if rng.random() < 0.67 else 3
    scene = random_scene(rng, ndim)
    names = planners_for(ndim)
    planner = names[int(rng.integers(0, len(names)))]
    failures = check_scene(scene, planner)
    if failures:
        return PROPERTY, f"{planner}, {ndim}-D: {failures[0]}"
    return OK, ""


# -- input cases ------------------------------------------------------------------------------
def _small_learner(rng, **options):
    grid = Grid((0.0, 0.0), (1.0, 1.0), 0.05)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[9:11, 5:15] = True
    learner = FastMarchingLearner(grid, obstacles=obstacles, **options)
    demo = np.array([[0.1, 0.2], [0.5, 0.8], [0.9, 0.2]])
    learner.learn([demo], times=[np.array([0.0, 1.0, 2.0])])
    return learner, demo


def _input_calls(rng, learner, demo):
    """(name, callable) pairs: one entry point with one bad or edge value."""
    v = _edge_value(rng)
    grid = learner.grid
    free = free_point(rng, grid, learner.obstacles)
    calls = [
        ("learn(v)", lambda: learner.learn(v)),
        ("learn([v])", lambda: learner.learn([v])),
        ("learn([demo, v])", lambda: learner.learn([demo, v])),
        ("learn(times=v)", lambda: learner.learn([demo], times=v)),
        ("learn(times=[v])", lambda: learner.learn([demo], times=[v])),
        ("add_path(v)", lambda: learner.add_path(v)),
        ("add_path(auto_learned=v)", lambda: learner.add_path(demo, auto_learned=v)),
        ("add_path(times=v)", lambda: learner.add_path(demo, times=v)),
        ("add_obstacles(v)", lambda: learner.add_obstacles(v)),
        ("add_obstacles(full of v)", lambda: learner.add_obstacles(np.full(grid.shape, v, dtype=object))),
        ("plan(v)", lambda: learner.plan(v)),
        ("plan(start, v)", lambda: learner.plan(free, v)),
        ("plan([v, x])", lambda: learner.plan([v, free[1]])),
        ("auto_learn(v)", lambda: learner.auto_learn(v)),
        ("kappa(v)", lambda: learner.kappa(v)),
        ("trajectory(v, 1)", lambda: learner.trajectory(v, 1.0)),
        ("trajectory(demo, v)", lambda: learner.trajectory(demo, v)),
        ("trajectory(follow=v)", lambda: learner.trajectory(demo, 1.0, follow=v)),
        ("arrival_time_field(v)", lambda: learner.arrival_time_field(v)),
        ("auto_learning = v", lambda: setattr(learner, "auto_learning", v)),
        ("kappa_threshold = v", lambda: setattr(learner, "kappa_threshold", v)),
        ("save(v)", lambda: learner.save(v) if not isinstance(v, (str, bytes)) else learner.save(os.path.join(
            tempfile.gettempdir(), "fml-fuzz-missing-dir", os.fsdecode(v) or "x"))),
        ("sea(v, demo)", lambda: metrics.sea(v, demo)),
        ("sea(demo * v, demo * v)", lambda: metrics.sea(demo * v, (demo + 0.01) * v)),
        ("quadrilateral_areas(v)", lambda: metrics.quadrilateral_areas(v, v, v, v)),
        ("resample_evenly(demo, v)", lambda: metrics.resample_evenly(demo, v)),
        ("dtw_distance(v, demo)", lambda: metrics.dtw_distance(v, demo)),
        ("frechet_distance(demo * v, demo)", lambda: metrics.frechet_distance(demo * v, demo)),
        ("vrmse_time_aligned(durations v)", lambda: metrics.vrmse_time_aligned(
            metrics.TimedPath([0.0, 1.0, 2.0], demo), metrics.TimedPath([0.0, v], demo[:2]))),
        ("vrmse_field(v)", lambda: metrics.vrmse_field(metrics.TimedPath([0.0, 1.0, 2.0], demo), v)),
        ("Grid(resolution=v)", lambda: Grid((0, 0), (1, 1), v)),
        ("Grid(lower=v)", lambda: Grid(v, (1, 1), 0.1)),
    ]
    return calls[int(rng.integers(0, len(calls)))], v


def _input_case(rng):
    if rng.random() < 0.3:
        # a constructor option: refused now, or served later
        name = option_names()[int(rng.integers(0, len(option_names())))]
        value = _edge_value(rng)
        try:
            learner, _ = _small_learner(rng, **{name: value})
        except (ValueError, TypeError):
            return OK, ""
        except Exception as error:
            return CRASH, f"FastMarchingLearner({name}={value!r}): {type(error).__name__}: {error}"
        try:
            learner.plan([0.1, 0.9], goal=[0.9, 0.1])
        except NoPathError:
            pass
        except Exception as error:
            return CRASH, f"{name}={value!r} accepted, then plan raised {type(error).__name__}: {error}"
        return OK, ""
    learner, demo = _small_learner(rng)
    (name, call), value = _input_calls(rng, learner, demo)
    before = learner_state(learner)
    try:
        call()
    except _ALLOWED + (OSError,) as error:
        if isinstance(error, OSError) and not name.startswith("save"):
            return CRASH, f"{name} with {value!r}: {type(error).__name__}: {error}"
        if not same_state(before, learner_state(learner)):
            return CORRUPTION, f"{name} with {value!r} raised {type(error).__name__} and changed the learner"
        return OK, ""
    except Exception as error:
        return CRASH, f"{name} with {value!r}: {type(error).__name__}: {error}"
    return OK, ""


# -- file cases -------------------------------------------------------------------------------
def _file_case(rng):
    learner, _ = _small_learner(rng, anisotropy=float(rng.choice([1.0, 4.0])))
    learner.add_path(np.array([[0.1, 0.9], [0.9, 0.9]]), auto_learned=True)
    with tempfile.TemporaryDirectory() as directory:
        file = os.path.join(directory, "experience.npz")
        learner.save(file)
        data = bytearray(Path(file).read_bytes())
        kind = int(rng.integers(0, 3))
        if kind == 0:
            data = data[: int(rng.integers(0, len(data)))]
        elif kind == 1:
            for _ in range(int(rng.integers(1, 12))):
                data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        else:
            start = int(rng.integers(0, len(data)))
            data[start:start + int(rng.integers(1, 64))] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
        Path(file).write_bytes(bytes(data))
        before = _open_descriptors()
        try:
            loaded = FastMarchingLearner.load(file)
        except ValueError as error:
            if file not in str(error):
                return CRASH, f"load's ValueError does not name the file: {error}"
            loaded = None
        except Exception as error:
            return CRASH, f"load of a damaged file (damage {kind}): {type(error).__name__}: {error}"
        if _open_descriptors() != before:
            return CRASH, "load left a file open"
        if loaded is not None:
            try:
                loaded.plan([0.1, 0.9], goal=[0.9, 0.1])
            except NoPathError:
                pass
            except Exception as error:
                return CRASH, f"a damaged file loaded, then plan raised {type(error).__name__}: {error}"
    return OK, ""


def run_case(seed: int, number: int):
    """Outcome of case ``number`` of the run ``seed``: (kind of case, outcome, detail)."""
    rng = np.random.default_rng([seed, number])
    draw = rng.random()
    kind = "scene" if draw < 0.6 else "input" if draw < 0.9 else "file"
    try:
        outcome, detail = {"scene": _scene_case, "input": _input_case, "file": _file_case}[kind](rng)
    except Exception as error:
        outcome, detail = CRASH, f"{type(error).__name__}: {error}\n{traceback.format_exc(limit=4)}"
    return kind, outcome, detail


# -- running -----------------------------------------------------------------------------------
def _worker(connection, seed):
    while True:
        number = connection.recv()
        if number is None:
            return
        connection.send(run_case(seed, number))


class _Worker:
    def __init__(self, context, seed):
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_worker, args=(child, seed), daemon=True)
        self.process.start()
        self.number = None
        self.started = 0.0

    def stop(self):
        if self.process.is_alive():
            self.process.kill()
        self.process.join()


def run(cases: int, seed: int, timeout: float = 60.0, workers: int = 1, only=None, progress=None) -> dict:
    """Run the cases; returns counts per outcome and the details of every failure.

    ``workers=0`` runs in this process (no time limit: a hang is not detected).
    """
    numbers = list(range(cases)) if only is None else list(only)
    results = {}
    if workers == 0:
        for number in numbers:
            results[number] = run_case(seed, number)
    else:
        context = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
        pool = [_Worker(context, seed) for _ in range(workers)]
        queue = list(reversed(numbers))
        try:
            while queue or any(w.number is not None for w in pool):
                for index, worker in enumerate(pool):
                    if worker.number is None and queue:
                        worker.number = queue.pop()
                        worker.started = time.monotonic()
                        worker.connection.send(worker.number)
                    elif worker.number is not None:
                        if worker.connection.poll(0.01):
                            results[worker.number] = worker.connection.recv()
                            worker.number = None
                        elif time.monotonic() - worker.started > timeout or not worker.process.is_alive():
                            died = not worker.process.is_alive()
                            results[worker.number] = ("?", CRASH if died else HANG,
                                                      "the worker died" if died else f"over {timeout:g} s")
                            worker.stop()
                            pool[index] = _Worker(context, seed)
                if progress and len(results) % 100 == 0 and results:
                    progress(len(results))
        finally:
            for worker in pool:
                if worker.process.is_alive():
                    worker.connection.send(None)
                worker.stop()
    counts = {outcome: 0 for outcome in (CRASH, HANG, CORRUPTION, PROPERTY, OK)}
    kinds = {}
    failures = []
    for number in sorted(results):
        kind, outcome, detail = results[number]
        counts[outcome] += 1
        kinds[kind] = kinds.get(kind, 0) + 1
        if outcome != OK:
            failures.append((number, kind, outcome, detail))
    return {"tried": len(results), "counts": counts, "kinds": kinds, "failures": failures}


def summary_line(report: dict) -> str:
    c = report["counts"]
    return (f"{report['tried']} tried, {c[CRASH]} crashes, {c[HANG]} hangs, "
            f"{c[CORRUPTION]} state-corruptions, {c[PROPERTY]} property-failures")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=9)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per case before it counts as a hang")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (0: in this process, no time limit)")
    parser.add_argument("--only", type=int, nargs="*", help="replay these case numbers")
    args = parser.parse_args(argv)
    begin = time.perf_counter()
    last = [begin]

    def progress(done):
        now = time.perf_counter()
        if now - last[0] > 20:
            print(f"  {done} cases, {now - begin:.0f} s", flush=True)
            last[0] = now

    report = run(args.cases, args.seed, args.timeout, args.workers, args.only, progress)
    for number, kind, outcome, detail in report["failures"][:20]:
        print(f"case {number} ({kind}): {outcome}: {detail}")
    kinds = ", ".join(f"{n} {k}" for k, n in sorted(report["kinds"].items()))
    print(f"seed {args.seed}: {kinds} cases in {time.perf_counter() - begin:.0f} s")
    print(summary_line(report))
    return 0 if report["counts"][OK] == report["tried"] else 1


if __name__ == "__main__":
    sys.exit(main())
