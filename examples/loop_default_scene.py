"""Record -> learn -> plan -> check -> execute on the default UR3 scene, headless.

Runs the same loop as ``fml-drake loop`` from Python and prints where each second went.
Writes ``loop_output/`` (or the directory given as the first argument): the taught
demonstrations (``demonstrations.csv``), ``loop.html`` (meshcat animation, open it in any
browser later), ``loop.rrd`` (open with ``rerun loop.rrd``) and ``summary.json``.

    python examples/loop_default_scene.py [OUT_DIR] [--goal X Y Z]
"""

from __future__ import annotations

import argparse

from fml_drake.systems.loop import format_summary, run_loop


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="loop_output")
    parser.add_argument("--goal", nargs=3, type=float, default=None, metavar=("X", "Y", "Z"))
    args = parser.parse_args(argv)
    summary = run_loop("default", goal=args.goal, out_dir=args.out)
    print(format_summary(summary))
    for attempt, record in enumerate(summary["attempts"]):
        status = "collision-free" if record["collision_free"] else f"rejected: {record['first_collision']}"
        print(f"  attempt {attempt}: kappa {record['kappa']:.3f}, {record['path_points']} path points, {status}")
    return 0 if summary["executed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
