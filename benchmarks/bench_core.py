"""Wall time and peak memory of learning and planning, next to the naive FM² pipeline.

Scenes:

- **3-D, the robot's scale**: a 150³ grid at 1 cm over a 1.5 m cube, a table top (the
  lowest 4 cm) and a 16 x 10 x 25 cm box standing on it as obstacles, 5 demonstrations
  1.2 m long that pass over the box; sat 0.25, aoi 5; isotropic FML and direction-aware
  FML (``--anisotropy``, default 4, the Drake layer's; 25 is LASA's);
- **2-D**: a 1000² grid at 1 mm, 5 demonstrations, no obstacles; sat 0.1, aoi 25.

Rows, each "learn + first plan" on a fresh learner (constructor with the obstacles,
``learn``, one ``plan``): a start on the demonstrations (the first one's start), a start
30 cm off them, the grid's far corner, a new goal 50 cm from the demonstrations' end (a
start on them); each beside the naive pipeline measured in the same run (scikit-fmm
distance from the painted demonstrations, then scikit-fmm travel time from the goal over
the whole grid, both first order) and the ratio naive / this. Then a new start to a
goal already planned for (near the demonstrations, and 30 cm off), and one auto-learning
update (``add_path``) beside a full relearn (``learn`` of every path on the same learner).

Every part runs in a process of its own, so its peak resident memory (printed) is its
own. Each row is run once untimed (which loads or compiles the kernels it uses), then
timed: min and median of ``--repeats`` runs.

    python benchmarks/bench_core.py [--repeats 3] [--only iso3d aniso3d iso2d] [--anisotropy 4]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

PARTS = ("iso3d", "aniso3d", "iso2d")


def _pose(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def robot_scene(seed: int = 0):
    """The 150³ scene: grid, obstacle cells, 5 demonstrations (metres)."""
    from fml_drake import Grid
    from fml_drake.obstacles import Box, occupancy

    grid = Grid((0.0, 0.0, 0.0), (1.5, 1.5, 1.5), 0.01)
    table = Box((1.5, 1.5, 0.04), _pose(0.75, 0.75, 0.02))
    box = Box((0.16, 0.10, 0.25), _pose(0.75, 0.70, 0.04 + 0.125))
    obstacles = occupancy(grid, [table, box])
    rng = np.random.default_rng(seed)
    start, goal, via = np.array([0.25, 0.35, 0.20]), np.array([1.20, 1.05, 0.18]), np.array([0.70, 0.72, 0.48])
    t = np.linspace(0.0, 1.0, 200)[:, None]
    demos = []
    for _ in range(5):
        s = start + rng.normal(0, 0.015, 3)
        g = goal + rng.normal(0, 0.005, 3)
        m = via + rng.normal(0, 0.02, 3)
        demos.append((1 - t) ** 2 * s + 2 * t * (1 - t) * m + t ** 2 * g)
    scene = dict(sat=0.25, aoi=5.0, off=np.array([0.0, 0.30, 0.0]), new_goal_shift=np.array([-0.30, 0.0, 0.40]),
                 extra_path=np.array([[0.9, 0.3, 0.6], [1.2, 1.05, 0.18]]), shapes=[table, box])
    return grid, obstacles, demos, scene


def plane_scene(seed: int = 0):
    """The 2-D 1000² scene (no obstacles)."""
    from fml_drake import Grid

    grid = Grid((0.0, 0.0), (1.0, 1.0), 0.001)
    rng = np.random.default_rng(seed)
    start, goal, lift = np.array([0.1, 0.2]), np.array([0.85, 0.7]), np.array([-0.2, 0.25])
    t = np.linspace(0.0, 1.0, 150)[:, None]
    demos = []
    for _ in range(5):
        s = start + rng.normal(0, 0.02, 2)
        m = 0.5 * (s + goal) + lift + rng.normal(0, 0.03, 2)
        demos.append((1 - t) ** 2 * s + 2 * t * (1 - t) * m + t ** 2 * goal)
    scene = dict(sat=0.1, aoi=25.0, off=np.array([0.0, 0.30]), new_goal_shift=np.array([-0.30, -0.40]),
                 extra_path=np.array([[0.5, 0.1], [0.85, 0.7]]))
    return grid, np.zeros(grid.shape, dtype=bool), demos, scene


def _scene(part):
    return plane_scene() if part.endswith("2d") else robot_scene()


def _timed(function, repeats, warm_up=True):
    """min and median seconds of ``repeats`` calls, after one untimed call (kernels, caches)."""
    if warm_up:
        function()
    times, result = [], None
    for _ in range(repeats):
        result = None  # the previous result is not kept alive while the next one is made
        begin = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - begin)
    return min(times), statistics.median(times), result


def _timed_second_plan(planned, start, goal, repeats):
    """min and median seconds of one new start's plan, each on a freshly planned learner."""
    planned().plan(start, goal=goal)  # kernels
    times, learner = [], None
    for _ in range(repeats):
        learner = None  # one learner alive at a time, so the part's peak memory is one learner's
        learner = planned()
        begin = time.perf_counter()
        learner.plan(start, goal=goal)
        times.append(time.perf_counter() - begin)
    return min(times), statistics.median(times), learner


