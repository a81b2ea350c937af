"""Per-point figures of the LASA benchmark, the way the CONDOR and PUMA evaluations score LASA.

Those evaluations run each learned system from a demonstration's first point with the
demonstration's own sample interval and score the trajectory against that demonstration at
the same time indices, in the data's units (mm for LASA). Here each method's reproduction is
sampled on the demonstration's clock instead (the demonstration's sample times, the
reproduction held at its last point once it has ended), so every pair of sequences has the
demonstration's N points (1000 for LASA). With ``r_i`` the reproduction at the demonstration's
i-th sample time ``t_i`` and ``d_i`` that sample, for i = 0..N-1 in a space of D dimensions:

- **DTW per point** (mm): ``similaritymeasures.dtw(r, d)[0] / N``: the accumulated Euclidean
  cost of the optimal warping path divided by the demonstration's number of points;
- **Fréchet** (mm): ``similaritymeasures.frechet_dist(r, d)``, the discrete Fréchet distance
  (a maximum, so no division);
- **RMSE, time-indexed** (mm): ``sqrt(sum_i sum_k (r_ik - d_ik)^2 / (N D))``: the mean over
  points *and coordinates* of the squared difference (numpy's ``mean`` over the (N, D) array),
  which is the Euclidean RMS distance divided by ``sqrt(D)``.

**similaritymeasures, and the compiled kernels.** ``similaritymeasures`` fills its cost matrices
in Python loops, about 1.2 s for one pair of 1000-point sequences here, so 1680 reproductions
would take over half an hour of CPU. The DTW and Fréchet of :mod:`fml_drake.metrics` compute the
same recurrences in the same order, compiled; on LASA pairs they give the library's values bit for
bit. So :func:`per_point_rows` computes demonstration 0 of every shape and method with
``similaritymeasures`` itself and requires the kernels' values to be equal to them (a
``RuntimeError`` names the pair otherwise), and the other six with the kernels
(``library=False`` in :func:`per_point_metrics`).

The numbers are per demonstration; :func:`summarize_per_point` averages them over all 30 shapes
x 7 demonstrations (210 values per method) and over the 26 single-pattern shapes (182). These
figures depend on timing, unlike :mod:`fml_drake.metrics`'s DTW and Fréchet, which pair the two
curves resampled evenly in arc length (shape alone): a reproduction that follows the right curve
late scores badly here.

Files: ``per_point.csv`` (columns :data:`PER_POINT_KEYS`) and ``per_point.md`` in the
benchmark's output folder, beside ``metrics.csv``, which they leave as it is.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from fml_drake import metrics as _metrics

from .data import MULTI_PATTERN_SHAPES
from .report import read_table_csv, write_table_csv

PER_POINT_METRICS = ("dtw_per_point_mm", "frechet_mm", "rmse_time_indexed_mm")
"""The per-point figures, in the order of the CSV's columns."""

PER_POINT_KEYS = ("shape", "method", "demo") + PER_POINT_METRICS + ("points", "status")
"""Columns of ``per_point.csv``."""


def on_demonstration_clock(demonstration: _metrics.TimedPath, reproduction: _metrics.TimedPath) -> np.ndarray:
    """The reproduction at the demonstration's sample times (both clocks from their first sample).

    Linear interpolation in time; the reproduction rests at its last point after it ends.

    Returns:
        array, shape (N, D): N the demonstration's samples, in the reproduction's units.

    Raises:
        ValueError: the two have different dimensions.
    """
    if demonstration.positions.shape[1] != reproduction.positions.shape[1]:
        raise ValueError(f"the demonstration is {demonstration.positions.shape[1]}-D but the reproduction "
                         f"{reproduction.positions.shape[1]}-D")
    clock = demonstration.times - demonstration.times[0]
    return _metrics._positions_at(reproduction, clock)


