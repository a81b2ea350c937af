"""Teach from a recorded CSV and plan: the demonstrations an arm logged, learned with FML, a new motion planned.

The CSV is in the project's recording format (:mod:`fml_drake.systems.teaching.demonstrations`: one row per
sample, ``demo,t,x,y,z,qw,qx,qy,qz``, tool poses in the robot's base frame B, with ``X_WB`` in
its header). Convert your arm's log to it (the tool pose over time, in metres and a unit
quaternion); ``examples/data/recorded_demonstrations.csv``, the default here, was sampled by the
simulated kinesthetic teaching of the default scene.

What it does, with the core package only (no simulation):

1. read the demonstrations and put them in the world frame W of the planner's grid;
2. build the obstacle mask from the scene's shapes (:mod:`fml_drake.obstacles`: the table top and
   the box, as in the default scenario);
3. learn them with :class:`fml_drake.FastMarchingLearner`;
4. plan from a start no demonstration began at to the demonstrations' goal, and print what
   :class:`fml_drake.PlanResult` holds;
5. time the path like the demonstrations and write it to ``planned_motion.csv`` in the base
   frame, ready to send to the arm (``t,x,y,z``).

    python examples/plan_from_recorded_csv.py [CSV] [--out DIR] [--start X Y Z]
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

DATA = pathlib.Path(__file__).resolve().parent / "data" / "recorded_demonstrations.csv"
# the default scenario's workspace (W, m) and obstacles: the table top and the box on it
WORKSPACE = ((0.0, 0.0, 0.0), (1.5, 1.5, 1.5))
TABLE_TOP = {"size": (0.95, 0.90, 0.04), "centre": (0.50, 1.00, 0.78)}
BOX = {"size": (0.10, 0.10, 0.20), "centre": (0.30, 1.10, 0.90)}


def translation(centre) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = centre
    return X


def main(argv=None) -> int:
    from fml_drake import FastMarchingLearner, Grid
    from fml_drake.obstacles import Box, occupancy
    from fml_drake.systems.teaching.demonstrations import load_demonstrations

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("csv", nargs="?", default=str(DATA), help="recorded demonstrations")
    parser.add_argument("--out", default="out/plan_from_csv", help="output directory")
    parser.add_argument("--start", nargs=3, type=float, default=None, metavar=("X", "Y", "Z"),
                        help="start in W, m (default: 4 cm beside the first demonstration's start)")
    parser.add_argument("--resolution", type=float, default=0.02, help="grid cell size, m")
    args = parser.parse_args(argv)

    recorded = load_demonstrations(args.csv)
    paths_W = recorded.in_world()
    print(f"read {len(paths_W)} demonstrations ({', '.join(str(len(p)) for p in paths_W)} samples) from {args.csv}")

    grid = Grid(*WORKSPACE, args.resolution)
    shapes = [Box(TABLE_TOP["size"], X_WS=translation(TABLE_TOP["centre"])),
              Box(BOX["size"], X_WS=translation(BOX["centre"]))]
    obstacles = occupancy(grid, shapes)
    print(f"grid {grid.shape} at {grid.resolution * 100:g} cm, {int(obstacles.sum())} obstacle cells")

    learner = FastMarchingLearner(grid, obstacles=obstacles, sat=0.25, aoi=3)
    learner.learn(paths_W, times=recorded.times)
    start = paths_W[0][0] + [0.04, 0.0, 0.0] if args.start is None else np.asarray(args.start, dtype=float)
    result = learner.plan(start)
    print(f"planned from {np.round(result.start, 3).tolist()} to {np.round(result.goal, 3).tolist()} m: "
          f"{len(result.path)} points, length {result.length:.3f} m, arrival time {result.arrival_time:.3f}, "
          f"kappa {result.kappa:.3f} ({'auto-learned' if result.auto_learned else 'not learned'})")

    times = learner.trajectory(result.path, max_speed=0.15, follow="demonstrations")
    X_BW = np.linalg.inv(recorded.X_WB.GetAsMatrix4()) if recorded.X_WB is not None else np.eye(4)
    path_B = result.path @ X_BW[:3, :3].T + X_BW[:3, 3]
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / "planned_motion.csv"
    np.savetxt(target, np.column_stack([times, path_B]), delimiter=",", header="t,x,y,z", comments="", fmt="%.6f")
    print(f"a {times[-1]:.2f} s motion, in the base frame: {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
