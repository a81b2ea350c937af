"""Wall time and peak memory of learning and planning, next to a naive FM² pipeline.

Prints, for a 2-D 1000x1000 grid and the paper's 3-D 150³ workspace at 1 cm:

- learn (5 demonstrations) + first plan,
- a new start to the goal already planned for, and one far from all experience,
- a new goal,
- one auto-learning update (adding one path) next to a full relearn,
- the naive pipeline: scikit-fmm distance from the demonstrations, then scikit-fmm
  travel time from the goal over the whole grid (both first order).

Each figure is the median of ``--repeats`` runs (after one warm-up run that compiles
the kernels). Peak memory is the largest resident set of this process, and the peak of
Python-tracked allocations during the 150³ learn + plan.

    python benchmarks/bench_core.py [--repeats 5] [--only 2d|3d] [--anisotropic A]

``--anisotropic A`` adds one direction-aware learn + plan (anisotropy A) on the same
grids, timed once, next to the isotropic figures.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
import tracemalloc

import numpy as np
import skfmm

from fml_drake import FastMarchingLearner, Grid


def _demos(rng, start, goal, lift, n=5, samples=150):
    demos = []
    t = np.linspace(0.0, 1.0, samples)[:, None]
    for _ in range(n):
        s = start + rng.normal(0, 0.02, start.shape)
        mid = 0.5 * (s + goal) + lift + rng.normal(0, 0.03, start.shape)
        demos.append((1 - t) ** 2 * s + 2 * t * (1 - t) * mid + t ** 2 * goal)
    return demos


def _median(function, repeats):
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        function()
        times.append(time.perf_counter() - begin)
    return statistics.median(times)


def scenario(name, grid, demos, start, new_start, new_goal, extra_path, sat, aoi, repeats, anisotropic=None):
    goal = np.mean([d[-1] for d in demos], axis=0)
    print(f"\n== {name}: grid {'x'.join(map(str, grid.shape))} ({grid.size / 1e6:.1f} M cells), "
          f"{len(demos)} demonstrations, sat {sat}, aoi {aoi}")

    def learn_and_plan():
        learner = FastMarchingLearner(grid, sat=sat, aoi=aoi, auto_learning=False)
        learner.learn(demos)
        learner.plan(start)
        return learner

    learn_and_plan()  # compile and warm caches
    rows = []
    t_learn_plan = _median(learn_and_plan, repeats)
    rows.append(("learn + first plan", t_learn_plan))

    def learn_only():
        FastMarchingLearner(grid, sat=sat, aoi=aoi).learn(demos)

    t_learn = _median(learn_only, repeats)
    rows.append(("  of which learn", t_learn))

    learner = learn_and_plan()
    rows.append(("new start, same goal", _median(lambda: learner.plan(new_start), repeats)))
    # a start in the far corner, away from all experience: the wave covers most of the grid
    far = grid.lower + 0.97 * (grid.upper - grid.lower)

    def far_start():
        fresh = learn_and_plan()
        begin = time.perf_counter()
        fresh.plan(far)
        return time.perf_counter() - begin

    rows.append(("a start far from all experience", statistics.median(far_start() for _ in range(max(1, min(repeats, 3))))))

    def new_goal_plan():
        fresh = learn_and_plan()
        begin = time.perf_counter()
        fresh.plan(start, goal=new_goal)
        return time.perf_counter() - begin

    new_goal_plan()
    rows.append(("new goal", statistics.median(new_goal_plan() for _ in range(repeats))))

    def update_once():
        fresh = FastMarchingLearner(grid, sat=sat, aoi=aoi).learn(demos)
        begin = time.perf_counter()
        fresh.add_path(extra_path, auto_learned=True)
        return time.perf_counter() - begin

    t_update = statistics.median(update_once() for _ in range(repeats))
    t_relearn = _median(lambda: FastMarchingLearner(grid, sat=sat, aoi=aoi).learn(demos + [extra_path]), repeats)
    rows.append(("one auto-learning update", t_update))
    rows.append(("  full relearn with that path", t_relearn))

    def naive():
        painted = np.zeros(grid.shape, dtype=bool)
        for demo in demos:
            grid.rasterize(demo, out=painted)
        phi = np.where(painted, -1.0, 1.0)
        distance = skfmm.distance(phi, dx=1.0, order=1)
        speed = sat + (1 - sat) * np.clip(1 - np.maximum(distance, 0) / (aoi + 1), 0, 1)
        goal_index = grid.to_index(goal)[0]
        axes = np.meshgrid(*[np.arange(n, dtype=float) for n in grid.shape], indexing="ij")
        phi_goal = np.sqrt(sum((a - g) ** 2 for a, g in zip(axes, goal_index))) - 1.0
        skfmm.travel_time(phi_goal, speed, dx=grid.resolution, order=1)

    naive()
    t_naive = _median(naive, max(1, min(repeats, 3)))
    rows.append(("naive: two scikit-fmm passes", t_naive))
    for label, seconds in rows:
        print(f"  {label:32s} {seconds * 1e3:9.1f} ms")
    print(f"  speed-up of learn + first plan over the naive pipeline: {t_naive / t_learn_plan:.1f}x")
    print(f"  auto-learning update / full relearn: {100 * t_update / t_relearn:.1f} %")
    if anisotropic:
        begin = time.perf_counter()
        learner = FastMarchingLearner(grid, sat=sat, aoi=aoi, auto_learning=False, anisotropy=anisotropic)
        learner.learn(demos)
        result = learner.plan(start)
        print(f"  direction-aware learn + first plan (a = {anisotropic:g}, once): "
              f"{time.perf_counter() - begin:.1f} s, path {result.length:.3f} long, kappa {result.kappa:.3f}")
        begin = time.perf_counter()
        learner.plan(new_start)
        print(f"  direction-aware new start, same goal: {(time.perf_counter() - begin) * 1e3:.1f} ms")
    tracemalloc.start()
    learn_and_plan()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"  peak traced allocation during learn + plan: {peak / 2**20:.0f} MiB")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", choices=["2d", "3d"])
    parser.add_argument("--anisotropic", type=float, default=None, metavar="A",
                        help="also time one direction-aware learn + plan with anisotropy A")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    if args.only in (None, "2d"):
        grid = Grid((0.0, 0.0), (1.0, 1.0), 0.001)
        start, goal = np.array([0.1, 0.2]), np.array([0.85, 0.7])
        demos = _demos(rng, start, goal, np.array([-0.2, 0.25]))
        scenario("2-D", grid, demos, start, np.array([0.15, 0.3]), np.array([0.8, 0.75]),
                 np.array([[0.5, 0.1], [0.85, 0.7]]), sat=0.1, aoi=25, repeats=args.repeats,
                 anisotropic=args.anisotropic)
    if args.only in (None, "3d"):
        grid = Grid((0.0, 0.0, 0.0), (1.5, 1.5, 1.5), 0.01)
        start, goal = np.array([0.30, 1.30, 1.10]), np.array([0.40, 0.78, 0.87])
        demos = _demos(rng, start, goal, np.array([0.0, 0.0, 0.2]))
        scenario("3-D", grid, demos, start, np.array([0.35, 1.2, 1.0]), np.array([0.45, 0.8, 0.9]),
                 np.array([[0.9, 0.9, 0.5], [0.4, 0.78, 0.87]]), sat=0.25, aoi=5, repeats=args.repeats,
                 anisotropic=args.anisotropic)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(f"\npeak resident memory of this process: {usage.ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