def _peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def naive(part, repeats):
    """The naive two-pass scikit-fmm pipeline on the part's scene: median seconds."""
    import skfmm

    grid, _, demos, scene = _scene(part)
    goal = np.mean([d[-1] for d in demos], axis=0)

    def run():
        painted = np.zeros(grid.shape, dtype=bool)
        for demo in demos:
            grid.rasterize(demo, out=painted)
        distance = skfmm.distance(np.where(painted, -1.0, 1.0), dx=1.0, order=1)
        speed = scene["sat"] + (1 - scene["sat"]) * np.clip(1 - np.maximum(distance, 0) / (scene["aoi"] + 1), 0, 1)
        goal_index = grid.to_index(goal)[0]
        axes = np.meshgrid(*[np.arange(n, dtype=float) for n in grid.shape], indexing="ij")
        phi_goal = np.sqrt(sum((a - g) ** 2 for a, g in zip(axes, goal_index))) - 1.0
        skfmm.travel_time(phi_goal, speed, dx=grid.resolution, order=1)

    t_min, t_med, _ = _timed(run, repeats, warm_up=False)
    return {"min": t_min, "median": t_med, "peak_mib": _peak_mib()}


def _row(label, t_min, t_med, naive_median=None, extra=""):
    ratio = f"  naive/this {naive_median / t_med:6.1f}x" if naive_median else ""
    print(f"  {label:44s} min {t_min * 1e3:8.1f} ms  median {t_med * 1e3:8.1f} ms{ratio}  {extra}", flush=True)


