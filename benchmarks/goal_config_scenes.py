"""Random scenes as a new user would try them, and how often ``fml-drake loop`` ends in each status.

Each scene is the shipped ``static_box`` scenario with its box moved on the table (and, in every
other scene, swapped for the taller 16 x 10 x 25 cm box) and the task's goal moved a few cm:

- box centre: x in [0.20, 0.70] m, y in [0.80, 1.30] m (the table round the arm's base and the
  demonstrations), its footprint at least ``--base-gap`` m (default 0.02) from the arm's base
  (a 6.5 cm cylinder about the base axis), so a box may stand right beside the base, and at least
  4 cm from every taught via-point and the start (the teaching places the tool there);
- goal: the task's goal plus a uniform offset of up to ``--goal-offset`` m (default 0.04) on each
  axis, at least 3 cm above the table and 2 cm outside the box.

Scenes are scenario files (``scene_<k>.scenario.yaml``, :func:`~fml_drake.systems.scenario.schema.dump_scenario`),
so any of them replays with ``fml-drake loop --scenario FILE``. With ``--run`` each is run that way
(``--no-html --no-rrd``, one after the other), and the script prints the count of each final
status and writes ``statuses.csv`` (scene, box, box centre, goal, status, reason).

    python benchmarks/goal_config_scenes.py --scenes 32 --seed 0 --out /tmp/scenes --run

Deterministic: the same ``--seed`` writes the same files.
"""

from __future__ import annotations

import argparse
import collections
import csv
import json
import pathlib
import subprocess
import sys
import time

import numpy as np

from fml_drake.systems.scenario.schema import dump_scenario, load_scenario

BOXES = {"box_12x08x14": (0.12, 0.08, 0.14), "box_16x10x25": (0.16, 0.10, 0.25)}
TABLE_TOP = 0.80
BASE_RADIUS = 0.065  # m, the arm's base and shoulder, a cylinder about the base axis
VIA_POINT_CLEARANCE = 0.04  # m, distance of the box from every taught via-point and the start


def _box_weld(scenario):
    adds = [d.add_model for d in scenario.directives if d.add_model is not None and d.add_model.name == "box"]
    welds = [d.add_weld for d in scenario.directives if d.add_weld is not None and d.add_weld.child == "box::box_link"]
    if len(adds) != 1 or len(welds) != 1:
        raise ValueError("the base scenario needs one model named 'box' welded by its box_link")
    return adds[0], welds[0]


def make_scene(rng, base: str = "static_box", goal_offset: float = 0.04, index: int = 0, base_clearance: float = 0.02):
    """One random scene: (Scenario, description dict)."""
    scenario = load_scenario(base)
    model, weld = _box_weld(scenario)
    box = "box_16x10x25" if index % 2 else "box_12x08x14"
    size = np.array(BOXES[box])
    base_xy = np.asarray(scenario.robot.X_PB.translation, dtype=float)[:2]
    taught = np.concatenate([np.asarray(d.via_points, dtype=float) for d in scenario.task.demonstrations]
                            + [np.asarray(scenario.task.start, dtype=float).reshape(1, 3)])
    while True:
        centre = np.array([rng.uniform(0.20, 0.70), rng.uniform(0.80, 1.30)])
        lower = np.array([*(centre - size[:2] / 2), TABLE_TOP])
        upper = np.array([*(centre + size[:2] / 2), TABLE_TOP + size[2]])
        # clear of the base, and of every via-point and the start (the tool is placed there to teach)
        gaps = np.linalg.norm(np.maximum(np.maximum(lower - taught, taught - upper), 0.0), axis=1)
        # horizontal gap between the box's footprint and the base's cylinder
        base_gap = np.linalg.norm(np.maximum(np.maximum(lower[:2] - base_xy, base_xy - upper[:2]), 0.0)) - BASE_RADIUS
        if base_gap >= base_clearance and gaps.min() >= VIA_POINT_CLEARANCE:
            break
    lower, upper = lower - 0.02, upper + 0.02
    while True:
        goal = np.asarray(scenario.task.goal, dtype=float) + rng.uniform(-goal_offset, goal_offset, 3)
        if goal[2] >= TABLE_TOP + 0.03 and not np.all((goal >= lower) & (goal <= upper)):
            break
    model.file = f"package://fml_drake_models/{box}.sdf"
    weld.X_PC.translation = [float(centre[0]), float(centre[1]), TABLE_TOP]
    scenario.task.goal = np.round(goal, 4)
    scenario.name = f"scene_{index}"
    return scenario, {"scene": index, "box": box, "box_x": round(float(centre[0]), 4),
                      "box_y": round(float(centre[1]), 4), "goal": np.round(goal, 4).tolist()}


def run_scene(path: pathlib.Path, out: pathlib.Path) -> dict:
    """``fml-drake loop --scenario path`` in a new process; its summary's status and reason."""
    command = [sys.executable, "-m", "fml_drake", "loop", "--scenario", str(path), "--no-html", "--no-rrd",
               "--out", str(out)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    summary = out / "summary.json"
    if not summary.exists():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"status": f"error (exit {done.returncode})", "reason": last, "seconds": seconds}
    record = json.loads(summary.read_text())
    return {"status": record.get("status", "?"), "reason": record.get("reason", ""), "seconds": seconds,
            "collision_free": record.get("collision_free")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--goal-offset", type=float, default=0.04, help="m, largest goal offset on each axis")
    parser.add_argument("--base-gap", type=float, default=0.02, help="m, least gap between a box and the arm's base")
    parser.add_argument("--out", default="out/goal_config_scenes")
    parser.add_argument("--run", action="store_true", help="run fml-drake loop on every scene and count statuses")
    parser.add_argument("--only", type=int, nargs="+", metavar="K", help="run only these scenes (with --run)")
    args = parser.parse_args(argv)
    if args.scenes < 1 or args.goal_offset < 0:
        parser.error("--scenes must be at least 1 and --goal-offset at least 0")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    scenes = []
    for k in range(args.scenes):
        scenario, row = make_scene(rng, goal_offset=args.goal_offset, index=k, base_clearance=args.base_gap)
        path = out / f"scene_{k}.scenario.yaml"
        path.write_text(dump_scenario(scenario), encoding="utf-8")
        scenes.append((path, row))
    print(f"wrote {len(scenes)} scenario files to {out}")
    if not args.run:
        return 0
    counts, rows = collections.Counter(), []
    for path, row in scenes:
        if args.only and row["scene"] not in args.only:
            continue
        row.update(run_scene(path, out / f"run_{row['scene']}"))
        rows.append(row)
        counts[row["status"]] += 1
        print(f"scene {row['scene']:3d} {row['box']} at ({row['box_x']:.3f}, {row['box_y']:.3f}) goal {row['goal']}: "
              f"{row['status']} in {row['seconds']:.1f} s {row['reason'][:160]}", flush=True)
    with open(out / "statuses.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["scene", "box", "box_x", "box_y", "goal", "status",
                                                    "collision_free", "seconds", "reason"])
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, "goal": " ".join(map(str, row["goal"])), "seconds": f"{row['seconds']:.1f}"})
    print("\nstatus counts: " + ", ".join(f"{status} {n}" for status, n in counts.most_common())
          + f" (of {len(rows)} scenes; wrote {out / 'statuses.csv'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
