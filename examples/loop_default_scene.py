"""Record -> learn -> plan -> check -> execute on the default UR3 scene, headless.

Runs the same loop as ``fml-drake loop`` from Python and prints where each second went and what
the station decided. Writes ``out/loop/`` (or the directory given as the first argument): the
taught demonstrations (``demonstrations.csv``), ``loop.html`` (meshcat animation, open it in any
browser later), ``loop.rrd`` (open with ``rerun loop.rrd``) and ``summary.json``.

    python examples/loop_default_scene.py [OUT_DIR] [--goal X Y Z] [--scenario NAME]

``--scenario box_appears_mid_motion`` shows the online replanning: a post appears 1 s into the
motion across the path, the arm stops before it and goes round it.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("RERUN_ANALYTICS", "false")
os.environ.setdefault("MPLBACKEND", "Agg")


def main(argv=None) -> int:
    from fml_drake.systems.runs.loop import format_summary, run_loop

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="out/loop")
    parser.add_argument("--goal", nargs=3, type=float, default=None, metavar=("X", "Y", "Z"))
    parser.add_argument("--scenario", default="default")
    args = parser.parse_args(argv)
    result = run_loop(args.scenario, goal=args.goal, out_dir=args.out)
    print(format_summary(result.summary))
    for plan in result.summary["plans"]:
        check = plan.get("check", {})
        print(f"  plan {plan['id']}: kappa {plan['kappa']:.3f}, {plan['path_points']} path points, "
              f"check {check.get('code', '-')}: {check.get('text', '')}")
    return 0 if result.summary["reached"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
