"""Compile the package's kernels ahead of a first run.

``python -m fml_drake._warm`` runs a small version of every kind of work the package does
— isotropic and direction-aware learning and planning in 2-D and 3-D, on the bounded
planner's branches (the exact wave, the experience region and its continuation, the
corridor), auto-learning, dynamic obstacles, the FM² map and the benchmark's distances — so
that numba compiles each kernel with the argument types a real run passes, and writes it to the on-disk cache
(see :mod:`fml_drake._jit`). A later process loads the machine code instead of
compiling it: the first ``fml-drake loop`` after an install then runs about as fast as
the second.

The editable install (``pip install -e .``) runs it once, after building, through the
project's build backend; ``fml-drake compile`` runs it by hand (after a wheel install,
or to fill the cache of another ``NUMBA_CACHE_DIR``). On a 2-core machine it takes 45 s
with an empty cache (every kernel, where one ``fml-drake loop`` compiles only its own
15-20 s worth) and 1-2 s with a full one; it changes nothing but the cache.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def _arc(lower, upper, n: int, bend: float) -> np.ndarray:
    """A bent segment from ``lower`` to ``upper`` (n points)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    side = np.zeros_like(lower)
    side[1] = bend
    return lower + s * (upper - lower) + np.sin(np.pi * s) * side


def _exercise(ndim: int, anisotropy: float) -> None:
    # lazy: the command line imports this module to build its parser; the kernels load only when they run
    from fml_drake.grid import Grid
    from fml_drake.learning import FastMarchingLearner

    size = 0.3 if ndim == 3 else 1.0
    grid = Grid(lower=np.zeros(ndim), upper=np.full(ndim, size), resolution=size / 30)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[(slice(12, 16),) * ndim] = True  # a box in the middle
    start = np.full(ndim, 0.1 * size)
    goal = np.full(ndim, 0.9 * size)
    demos = [_arc(start + o * size, goal, 25, 0.15 * size) for o in (0.0, 0.03, -0.03)]
    off_start = start.copy()
    off_start[0] = 0.85 * size
    for exact_budget in (300_000, 0):  # the exact wave; then the region, its continuation, the corridor
        learner = FastMarchingLearner(grid, sat=0.25, aoi=3, anisotropy=anisotropy, obstacles=obstacles,
                                      exact_budget=exact_budget)
        learner.learn(demos, times=[np.linspace(0.0, 2.0, len(d)) for d in demos])
        learner.plan(start, goal)
        result = learner.auto_learn(learner.plan(off_start, goal))
        learner.kappa(result.path)
        learner.trajectory(result.path, max_speed=0.2)
        wall = np.zeros(grid.shape, dtype=bool)
        wall[(slice(20, 22),) + (slice(0, 8),) * (ndim - 1)] = True
        learner.add_obstacles(wall)
        learner.plan(off_start, goal)
        learner.set_dynamic_obstacles(np.roll(wall, -3, axis=0))  # a block that moves: the repair's kernels
        learner.plan(off_start, goal)


def _exercise_maps() -> None:
    # lazy: the command line imports this module to build its parser; the kernels load only when they run
    from fml_drake.fm2 import fm2_velocity_map
    from fml_drake.metrics import dtw_distance, frechet_distance

    for ndim in (2, 3):
        occupancy = np.zeros((20,) * ndim, dtype=bool)
        occupancy[(slice(8, 12),) * ndim] = True
        fm2_velocity_map(occupancy, aoi=4)
        a = _arc(np.zeros(ndim), np.ones(ndim), 30, 0.2)
        b = _arc(np.zeros(ndim), np.ones(ndim), 40, 0.1)
        dtw_distance(a, b)
        frechet_distance(a, b)


def compile_kernels(out=sys.stderr) -> float:
    """Compile (or load) every kernel, a line on ``out`` per stage; returns the seconds it took."""
    # lazy: the command line imports this module to build its parser; the kernels load only when they run
    from fml_drake._jit import cache_location

    stages = [(f"{ndim}-D {'isotropic' if anisotropy == 1.0 else 'direction-aware'} learning and planning",
               lambda ndim=ndim, anisotropy=anisotropy: _exercise(ndim, anisotropy))
              for ndim in (3, 2) for anisotropy in (1.0, 25.0)]
    stages.append(("FM² maps and trajectory distances", _exercise_maps))
    began = time.perf_counter()
    for number, (name, stage) in enumerate(stages, 1):
        stage_began = time.perf_counter()
        stage()
        print(f"fml_drake: [{number}/{len(stages)}] {name} ({time.perf_counter() - stage_began:.1f} s)",
              file=out, flush=True)
    seconds = time.perf_counter() - began
    print(f"fml_drake: kernels ready in {cache_location()} ({seconds:.1f} s)", file=out, flush=True)
    return seconds


def add_arguments(parser) -> None:
    """``fml-drake compile``: no options; ``NUMBA_CACHE_DIR`` chooses another cache folder."""
    # lazy: the command line imports this module to build its parser; the kernels load only when they run
    from fml_drake._jit import cache_location

    parser.epilog = (f"Compiles every kernel once (about a minute) and writes it to {cache_location()} "
                     "(NUMBA_CACHE_DIR overrides the folder). An editable install does this by itself; "
                     "run it after a wheel install or a numba upgrade.")


def run(args=None) -> int:
    compile_kernels()
    return 0


if __name__ == "__main__":
    sys.exit(run())
