"""Direction-aware against isotropic FML in 3-D, beside DMP and ProMP.

Two sets of 3-D demonstrations:

- **lasa-3d**: the LASA shapes lifted onto a curved surface: each demonstration's points
  (x, y), scaled so the shape's larger side is 1, get z = 0.3 sin(s), s the arc length
  from its start in the same unit; the grid is 150 cells along the lifted shapes' largest
  side (plus a margin of 5 % a side), in millimetres of the original shape;
- **experiments**: the five experiments' taught moves (simulated kinesthetic teaching in
  Drake, as ``fml-drake experiment`` teaches them; experiments 1 and 3 share theirs),
  their workcell grid (1 cm), obstacles and learner settings.

Each method reproduces from every demonstration's start: to the shapes' goal (the mean of
their ends) on lasa-3d, to the move's own end on the experiments (their moves end apart,
up to 0.4 m from one another); a reproduction is scored against
the demonstration it starts from, both resampled evenly in arc length to the
demonstration's number of points: DTW per point (the DTW cost over the points) and the
discrete Fréchet distance, mm. FML runs isotropic (a = 1) and direction-aware with the
same sat and aoi (``--anisotropy``); no auto-learning (every reproduction on the map of
the demonstrations alone). κ is the mean F along the FML path from the task's start
to its goal (experiments, on the map as taught) and over the reproductions.

    python benchmarks/direction_3d.py [--set lasa-3d experiments] [--shapes N] [--anisotropy 4]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fml_drake import FastMarchingLearner, Grid
from fml_drake.bench import data as lasa_data
from fml_drake.bench import methods as lasa_methods
from fml_drake import metrics

METHODS = ("fml", "fml-dir", "dmp", "promp")


def _scores(demo_mm: np.ndarray, reproduction_mm: np.ndarray) -> tuple[float, float]:
    even, paired = metrics.resample_for_sea(demo_mm, reproduction_mm)
    return metrics.dtw_distance(even, paired) / len(even), metrics.frechet_distance(even, paired)


def _shape_of(name, paths_mm, times):
    demos = []
    for positions, t in zip(paths_mm, times):
        t = np.asarray(t, dtype=float) - t[0]
        velocities = np.gradient(positions, t, axis=0)
        demos.append(lasa_data.Demonstration(times=t, positions=positions, velocities=velocities))
    return lasa_data.Shape(name=name, demonstrations=tuple(demos), dt=float(np.mean(np.diff(demos[0].times))))


def _fml(grid, obstacles, paths, goals, starts, anisotropy, **options):
    learner = FastMarchingLearner(grid, obstacles=obstacles, anisotropy=anisotropy, auto_learning=False, **options)
    learner.learn(paths)
    out = []
    for start, goal in zip(starts, goals):
        result = learner.plan(start, goal=goal)
        out.append((result.path, result.kappa))
    return learner, out


def _peers(shape, goals, subsample=10):
    """DMP and ProMP reproductions from each demonstration's start to its goal, with the LASA
    harness' settings (``lasa_methods.DmpMethod``, ``lasa_methods.PrompMethod``): a DMP of the mean of the
    demonstrations' weights; a ProMP of all of them conditioned on the start and the goal, fitted
    on every ``subsample``-th sample (its fit stalls on 20 samples a demonstration)."""
    from movement_primitives.dmp import DMP
    from movement_primitives.promp import ProMP

    demos = shape.demonstrations
    n_dims = demos[0].positions.shape[1]
    dmp_method, promp_method = lasa_methods.DmpMethod(), lasa_methods.PrompMethod(subsample=subsample)
    weights = []
    for demo in demos:
        dmp = DMP(n_dims=n_dims, execution_time=1.0, dt=1.0 / (demo.times.size - 1),
                  n_weights_per_dim=dmp_method.n_weights_per_dim)
        dmp.imitate(demo.times / demo.duration, demo.positions)
        weights.append(dmp.get_weights())
    phases = np.array([d.times[::subsample] / d.duration for d in demos])
    promp = ProMP(n_dims=n_dims, n_weights_per_dim=promp_method.n_weights_per_dim)
    promp.imitate(phases, np.array([d.positions[::subsample] for d in demos]))
    tight = np.eye(n_dims) * 1e-6
    out = {"dmp": [], "promp": []}
    for demo, goal in zip(demos, goals):
        n = demo.times.size
        dmp = DMP(n_dims=n_dims, execution_time=1.0, dt=1.0 / (n - 1), n_weights_per_dim=dmp_method.n_weights_per_dim)
        dmp.set_weights(np.mean(weights, axis=0))
        dmp.execution_time_, dmp.dt_ = demo.duration, demo.duration / (n - 1)
        dmp.configure(start_y=demo.positions[0], goal_y=goal)
        out["dmp"].append(np.asarray(dmp.open_loop()[1]))
        conditioned = promp.condition_position(demo.positions[0], y_cov=tight, t=0.0, t_max=1.0)
        conditioned = conditioned.condition_position(goal, y_cov=tight, t=1.0, t_max=1.0)
        out["promp"].append(conditioned.mean_trajectory(np.linspace(0.0, 1.0, n)))
    return out


def lasa_3d(names, anisotropy, sat, aoi):
    """Rows (set, case, method, dtw, frechet, kappa) of the lifted LASA shapes."""
    rows = []
    for number, name in enumerate(names, start=1):
        began = time.perf_counter()
        shape = lasa_data.load_shape(name)
        low, high = shape.bounds()
        scale = float(np.max(high - low))  # mm per unit
        lifted = []
        for demo in shape.demonstrations:
            xy = demo.positions
            s = metrics.arc_length(xy) / scale
            lifted.append(np.column_stack([xy, 0.3 * scale * np.sin(s)]))
        points = np.concatenate(lifted)
        lo, hi = points.min(axis=0), points.max(axis=0)
        margin = 0.05 * float(np.max(hi - lo))
        resolution = (float(np.max(hi - lo)) + 2 * margin) / 150.0
        grid = Grid(lo - margin, hi + margin, resolution)
        shape3 = _shape_of(name, lifted, [d.times for d in shape.demonstrations])
        goal = shape3.goal
        starts = [d[0] for d in lifted]
        for method, a in (("fml", 1.0), ("fml-dir", anisotropy)):
            _, results = _fml(grid, None, lifted, [goal] * len(starts), starts, a, sat=sat, aoi=aoi)
            for demo, (path, kappa) in zip(lifted, results):
                rows.append(("lasa-3d", name, method, *_scores(demo, path), kappa))
        for method, paths in _peers(shape3, [goal] * len(lifted)).items():
            for demo, path in zip(lifted, paths):
                rows.append(("lasa-3d", name, method, *_scores(demo, path), float("nan")))
        print(f"  [{number}/{len(names)}] {name}: grid {'x'.join(map(str, grid.shape))} at {resolution:.2f} mm, "
              f"{time.perf_counter() - began:.1f} s", flush=True)
    return rows


def experiments(anisotropy):
    """Rows of the five experiments' taught moves (teaching in Drake)."""
    from fml_drake.systems.runs.experiments import EXPERIMENTS, teaching_key
    from fml_drake.systems.runs.pipeline import obstacle_aoi_for
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.teaching.kinesthetic import teach_task

    rows, taught_by_key = [], {}
    for number in sorted(EXPERIMENTS):
        began = time.perf_counter()
        workcell = make_workcell(EXPERIMENTS[number].scenario)
        key = teaching_key(workcell.scenario)
        if key not in taught_by_key:
            taught_by_key[key] = teach_task(workcell)
            print(f"    taught in {taught_by_key[key].seconds:.1f} s", flush=True)
        taught = taught_by_key[key]
        paths = taught.demonstrations.in_world()
        times = taught.demonstrations.times
        config, margin = workcell.scenario.learner, workcell.scenario.workspace.eq7_margin
        options = dict(sat=config.sat, aoi=config.aoi,
                       obstacle_aoi=obstacle_aoi_for(workcell.all_obstacles, config.sat, margin))
        task = workcell.scenario.task
        task_goal = np.asarray(task.goal, dtype=float)
        # each taught move is reproduced from its start to its own end (the moves end apart)
        starts, goals = [p[0] for p in paths], [p[-1] for p in paths]
        task_start = None if task.start is None else np.asarray(task.start, dtype=float)
        demos_mm = [1000.0 * p for p in paths]
        for method, a in (("fml", 1.0), ("fml-dir", anisotropy)):
            learner, results = _fml(workcell.grid, workcell.taught_occupancy, paths, goals, starts, a, **options)
            task_kappa = float("nan")
            if task_start is not None:
                task_kappa = learner.plan(task_start, goal=task_goal).kappa
            print(f"    {method}: learned and planned in {time.perf_counter() - began:.1f} s", flush=True)
            for demo, (path, kappa) in zip(demos_mm, results):
                rows.append(("experiments", f"experiment {number}", method, *_scores(demo, 1000.0 * path), kappa))
            rows.append(("experiments-task", f"experiment {number}", method, float("nan"), float("nan"), task_kappa))
        # the peers need as many samples in every demonstration: 200, evenly in time
        even_paths, even_times = [], []
        for t, p in zip(times, demos_mm):
            t = np.arange(len(p)) * 0.02 if t is None else np.asarray(t, dtype=float)
            clock = np.linspace(t[0], t[-1], 200)
            even_paths.append(np.column_stack([np.interp(clock, t, p[:, axis]) for axis in range(p.shape[1])]))
            even_times.append(clock)
        shape = _shape_of(f"experiment {number}", even_paths, even_times)
        for method, reproductions in _peers(shape, [1000.0 * p[-1] for p in paths], subsample=2).items():
            for demo, path in zip(demos_mm, reproductions):
                rows.append(("experiments", f"experiment {number}", method, *_scores(demo, path), float("nan")))
        print(f"  experiment {number}: {len(paths)} demonstrations, {time.perf_counter() - began:.1f} s", flush=True)
    return rows


