"""The paper's five 3-D UR3 experiments (section 4.2), headless.

    python examples/paper_experiments.py            # all five, one table
    python examples/paper_experiments.py 3          # experiment 3 only
    python examples/paper_experiments.py 4 --out /tmp/fml_experiments

Each experiment writes ``<out>/experiment_<N>/``: figure.png, playback.html (meshcat, open it
in a browser yourself), playback.rrd (``rerun playback.rrd``), demonstrations.csv and
results.json. The same runs are ``fml-drake experiment N|all``; each experiment's scene and task
is a scenario file in ``fml_drake/models/scenarios/``.
"""

import argparse
import os
import sys

# nothing is downloaded (meshcat still serves on localhost) and rerun sends no analytics
os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("RERUN_ANALYTICS", "false")
os.environ.setdefault("MPLBACKEND", "Agg")


def main(argv=None) -> int:
    from fml_drake.systems.runs.experiments import format_table, run_all

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", nargs="?", default="all", help="1..5 or 'all' (default)")
    parser.add_argument("--out", default="out/experiment", help="output directory")
    parser.add_argument("--no-html", action="store_true", help="skip the meshcat HTML (no local server)")
    args = parser.parse_args(argv)
    numbers = (1, 2, 3, 4, 5) if args.which == "all" else (int(args.which),)
    results = run_all(args.out, numbers=numbers, html=not args.no_html)
    print(format_table([r.results for r in results]))
    return 0 if all(r.results["reached"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