def per_point_metrics(demonstration: _metrics.TimedPath, reproduction: _metrics.TimedPath, *,
                      library: bool = True) -> dict[str, float]:
    """The module's three figures of one reproduction against one demonstration.

    Args:
        demonstration: positions (N, D) in mm at its times (s).
        reproduction: the method's trajectory from the demonstration's start, mm and s.
        library: DTW and Fréchet from ``similaritymeasures`` (and the compiled kernels required to
            give the same values); False: from the kernels only (:mod:`fml_drake.metrics`).

    Returns:
        dict keyed by :data:`PER_POINT_METRICS`, mm.

    Raises:
        RuntimeError: with ``library``, the kernels' value differs from the library's.
    """
    sampled = on_demonstration_clock(demonstration, reproduction)
    demo = demonstration.positions
    n = demo.shape[0]
    dtw, frechet = _metrics.dtw_distance(sampled, demo), _metrics.frechet_distance(sampled, demo)
    if library:
        # lazy: the bench extra's library, loaded only when the benchmark scores a reproduction
        import similaritymeasures

        dtw_library, _ = similaritymeasures.dtw(sampled, demo)
        frechet_library = similaritymeasures.frechet_dist(sampled, demo)
        if dtw != dtw_library or frechet != frechet_library:
            raise RuntimeError(f"the compiled DTW / Fréchet ({dtw!r}, {frechet!r}) differ from similaritymeasures' "
                               f"({dtw_library!r}, {frechet_library!r})")
        dtw, frechet = dtw_library, frechet_library
    return {
        "dtw_per_point_mm": float(dtw) / n,
        "frechet_mm": float(frechet),
        "rmse_time_indexed_mm": float(np.sqrt(np.mean((sampled - demo) ** 2))),
    }


def per_point_rows(shape, outcome) -> list[dict]:
    """The ``per_point.csv`` rows of one method (a :class:`~fml_drake.bench.methods.MethodOutcome`)
    on one shape (a :class:`~fml_drake.bench.data.Shape`); NaN rows with the reason if it failed.

    Raises:
        RuntimeError: the compiled kernels differ from ``similaritymeasures`` on demonstration 0.
    """
    rows = []
    for index, demo in enumerate(shape.demonstrations):
        row = {"shape": shape.name, "method": outcome.name, "demo": index, "points": int(len(demo.positions))}
        if outcome.error is None:
            reproduction = outcome.reproductions[index]
            # demonstration 0 with the library itself, which the kernels must match (module docstring)
            row.update(per_point_metrics(demo.timed, _metrics.TimedPath(reproduction.times, reproduction.positions),
                                         library=index == 0), status="ok")
        else:
            row.update({key: math.nan for key in PER_POINT_METRICS}, status=outcome.error)
        rows.append(row)
    return rows


def write_per_point_csv(path: str | os.PathLike, rows: Sequence[dict]) -> None:
    """Write rows with the columns :data:`PER_POINT_KEYS` (floats with 10 significant digits)."""
    write_table_csv(path, rows, PER_POINT_KEYS)


def read_per_point_csv(path: str | os.PathLike) -> list[dict]:
    """Read ``per_point.csv`` back (figures as floats, ``demo`` and ``points`` as ints).

    Raises:
        ValueError: the header is not :data:`PER_POINT_KEYS`.
    """
    return read_table_csv(path, PER_POINT_KEYS, "per_point.csv", ints=("demo", "points"), floats=PER_POINT_METRICS)


def per_point_means(rows: Sequence[dict], method: str, shapes=None) -> dict[str, float]:
    """Mean and standard deviation of each figure over the method's demonstrations (of ``shapes``, if
    given), and their count; NaN means if any of them failed (a failed reproduction has no figure)."""
    chosen = [r for r in rows if r["method"] == method and (shapes is None or r["shape"] in shapes)]
    out: dict[str, float] = {"count": len(chosen)}
    for key in PER_POINT_METRICS:
        values = np.array([r[key] for r in chosen], dtype=float)
        out[key] = float(values.mean()) if len(values) else math.nan
        out[key + "_std"] = float(values.std()) if len(values) else math.nan
    return out


def summarize_per_point(rows: Sequence[dict], methods: Sequence[str]) -> str:
    """The markdown table of ``per_point.md``: per method, mean ± standard deviation over the
    demonstrations of all shapes of the run, then of its single-pattern shapes."""
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    single = [s for s in shapes if s not in MULTI_PATTERN_SHAPES]
    lines = [
        "# LASA per-point figures (the CONDOR / PUMA protocol)",
        "",
        "Each reproduction sampled at its demonstration's sample times (held at its end), then against that "
        "demonstration: DTW per point = similaritymeasures.dtw / N, Fréchet = similaritymeasures.frechet_dist, "
        "RMSE = sqrt(mean over points and coordinates of the squared difference); mm, mean ± std over "
        "demonstrations (formula: `fml_drake.bench.per_point`).",
        "",
        f"| method | demos | DTW/pt ({len(shapes)} shapes) | Fréchet | RMSE | demos | DTW/pt ({len(single)} single) "
        "| Fréchet | RMSE |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for method in methods:
        cells = []
        for group in (shapes, single):
            means = per_point_means(rows, method, set(group))
            cells.append(f"{means['count']}")
            cells += [_mean_std(means[k], means[k + "_std"]) for k in PER_POINT_METRICS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _mean_std(mean: float, std: float) -> str:
    return "–" if math.isnan(mean) else f"{mean:.2f} ± {std:.2f}"
