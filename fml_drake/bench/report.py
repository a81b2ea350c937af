"""The LASA benchmark's files and tables: reproductions (``.npz``), ``metrics.csv``, ``summary.md``.

Every number of a run can be rebuilt from its files: :func:`save_reproductions`
stores each reproduction with its times, κ and field velocities, and
:func:`recompute_metrics` turns a file back into the rows of ``metrics.csv``.

Units: millimetres and seconds (SEA in mm², velocities in mm/s).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from fml_drake import metrics as _metrics

from .data import MULTI_PATTERN_SHAPES, Shape
from .methods import MethodOutcome, is_auto


ROW_KEYS = ("shape", "method", "demo") + _metrics.METRIC_NAMES + ("auto_learned", "status")
"""Columns of ``metrics.csv``."""


def save_reproductions(path, shape: Shape, outcomes: Sequence[MethodOutcome]) -> None:
    """Write one shape's demonstrations and reproductions to a ``.npz`` file.

    ``path`` is a file name (its folder is created) or a binary file object.

    File format (``numpy.load``; every array float64 unless noted):

    - ``shape``: the shape's name (str); ``goal``: (2,) mm;
      ``methods``: names of the methods that ran (str array), in table order;
    - ``demo_<k>_times`` (1000,) s and ``demo_<k>_positions`` (1000, 2) mm,
      for k = 0..6;
    - per method ``<m>`` and demonstration ``k``: ``<m>__<k>__times`` (n,) s,
      ``<m>__<k>__positions`` (n, 2) mm, ``<m>__<k>__kappa`` () (NaN when
      not FML), ``<m>__<k>__auto_learned`` () bool, and, for methods with a
      field, ``<m>__<k>__field_velocities`` (1000, 2) mm/s at the
      demonstration's positions.

    :func:`recompute_metrics` rebuilds every row of ``metrics.csv`` from it.
    """
    arrays: dict[str, np.ndarray] = {"shape": np.array(shape.name), "goal": shape.goal}
    for k, demo in enumerate(shape.demonstrations):
        arrays[f"demo_{k}_times"] = demo.times
        arrays[f"demo_{k}_positions"] = demo.positions
    ran = [o for o in outcomes if o.error is None]
    arrays["methods"] = np.array([o.name for o in ran], dtype=str)
    for outcome in ran:
        for k, reproduction in enumerate(outcome.reproductions):
            prefix = f"{outcome.name}__{k}__"
            arrays[prefix + "times"] = np.asarray(reproduction.times, dtype=float)
            arrays[prefix + "positions"] = np.asarray(reproduction.positions, dtype=float)
            arrays[prefix + "kappa"] = np.array(np.nan if reproduction.kappa is None else reproduction.kappa)
            arrays[prefix + "auto_learned"] = np.array(bool(reproduction.auto_learned))
            if reproduction.field_velocities is not None:
                arrays[prefix + "field_velocities"] = np.asarray(reproduction.field_velocities, dtype=float)
    if not hasattr(path, "write"):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def recompute_metrics(path: str | os.PathLike) -> list[dict]:
    """Recompute the ``metrics.csv`` rows of one shape from its ``.npz`` file.

    Rows of methods that failed are not in the file and so not returned.

    Raises:
        ValueError: the file lacks an expected array (its name is given).
    """
    path = Path(path)
    with np.load(path, allow_pickle=False) as data:

        def get(key):
            if key not in data.files:
                raise ValueError(f"{path} has no array {key!r}; not a reproductions file of this benchmark")
            return data[key]

        shape_name = str(get("shape"))
        goal = get("goal")
        demos = []
        k = 0
        while f"demo_{k}_times" in data.files:
            demos.append(_metrics.TimedPath(get(f"demo_{k}_times"), get(f"demo_{k}_positions")))
            k += 1
        if not demos:
            raise ValueError(f"{path} holds no demonstrations (demo_0_times missing)")
        rows = []
        for method in get("methods").tolist():
            for k, demo in enumerate(demos):
                prefix = f"{method}__{k}__"
                field_key = prefix + "field_velocities"
                kappa = float(get(prefix + "kappa"))
                values = _metrics.reproduction_metrics(
                    demo,
                    _metrics.TimedPath(get(prefix + "times"), get(prefix + "positions")),
                    goal,
                    field_velocities=data[field_key] if field_key in data.files else None,
                    kappa=None if math.isnan(kappa) else kappa,
                )
                rows.append(
                    {"shape": shape_name, "method": method, "demo": k, **values,
                     "auto_learned": int(bool(get(prefix + "auto_learned"))), "status": "ok"}
                )  # fmt: skip
    return rows


# -- tables ---------------------------------------------------------------------------------------
def write_table_csv(path: str | os.PathLike, rows: Sequence[dict], keys: Sequence[str]) -> None:
    """Write ``rows`` with the columns ``keys`` (floats with 10 significant digits), making the
    folder if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{row[k]:.10g}" if isinstance(row[k], float) else row[k]) for k in keys})


