"""``fml-drake lasa``: the LASA handwriting benchmark from the command line.

Only argument parsing lives here; the work is :func:`fml_drake.lasa.run_benchmark`
and :func:`fml_drake.lasa.run_sweep`.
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
    parser.add_argument("--workers", type=int, default=None, help="processes over shapes (default: cores)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary on stdout")
    parser.add_argument(
        "--sweep", action="store_true",
        help="instead of the benchmark, sweep sat x aoi of FML (Algorithm 1, no auto-learning) on the "
        "given shapes (default Angle CShape GShape Sine WShape) and write a heat map of mean SEA",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from fml_drake import lasa

    shapes = _shape_list(args.shapes)
    try:
        if shapes is not None:
            lasa.check_shape_names(shapes)
        methods = _shape_list(args.methods)
        if args.sweep:
            for variant in lasa.SWEEP_VARIANTS:
                table = lasa.run_sweep(
                    shapes=shapes if shapes is not None else lasa.SWEEP_SHAPES,
                    out_dir=args.out, variant=variant, workers=args.workers, progress=not args.quiet,
                )  # fmt: skip
                if not args.quiet:
                    print(f"{variant}: lowest mean SEA {float(np.nanmin(table)):.1f} mm²; "
                          f"wrote {args.out}/sweep/sweep_{variant}.csv and .png")  # fmt: skip
            return 0
        result = lasa.run_benchmark(
            shapes=shapes, out_dir=args.out, methods=methods, sat=args.sat, aoi_mm=args.aoi,
            figures=not args.no_figures, workers=args.workers, progress=not args.quiet,
        )  # fmt: skip
    except (ValueError, FileNotFoundError) as error:
        print(f"fml-drake lasa: {error}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(result.summary)
        print(f"\nwrote {result.out_dir} in {result.seconds:.1f} s")
    return 0
