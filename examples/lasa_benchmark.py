"""Run the LASA handwriting benchmark headless and print its summary.

    python3 examples/lasa_benchmark.py --shapes GShape --out /tmp/lasa   # one shape, about a minute
    python3 examples/lasa_benchmark.py                                  # all 30 shapes -> out/lasa

The same as ``fml-drake lasa``, through the library: :func:`fml_drake.bench.protocol.run_benchmark`
writes metrics.csv, summary.md, reproductions/*.npz and figures/*.png, and the
saved reproductions are enough to recompute every metric.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MPLBACKEND", "Agg")

from fml_drake.bench.protocol import run_benchmark  # noqa: E402
from fml_drake.bench.report import recompute_metrics  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", nargs="+", default=None, help="shape names (default: all 30)")
    parser.add_argument("--out", default="out/lasa", help="output folder")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--workers", type=int, default=None, help="local cluster workers (1: in this process)")
    args = parser.parse_args(argv)

    result = run_benchmark(shapes=args.shapes, out_dir=args.out, figures=not args.no_figures, workers=args.workers)
    print(result.summary)

    # Anyone can check the table from the saved reproductions alone:
    first = result.rows[0]["shape"]
    recomputed = recompute_metrics(result.out_dir / "reproductions" / f"{first}.npz")
    print(f"\nrecomputed {len(recomputed)} rows of {first} from its reproductions file")
    print(f"wrote {result.out_dir} in {result.seconds:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
