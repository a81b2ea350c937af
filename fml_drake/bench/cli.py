"""``fml-drake lasa``: the LASA handwriting benchmark from the command line.

Only argument parsing lives here; the work is
:func:`fml_drake.bench.protocol.run_benchmark` and :func:`fml_drake.bench.protocol.run_sweep`.
Exit codes: 0 done, 1 some jobs failed (named on stderr; the others' results are
written), 2 bad arguments or an unreachable scheduler.
"""

from __future__ import annotations

import argparse
import sys


def _shape_list(values: list[str] | None) -> list[str] | None:
    """Accept ``--shapes A B`` and ``--shapes A,B``."""
    if values is None:
        return None
    return [name for value in values for name in value.split(",") if name]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--shapes", nargs="+", metavar="NAME",
        help="shapes to run (space- or comma-separated, exact names such as GShape Multi_Models_1); "
        "default: all 30, or the sweep subset with --sweep",
    )  # fmt: skip
    which.add_argument("--all", action="store_true", help="run all 30 shapes (the default)")
    parser.add_argument("--sat", type=float, default=None,
                        help="saturation of the paper-faithful FML variants (default 0.1)")  # fmt: skip
    parser.add_argument("--aoi", type=float, default=None, metavar="MM",
                        help="area of influence of the paper-faithful FML variants, in mm "
                        "(default 5 mm = 10 cells of the 0.5 mm grid)")  # fmt: skip
    parser.add_argument("--out", default="out/lasa", metavar="DIR", help="output folder (default out/lasa)")
    parser.add_argument("--methods", nargs="+", metavar="NAME",
                        help="methods to compare (default: every FML variant and every peer)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of the local Dask cluster (default: the cores); "
                        "1 runs the jobs one after the other in this process")  # fmt: skip
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the jobs on an existing Dask cluster, e.g. tcp://host:8786 "
                        "(its workers need fml_drake[bench] installed)")  # fmt: skip
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary on stdout")
    parser.add_argument(
        "--sweep", action="store_true",
        help="instead of the benchmark, sweep sat x aoi of FML (Algorithm 1, no auto-learning) on the "
        "given shapes (default Angle CShape GShape Sine WShape) and write a heat map of mean SEA",
    )  # fmt: skip


def _report_failures(failures) -> int:
    if not failures:
        return 0
    print(f"fml-drake lasa: {len(failures)} job(s) failed (the others' results are written):", file=sys.stderr)
    for failure in failures:
        print(f"  {failure}", file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    import numpy as np  # lazy: `fml-drake --help` does not load numpy

    from fml_drake.bench import data, protocol  # lazy: `fml-drake --help` does not load the benchmark

    shapes = _shape_list(args.shapes)
    if args.workers is not None and args.workers < 1:
        print(f"fml-drake lasa: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        return 2
    try:
        if shapes is not None:
            data.check_shape_names(shapes)
        methods = _shape_list(args.methods)
        if args.sweep:
            failures = []
            for variant in protocol.SWEEP_VARIANTS:
                sweep = protocol.run_sweep(
                    shapes=shapes if shapes is not None else protocol.SWEEP_SHAPES, out_dir=args.out,
                    variant=variant, workers=args.workers, progress=not args.quiet, scheduler=args.scheduler,
                )  # fmt: skip
                failures += sweep.failures
                if not args.quiet:
                    lowest = float(np.nanmin(sweep.table)) if np.isfinite(sweep.table).any() else float("nan")
                    print(f"{variant}: lowest mean SEA {lowest:.1f} mm²; "
                          f"wrote {args.out}/sweep/sweep_{variant}.csv and .png")  # fmt: skip
            return _report_failures(failures)
        result = protocol.run_benchmark(
            shapes=shapes, out_dir=args.out, methods=methods, sat=args.sat, aoi_mm=args.aoi,
            figures=not args.no_figures, workers=args.workers, progress=not args.quiet, scheduler=args.scheduler,
        )  # fmt: skip
    except (ValueError, FileNotFoundError, OSError) as error:
        print(f"fml-drake lasa: {error}", file=sys.stderr)
        return 2
    except ImportError as error:  # tqdm or dask missing: the harness's own libraries
        print(f"fml-drake lasa: {error}; install the 'bench' extra (pip install -e \".[bench]\")", file=sys.stderr)
        return 2
    if not args.quiet:
        print(result.summary)
        print(result.per_point_summary)
        print(f"\nwrote {result.out_dir} in {result.seconds:.1f} s")
    return _report_failures(result.failures)
