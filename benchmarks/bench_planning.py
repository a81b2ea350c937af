"""Bounded-cost planning (fml_drake.eikonal) at the robot's scale, next to the naive FM² pipeline.

The scene: a 150³ grid at 1 cm over a 1.5 m cube, a table top (the lowest 4 cm) and a
16 x 10 x 25 cm box standing on it as obstacles, 5 demonstrations 1.2 m long that pass
over the box (sat 0.25, aoi 5). F is built by today's ``FastMarchingLearner(...).learn``;
the planner is :class:`fml_drake.eikonal.BoundedPlanner` driven from the learner's
``velocity_map`` (and, direction-aware, from ``tube`` and ``anisotropic.tangent_field``).

Rows, each "learn + first plan" (a fresh learner and planner):

- a start on the demonstrations (the first demonstration's start);
- a start 30 cm off them;
- the grid's far corner;
- a new goal 50 cm from the demonstrations' end (start on the demonstrations);

then a new start to the planned goal, and the naive pipeline in the same run: scikit-fmm
distance from the painted demonstrations, then scikit-fmm travel time from the goal over
the whole grid (both first order). With ``--anisotropic A`` the same rows for
direction-aware FML (anisotropy A). The 2-D rows use a 1000² grid (sat 0.1, aoi 25).

Figures are min and median over ``--repeats`` runs after a warm-up that compiles the
kernels. Peak memory is the process's largest resident set (run one part alone with
``--only`` to read that part's own peak).

    python benchmarks/bench_planning.py [--repeats 3] [--only iso3d|aniso3d|iso2d] [--anisotropic 10]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

from fml_drake import FastMarchingLearner, Grid
from fml_drake import anisotropic
from fml_drake import eikonal
from fml_drake.obstacles import Box, occupancy


def _pose(x, y, z):
    X = np.eye(4)
    X[:3, 3] = (x, y, z)
    return X


def robot_scene(resolution: float = 0.01, seed: int = 0):
    """The issue's 150³ scene: grid, obstacle cells, 5 demonstrations (world units, metres)."""
    grid = Grid((0.0, 0.0, 0.0), (1.5, 1.5, 1.5), resolution)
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
    return grid, obstacles, demos


def plane_scene(seed: int = 0):
    """The 2-D 1000² scene of ``bench_core.py`` (no obstacles)."""
    grid = Grid((0.0, 0.0), (1.0, 1.0), 0.001)
    rng = np.random.default_rng(seed)
    start, goal, lift = np.array([0.1, 0.2]), np.array([0.85, 0.7]), np.array([-0.2, 0.25])
    t = np.linspace(0.0, 1.0, 150)[:, None]
    demos = []
    for _ in range(5):
        s = start + rng.normal(0, 0.02, 2)
        m = 0.5 * (s + goal) + lift + rng.normal(0, 0.03, 2)
        demos.append((1 - t) ** 2 * s + 2 * t * (1 - t) * m + t ** 2 * goal)
    return grid, np.zeros(grid.shape, dtype=bool), demos


def _learn(grid, obstacles, demos, sat, aoi):
    learner = FastMarchingLearner(grid, sat=sat, aoi=aoi, auto_learning=False,
                                  obstacles=obstacles if obstacles.any() else None)
    return learner.learn(demos)


def _planner(learner, goal, anisotropy):
    grid = learner.grid
    speed = np.asarray(learner.velocity_map)
    goal_index = grid.to_index(goal)[0]
    if anisotropy <= 1.0:
        return eikonal.BoundedPlanner(speed, grid.resolution, goal_index)
    tube = np.asarray(learner.tube) & (speed > 0)
    tangents = anisotropic.tangent_field(grid, learner.experience.paths, tube, k=learner.tangent_neighbours)
    cells = np.flatnonzero(tube.reshape(-1))
    dual = eikonal.direction_metric_dual(speed.reshape(-1)[cells], tangents.reshape(-1, grid.ndim)[cells], anisotropy)
    return eikonal.BoundedPlanner(speed, grid.resolution, goal_index, aniso_cells=cells, aniso_dual=dual)


def _naive(grid, demos, goal, sat, aoi):
    import skfmm

    painted = np.zeros(grid.shape, dtype=bool)
    for demo in demos:
        grid.rasterize(demo, out=painted)
    distance = skfmm.distance(np.where(painted, -1.0, 1.0), dx=1.0, order=1)
    speed = sat + (1 - sat) * np.clip(1 - np.maximum(distance, 0) / (aoi + 1), 0, 1)
    goal_index = grid.to_index(goal)[0]
    axes = np.meshgrid(*[np.arange(n, dtype=float) for n in grid.shape], indexing="ij")
    phi_goal = np.sqrt(sum((a - g) ** 2 for a, g in zip(axes, goal_index))) - 1.0
    skfmm.travel_time(phi_goal, speed, dx=grid.resolution, order=1)


def _timed(function, repeats):
    times, result = [], None
    for _ in range(repeats):
        begin = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - begin)
    return min(times), statistics.median(times), result