def read_table_csv(path: str | os.PathLike, keys: Sequence[str], name: str, *, ints=(), floats=()) -> list[dict]:
    """Read a table :func:`write_table_csv` wrote: the columns ``ints`` as ints, ``floats`` as
    floats, the others as strings.

    Raises:
        ValueError: the header is not ``keys`` (``name``, the kind of file, and its columns said).
    """
    keys = tuple(keys)
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        if tuple(reader.fieldnames or ()) != keys:
            raise ValueError(f"{path} does not have the {name} columns {keys}")
        rows = []
        for raw in reader:
            row = dict(raw)
            row.update({key: int(raw[key]) for key in ints})
            row.update({key: float(raw[key]) for key in floats})
            rows.append(row)
    return rows


def write_metrics_csv(path: Path, rows: Sequence[dict]) -> None:
    """Write rows with the columns :data:`ROW_KEYS` (floats with 10 significant digits)."""
    write_table_csv(path, rows, ROW_KEYS)


def read_metrics_csv(path: str | os.PathLike) -> list[dict]:
    """Read ``metrics.csv`` back: metric columns as floats, ``demo`` and ``auto_learned`` as ints.

    Raises:
        ValueError: the header is not :data:`ROW_KEYS`.
    """
    return read_table_csv(path, ROW_KEYS, "metrics.csv", ints=("demo", "auto_learned"), floats=_metrics.METRIC_NAMES)


def per_shape_means(rows: Sequence[dict], key: str) -> dict[tuple[str, str], float]:
    """(shape, method) -> mean of ``key`` over the demonstrations (NaN if any failed)."""
    groups: dict[tuple[str, str], list[float]] = {}
    for row in rows:
        groups.setdefault((row["shape"], row["method"]), []).append(float(row[key]))
    return {k: float(np.mean(v)) for k, v in groups.items()}


def winners(rows: Sequence[dict], key: str, methods: Sequence[str]) -> dict[str, str | None]:
    """shape -> the method (of ``methods``) with the lowest per-shape mean ``key``.

    Ties go to the method listed first; a shape where none ran maps to None.
    """
    means = per_shape_means(rows, key)
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    out = {}
    for shape in shapes:
        best, best_value = None, math.inf
        for method in methods:
            value = means.get((shape, method), math.nan)
            if not math.isnan(value) and value < best_value:
                best, best_value = method, value
        out[shape] = best
    return out