def table(rows, set_name):
    cases = sorted({r[1] for r in rows if r[0] == set_name})
    print(f"\n{set_name}: mean over {len(cases)} cases x their demonstrations' starts "
          f"(DTW per point and Fréchet in mm; wins: cases where the method has the lowest mean DTW)")
    print(f"  {'method':10s} {'DTW mm':>9s} {'Fréchet mm':>11s} {'κ mean':>7s} {'DTW wins':>9s}")
    per_case = {}
    for case in cases:
        means = {m: statistics.mean(r[3] for r in rows if r[0] == set_name and r[1] == case and r[2] == m)
                 for m in METHODS}
        per_case[case] = means
    for method in METHODS:
        mine = [r for r in rows if r[0] == set_name and r[2] == method]
        kappas = [r[5] for r in mine if np.isfinite(r[5])]
        wins = sum(1 for means in per_case.values() if min(means, key=means.get) == method)
        kappa = f"{statistics.mean(kappas):7.3f}" if kappas else f"{'-':>7s}"
        print(f"  {method:10s} {statistics.mean(r[3] for r in mine):9.2f} {statistics.mean(r[4] for r in mine):11.2f} "
              f"{kappa} {wins:9d}")
    if set_name == "experiments":
        print("  per experiment, DTW per point mm (fml / fml-dir / dmp / promp), κ from the task's start (fml / fml-dir):")
        for case in cases:
            means = per_case[case]
            task = {r[2]: r[5] for r in rows if r[0] == "experiments-task" and r[1] == case}
            print(f"    {case}: " + " / ".join(f"{means[m]:.2f}" for m in METHODS)
                  + f"   κ {task.get('fml', float('nan')):.3f} / {task.get('fml-dir', float('nan')):.3f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", nargs="+", choices=["lasa-3d", "experiments"], default=["lasa-3d", "experiments"])
    parser.add_argument("--shapes", type=int, default=len(lasa_data.SHAPE_NAMES), help="the first N LASA shapes")
    parser.add_argument("--anisotropy", type=float, default=4.0,
                        help="direction-aware FML's a (4: the Drake layer's default)")
    parser.add_argument("--sat", type=float, default=0.25, help="lasa-3d (the experiments use their scenario's)")
    parser.add_argument("--aoi", type=float, default=5.0, help="lasa-3d, cells")
    args = parser.parse_args()
    rows = []
    began = time.perf_counter()
    if "lasa-3d" in args.set:
        print(f"lasa-3d: {args.shapes} shapes, sat {args.sat:g}, aoi {args.aoi:g} cells, a = {args.anisotropy:g}",
              flush=True)
        rows += lasa_3d(list(lasa_data.SHAPE_NAMES)[: args.shapes], args.anisotropy, args.sat, args.aoi)
    if "experiments" in args.set:
        print(f"experiments: teaching in Drake, a = {args.anisotropy:g}", flush=True)
        rows += experiments(args.anisotropy)
    for set_name in ("lasa-3d", "experiments"):
        if any(r[0] == set_name for r in rows):
            table(rows, set_name)
    print(f"\n{time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