def _row(label, t_min, t_median, naive=None, extra=""):
    ratio = f"  naive/this {naive / t_median:5.1f}x" if naive else ""
    print(f"  {label:40s} min {t_min * 1e3:8.1f} ms  median {t_median * 1e3:8.1f} ms{ratio}  {extra}", flush=True)


def scenario(name, grid, obstacles, demos, sat, aoi, off, new_goal_shift, anisotropy, repeats):
    goal = np.mean([d[-1] for d in demos], axis=0)
    on_demo = demos[0][0]
    off_demo = np.clip(on_demo + off, grid.lower, grid.upper)
    far = grid.lower + 0.97 * (grid.upper - grid.lower)
    new_goal = np.clip(goal + new_goal_shift, grid.lower, grid.upper)
    kind = "isotropic" if anisotropy <= 1.0 else f"direction-aware (a = {anisotropy:g})"
    print(f"\n== {name}, {kind}: grid {'x'.join(map(str, grid.shape))} ({grid.size / 1e6:.1f} M cells), "
          f"{len(demos)} demonstrations, sat {sat}, aoi {aoi}", flush=True)
    naive_min, naive_median, _ = _timed(lambda: _naive(grid, demos, goal, sat, aoi), max(1, min(repeats, 2)))

    def first_plan(start, goal_point):
        learner = _learn(grid, obstacles, demos, sat, aoi)
        planner = _planner(learner, goal_point, anisotropy)
        return planner, planner.plan(grid.to_index(start)[0])

    first_plan(on_demo, goal)  # compile and warm caches
    t_min, t_med, _ = _timed(lambda: _learn(grid, obstacles, demos, sat, aoi), repeats)
    _row("learn (today's learner, F only)", t_min, t_med)
    rows = [("start on the demonstrations", on_demo, goal), ("start 30 cm off them", off_demo, goal),
            ("the far corner", far, goal), ("new goal 50 cm from their end", on_demo, new_goal)]
    planner = None
    for label, start, goal_point in rows:
        t_min, t_med, (planner_here, plan) = _timed(lambda: first_plan(start, goal_point), repeats)
        if planner is None:
            planner = planner_here
        _row("learn + first plan: " + label, t_min, t_med, naive_median,
             f"[{plan.mode}, {plan.cells} cells]")
    # a new start to the goal already planned for (a start near the demonstrations)
    new_start = grid.to_index(on_demo + 0.5 * off / np.linalg.norm(off) * 0.05)[0]
    t_min, t_med, plan = _timed(lambda: planner.plan(new_start), repeats)
    _row("new start, same goal (near the demos)", t_min, t_med, None, f"[{plan.mode}]")
    t_min, t_med, plan = _timed(lambda: planner.plan(grid.to_index(off_demo)[0]), repeats)
    _row("new start, same goal (30 cm off)", t_min, t_med, None, f"[{plan.mode}, {plan.cells} cells]")
    _row("naive: two scikit-fmm passes", naive_min, naive_median)


def auto_learning(name, grid, obstacles, demos, sat, aoi, extra_path, repeats):
    def update_once():
        learner = _learn(grid, obstacles, demos, sat, aoi)
        begin = time.perf_counter()
        learner.add_path(extra_path, auto_learned=True)
        return time.perf_counter() - begin

    updates = [update_once() for _ in range(repeats)]
    t_min, t_med, _ = _timed(lambda: _learn(grid, obstacles, demos + [extra_path], sat, aoi), repeats)
    print(f"  auto-learning update (today's learner): median {statistics.median(updates) * 1e3:.1f} ms, "
          f"full relearn {t_med * 1e3:.1f} ms: {100 * statistics.median(updates) / t_med:.1f} %", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", choices=["iso3d", "aniso3d", "iso2d"], action="append")
    parser.add_argument("--anisotropic", type=float, default=10.0, metavar="A")
    args = parser.parse_args()
    parts = args.only or ["iso3d", "aniso3d", "iso2d"]
    if "iso3d" in parts or "aniso3d" in parts:
        grid, obstacles, demos = robot_scene()
        common = dict(sat=0.25, aoi=5, off=np.array([0.0, 0.30, 0.0]), new_goal_shift=np.array([-0.30, 0.0, 0.40]))
        if "iso3d" in parts:
            scenario("3-D robot scene", grid, obstacles, demos, anisotropy=1.0, repeats=args.repeats, **common)
            auto_learning("3-D", grid, obstacles, demos, 0.25, 5,
                          np.array([[0.9, 0.3, 0.6], [1.2, 1.05, 0.18]]), args.repeats)
        if "aniso3d" in parts:
            scenario("3-D robot scene", grid, obstacles, demos, anisotropy=args.anisotropic, repeats=args.repeats,
                     **common)
    if "iso2d" in parts:
        grid, obstacles, demos = plane_scene()
        common = dict(sat=0.1, aoi=25, off=np.array([0.0, 0.30]), new_goal_shift=np.array([-0.30, -0.40]))
        scenario("2-D", grid, obstacles, demos, anisotropy=1.0, repeats=args.repeats, **common)
        auto_learning("2-D", grid, obstacles, demos, 0.1, 25, np.array([[0.5, 0.1], [0.85, 0.7]]), args.repeats)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(f"\npeak resident memory of this process: {usage.ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