def _fmt(value: float, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def summarize(
    rows: Sequence[dict],
    methods: Sequence[str],
    seconds: Mapping[str, float] | None = None,
    failures: Mapping[str, Mapping[str, str]] | None = None,
    settings: str = "",
) -> str:
    """The markdown summary of a run.

    Args:
        rows: every ``metrics.csv`` row.
        methods: method names in table order.
        seconds: method -> wall time summed over shapes.
        failures: method -> {shape: reason} for methods that did not run.
        settings: a line describing the run (shapes, parameters).
    """
    shapes = list(dict.fromkeys(r["shape"] for r in rows))
    single = [s for s in shapes if s not in MULTI_PATTERN_SHAPES]
    keys = ("sea", "sea_recorded", "vrmse", "vrmse_field", "dtw", "frechet", "final_distance", "path_length", "duration", "kappa")
    means = {key: per_shape_means(rows, key) for key in keys}
    ratio_groups: dict[tuple[str, str], list[float]] = {}
    for row in rows:
        ratio_groups.setdefault((row["shape"], row["method"]), []).append(row["path_length"] / row["demo_path_length"])
    ratio = {k: float(np.mean(v)) for k, v in ratio_groups.items()}
    compared = [m for m in methods if not is_auto(m)]
    # shapes on which every method ran: means over them compare like with like
    common = [s for s in shapes if all(not math.isnan(means["sea"].get((s, m), math.nan)) for m in methods)]
    sea_win = winners(rows, "sea", compared)
    dtw_win = winners(rows, "dtw", compared)

    lines = ["# LASA benchmark summary", ""]
    if settings:
        lines += [settings, ""]
    lines += [
        "Per-demonstration metrics averaged per shape, then over shapes (protocol: `fml_drake.bench`, "
        "metrics: `fml_drake.metrics`). SEA in mm² with both curves resampled evenly in arc length; "
        "SEA rec. pairs the demonstration's recorded samples instead (the public LASA code's pairing, "
        "29 mm² for a demonstration against itself on average). Vrmse in mm/s, DTW (sum of aligned "
        "distances over 1000 points), Fréchet and distances in mm, durations in s. `single` = the "
        "single-pattern shapes of this run.",
        "",
        f"| method | shapes | SEA | SEA single ({len(single)}) | SEA common ({len(common)}) | SEA rec. "
        "| SEA rec. single | Vrmse | Vrmse field | DTW | DTW common | Fréchet | final dist (max) | length / demo "
        "| duration | SEA wins | DTW wins |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = {"all": shapes, "single": single, "common": common}
    lines += [_method_line(method, rows, groups, means, ratio, sea_win, dtw_win) for method in methods]
    lines += [
        "",
        "Means are over the shapes where the method ran (`shapes`); `common` means are over the shapes "
        "where every method ran. Wins count the shapes where a method has the lowest per-shape mean among "
        "the methods without auto-learning (auto-learning departs from the demonstrations by design); a "
        "shape where a method failed is not a win for it.",
        "",
    ]
    lines += _fml_section(rows, methods, shapes, means["sea"])
    lines += _per_shape_section(methods, shapes, means["sea"], sea_win, dtw_win)
    lines += _failures_section(failures or {})
    lines += _seconds_section(methods, seconds or {})
    return "\n".join(lines)


def _over(shape_list, table, method):
    """The mean of ``table``'s per-shape values of ``method`` over ``shape_list`` (where it ran), and their count."""
    values = [table.get((s, method), math.nan) for s in shape_list]
    values = [v for v in values if not math.isnan(v)]
    return (float(np.mean(values)) if values else math.nan), len(values)


def _method_line(method, rows, groups, means, ratio, sea_win, dtw_win) -> str:
    """One method's row of the summary table."""
    over, shapes, single, common = _over, groups["all"], groups["single"], groups["common"]
    sea_all, n_ran = over(shapes, means["sea"], method)
    final_values = [r["final_distance"] for r in rows if r["method"] == method and r["status"] == "ok"]
    final_max = max(final_values) if final_values else math.nan
    auto = is_auto(method)
    return (
        f"| {method} | {n_ran}/{len(shapes)} | {_fmt(sea_all)} | {_fmt(over(single, means['sea'], method)[0])} "
        f"| {_fmt(over(common, means['sea'], method)[0])} "
        f"| {_fmt(over(shapes, means['sea_recorded'], method)[0])} "
        f"| {_fmt(over(single, means['sea_recorded'], method)[0])} "
        f"| {_fmt(over(shapes, means['vrmse'], method)[0], 2)} "
        f"| {_fmt(over(shapes, means['vrmse_field'], method)[0], 2)} "
        f"| {_fmt(over(shapes, means['dtw'], method)[0])} | {_fmt(over(common, means['dtw'], method)[0])} "
        f"| {_fmt(over(shapes, means['frechet'], method)[0], 2)} "
        f"| {_fmt(over(shapes, means['final_distance'], method)[0], 3)} ({_fmt(final_max, 3)}) "
        f"| {_fmt(over(shapes, ratio, method)[0], 3)} | {_fmt(over(shapes, means['duration'], method)[0], 2)} "
        f"| {'–' if auto else sum(w == method for w in sea_win.values())} "
        f"| {'–' if auto else sum(w == method for w in dtw_win.values())} |"
    )


def _fml_section(rows, methods, shapes, sea) -> list[str]:
    """κ, auto-learning and the shapes each FML variant wins against every peer."""
    fml = [m for m in methods if m.startswith("fml")]
    peers = [m for m in methods if not m.startswith("fml")]
    if not fml:
        return []
    lines = ["## FML: κ, auto-learning, and shapes won against every peer", ""]
    lines += ["| method | mean κ | min κ | paths auto-learned | SEA better than every peer on |", "|---|---|---|---|---|"]
    for method in fml:
        kappas = [r["kappa"] for r in rows if r["method"] == method and not math.isnan(r["kappa"])]
        learned = sum(r["auto_learned"] for r in rows if r["method"] == method)
        total = sum(1 for r in rows if r["method"] == method)
        beats = 0
        for shape in shapes:
            mine = sea.get((shape, method), math.nan)
            theirs = [sea.get((shape, p), math.nan) for p in peers]
            theirs = [v for v in theirs if not math.isnan(v)]
            beats += int(not math.isnan(mine) and bool(theirs) and mine < min(theirs))
        lines.append(
            f"| {method} | {_fmt(float(np.mean(kappas)) if kappas else math.nan, 3)} "
            f"| {_fmt(min(kappas) if kappas else math.nan, 3)} | {learned}/{total} | {beats}/{len(shapes)} shapes |"
        )
    return lines + [""]


def _per_shape_section(methods, shapes, sea, sea_win, dtw_win) -> list[str]:
    lines = ["## Per shape: mean SEA (mm²) per method", ""]
    lines += ["| shape | " + " | ".join(methods) + " | SEA winner | DTW winner |"]
    lines += ["|---|" + "---|" * (len(methods) + 2)]
    for shape in shapes:
        cells = [_fmt(sea.get((shape, m), math.nan)) for m in methods]
        lines.append(f"| {shape} | " + " | ".join(cells) + f" | {sea_win[shape] or '–'} | {dtw_win[shape] or '–'} |")
    return lines + [""]


def _failures_section(failures) -> list[str]:
    if not failures:
        return []
    lines = ["## Methods that could not run", ""]
    for method, by_shape in failures.items():
        reasons: dict[str, list[str]] = {}
        for shape, reason in by_shape.items():
            reasons.setdefault(reason, []).append(shape)
        for reason, where in reasons.items():
            lines.append(f"- **{method}** on {len(where)} shape(s) ({', '.join(where)}): {reason}")
    return lines + [""]


def _seconds_section(methods, seconds) -> list[str]:
    if not seconds:
        return []
    lines = ["## Wall time (learning and reproducing, summed over shapes)", ""]
    lines += ["| method | seconds |", "|---|---|"]
    lines += [f"| {m} | {seconds.get(m, 0.0):.2f} |" for m in methods]
    return lines + [""]