def learner_part(part, repeats, anisotropy, naive_median):
    from fml_drake import FastMarchingLearner

    grid, obstacles, demos, scene = _scene(part)
    a = anisotropy if part.startswith("aniso") else 1.0
    sat, aoi = scene["sat"], scene["aoi"]
    goal = np.mean([d[-1] for d in demos], axis=0)
    on_demo = demos[0][0]
    off_demo = np.clip(on_demo + scene["off"], grid.lower, grid.upper)
    far = grid.lower + 0.97 * (grid.upper - grid.lower)
    new_goal = np.clip(goal + scene["new_goal_shift"], grid.lower, grid.upper)

    def fresh():
        return FastMarchingLearner(grid, sat=sat, aoi=aoi, anisotropy=a, auto_learning=False,
                                   obstacles=obstacles if obstacles.any() else None)

    def diagnosis(learner, start, goal_point):
        """Which branch served the query and how many fine cells it marched (after the timing)."""
        if learner.config.planner_for(grid.ndim) == "semi-lagrangian":
            return "[semi-Lagrangian, whole grid]"
        plan = learner._current_planner()._goal_planner(goal_point).plan(grid.to_index(start)[0])
        return f"[{plan.mode}, {plan.cells / 1e3:.0f} k cells]" if plan.cells else f"[{plan.mode}, kept wave]"

    kind = "isotropic" if a == 1.0 else f"direction-aware (a = {a:g}, {fresh()._direction_aware_scheme()})"
    print(f"\n== {'3-D' if grid.ndim == 3 else '2-D'}, {kind}: grid {'x'.join(map(str, grid.shape))} "
          f"({grid.size / 1e6:.1f} M cells), {len(demos)} demonstrations, sat {sat:g}, aoi {aoi:g}"
          f"{', table top and box' if obstacles.any() else ''}", flush=True)
    print(f"  naive pipeline (two scikit-fmm passes, measured before in its own process): "
          f"median {naive_median:.2f} s", flush=True)
    if scene.get("shapes"):
        from fml_drake.obstacles import occupancy  # lazy: only the 3-D part has shapes

        t_min, t_med, _ = _timed(lambda: occupancy(grid, scene["shapes"]), repeats)
        _row("obstacle cells from the table and box shapes (occupancy)", t_min, t_med)
    t_min, t_med, _ = _timed(lambda: fresh().learn(demos), repeats)
    _row("learn alone (constructor + learn)", t_min, t_med)
    rows = [("start on the demonstrations", on_demo, goal), ("start 30 cm off them", off_demo, goal),
            ("the grid's far corner", far, goal), ("new goal 50 cm from their end", on_demo, new_goal)]
    figures = {}
    for label, start, goal_point in rows:
        t_min, t_med, learner = _timed(lambda: _planned(fresh(), demos, start, goal_point), repeats)
        _row("learn + first plan: " + label, t_min, t_med, naive_median, diagnosis(learner, start, goal_point))
        figures[label] = t_med
    step = scene["off"] / np.linalg.norm(scene["off"])
    for label, start in (("near the demonstrations, 2.5 cm away" if grid.ndim == 3 else "near them, 25 mm away",
                          on_demo + 0.025 * step), ("30 cm off them", off_demo)):
        # each run is a start the learner has not seen: a fresh learner planned from the
        # demonstrations' start (untimed), then the new start (timed); a repeated start
        # would find the kept wave already marched to it
        t_min, t_med, planned = _timed_second_plan(lambda: _planned(fresh(), demos, on_demo, goal), start, goal,
                                                   repeats)
        _row("new start to the planned goal: " + label, t_min, t_med, None, diagnosis(planned, start, goal))
    # one auto-learning update against a full relearn, on the same learner
    updates, relearns = [], []
    for _ in range(repeats + 1):  # the first pair is a warm-up
        learner = fresh().learn(demos)
        begin = time.perf_counter()
        learner.add_path(scene["extra_path"], auto_learned=True)
        updates.append(time.perf_counter() - begin)
        paths = list(demos) + [scene["extra_path"]]
        begin = time.perf_counter()
        learner.learn(paths)
        relearns.append(time.perf_counter() - begin)
    update, relearn = statistics.median(updates[1:]), statistics.median(relearns[1:])
    print(f"  auto-learning update (add_path)              median {update * 1e3:8.1f} ms, full relearn "
          f"{relearn * 1e3:.1f} ms: {100 * update / relearn:.1f} %", flush=True)
    worst = max(figures.values())
    print(f"  worst learn + first plan {worst * 1e3:.0f} ms, naive/worst {naive_median / worst:.1f}x; "
          f"peak resident memory of this part's process: {_peak_mib():.0f} MiB", flush=True)


def _planned(learner, demos, start, goal):
    learner.learn(demos)
    learner.plan(start, goal=goal)
    return learner


def _child(args_list):
    """Run this script on one part in a fresh process; stream its output; return its last line."""
    command = [sys.executable, os.path.abspath(__file__)] + args_list
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    last = ""
    for line in process.stdout:
        if line.startswith("{"):
            last = line
        else:
            print(line, end="", flush=True)
    if process.wait() != 0:
        raise SystemExit(f"part {args_list} failed")
    return last


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", choices=PARTS, nargs="+")
    parser.add_argument("--anisotropy", type=float, default=4.0, metavar="A",
                        help="direction-aware FML's a (4: the Drake layer's default)")
    parser.add_argument("--naive", help=argparse.SUPPRESS)  # internal: one naive part
    parser.add_argument("--part", help=argparse.SUPPRESS)  # internal: one learner part
    parser.add_argument("--naive-median", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.naive:
        print(json.dumps(naive(args.naive, max(1, min(args.repeats, 2)))), flush=True)
        return
    if args.part:
        learner_part(args.part, args.repeats, args.anisotropy, args.naive_median)
        return
    load = os.getloadavg()
    print(f"bench_core: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start",
          flush=True)
    naive_of = {}
    for part in args.only or PARTS:
        scene = "2d" if part.endswith("2d") else "3d"
        if scene not in naive_of:
            print(f"\n.. naive pipeline on the {scene.upper()} scene", flush=True)
            result = json.loads(_child(["--naive", part, "--repeats", str(args.repeats)]))
            naive_of[scene] = result["median"]
            print(f"  naive: two scikit-fmm passes, min {result['min']:.2f} s, median {result['median']:.2f} s "
                  f"(peak resident memory {result['peak_mib']:.0f} MiB)", flush=True)
        _child(["--part", part, "--repeats", str(args.repeats), "--anisotropy", str(args.anisotropy),
                "--naive-median", repr(naive_of[scene])])
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end", flush=True)


if __name__ == "__main__":
    main()
