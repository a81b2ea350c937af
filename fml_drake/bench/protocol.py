"""The LASA benchmark's runs: every method on every shape, and sweeps of sat x aoi.

:func:`run_benchmark` runs one job per shape (every method on it, its metric rows, its
reproductions file and figure as bytes), :func:`run_sweep` one job per shape and (sat,
aoi) cell; both hand their jobs to :func:`fml_drake.bench.jobs.run_jobs`, so they run
here, on a local Dask cluster (the default) or on an existing one, with the same
numbers. This process writes every file from what the jobs return.

Units: millimetres and seconds.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fml_drake import metrics as _metrics

from .data import SHAPE_NAMES, Shape, check_shape_names, load_shape
from .figures import render_overview, render_shape_figure, render_sweep
from .jobs import JobFailure, default_workers, run_jobs
from .methods import (
    GRID_MARGIN_MM, GRID_RESOLUTION_MM, IMPROVED_VARIANTS, FmlMethod, FmlVariant, Reproduction,
    MethodOutcome, build_method, fml_variants, is_auto, method_names,
)  # fmt: skip
from .per_point import per_point_rows, summarize_per_point, write_per_point_csv
from .report import per_shape_means, save_reproductions, summarize, write_metrics_csv


@dataclass
class ShapeOutcome:
    """Every method's result on one shape, plus its metric rows (``metrics.csv``) and its per-point
    rows (``per_point.csv``)."""

    shape: str
    methods: list[MethodOutcome]
    rows: list[dict]
    per_point: list[dict] = field(default_factory=list)


def metric_rows(shape: Shape, outcome: MethodOutcome) -> list[dict]:
    """The ``metrics.csv`` rows of one method on one shape (NaN rows if it failed)."""
    rows = []
    for index, demo in enumerate(shape.demonstrations):
        row = {"shape": shape.name, "method": outcome.name, "demo": index}
        if outcome.error is None:
            reproduction = outcome.reproductions[index]
            values = _metrics.reproduction_metrics(
                demo.timed,
                _metrics.TimedPath(reproduction.times, reproduction.positions),
                shape.goal,
                field_velocities=reproduction.field_velocities,
                kappa=reproduction.kappa,
            )
            row.update(values, auto_learned=int(reproduction.auto_learned), status="ok")
        else:
            row.update({k: float("nan") for k in _metrics.METRIC_NAMES}, auto_learned=0, status=outcome.error)
        rows.append(row)
    return rows


def run_method(method_name: str, shape: Shape, sat=None, aoi_mm=None) -> MethodOutcome:
    """Build and run one method on one shape; failures are caught and described."""
    start = time.perf_counter()
    try:
        method = build_method(method_name, sat, aoi_mm)
        reproductions = method.reproduce(shape)
        if len(reproductions) != len(shape.demonstrations):
            raise RuntimeError(f"returned {len(reproductions)} reproductions for {len(shape.demonstrations)} starts")
        return MethodOutcome(method_name, reproductions, time.perf_counter() - start, None, method.figure_field())
    except ImportError as error:
        reason = f"cannot run: missing library ({error})"
    except Exception as error:  # a peer failing on a shape must not stop the benchmark
        reason = f"failed: {type(error).__name__}: {error}"
    return MethodOutcome(method_name, [], time.perf_counter() - start, " ".join(reason.split()))


@dataclass
class ShapeReport:
    """What a shape job returns: rows, timings, failures of methods and the files to write.

    Attributes:
        shape: the shape's name.
        rows: its ``metrics.csv`` rows.
        seconds: method -> wall time of learning and reproducing.
        errors: method -> why it could not run (methods that ran are absent).
        files: path relative to the output folder -> bytes (reproductions, figure).
        per_point: its ``per_point.csv`` rows.
    """

    shape: str
    rows: list[dict]
    seconds: dict[str, float]
    errors: dict[str, str]
    files: dict[str, bytes]
    per_point: list[dict] = field(default_factory=list)


def evaluate_shape(shape: Shape, methods: Sequence[str], sat: float | None = None,
                   aoi_mm: float | None = None) -> ShapeOutcome:  # fmt: skip
    """Run every method on one shape (failures of a method are caught and described)."""
    outcomes = [run_method(name, shape, sat, aoi_mm) for name in methods]
    rows = [row for outcome in outcomes for row in metric_rows(shape, outcome)]
    per_point = [row for outcome in outcomes for row in per_point_rows(shape, outcome)]
    return ShapeOutcome(shape.name, outcomes, rows, per_point)


def shape_job(arguments: tuple) -> ShapeReport:
    """One shape of :func:`run_benchmark`: ``(shape, methods, sat, aoi_mm, figures, data_dir)``."""
    shape_name, methods, sat, aoi_mm, figures, data_dir = arguments
    shape = load_shape(shape_name, data_dir)
    outcome = evaluate_shape(shape, methods, sat, aoi_mm)
    files = {}
    buffer = io.BytesIO()
    save_reproductions(buffer, shape, outcome.methods)
    files[f"reproductions/{shape_name}.npz"] = buffer.getvalue()
    if figures:
        buffer = io.BytesIO()
        render_shape_figure(buffer, shape, outcome.methods, outcome.rows)
        files[f"figures/{shape_name}.png"] = buffer.getvalue()
    # Fields and reproductions stay in the job: the caller needs rows, timings and files.
    return ShapeReport(
        shape_name, outcome.rows, {m.name: m.seconds for m in outcome.methods},
        {m.name: m.error for m in outcome.methods if m.error is not None}, files, outcome.per_point,
    )  # fmt: skip


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` wrote and measured.

    Attributes:
        out_dir: output folder.
        rows: every ``metrics.csv`` row.
        methods: method names in table order.
        seconds: wall time of the whole run.
        summary: the markdown summary text.
        failures: shape jobs that did not return (their shapes have no rows).
        per_point_rows: every ``per_point.csv`` row. per_point_summary: the ``per_point.md`` text.
    """

    out_dir: Path
    rows: list[dict]
    methods: list[str]
    seconds: float
    summary: str
    failures: list[JobFailure] = field(default_factory=list)
    per_point_rows: list[dict] = field(default_factory=list)
    per_point_summary: str = ""



def run_benchmark(
    shapes: Sequence[str] | None = None,
    out_dir: str | os.PathLike = "out/lasa",
    methods: Sequence[str] | None = None,
    sat: float | None = None,
    aoi_mm: float | None = None,
    figures: bool = True,
    workers: int | None = None,
    progress: bool = True,
    data_dir=None,
    scheduler: str | None = None,
) -> BenchmarkResult:
    """Run the benchmark and write every output (see :mod:`fml_drake.bench`).

    Args:
        shapes: shape names (default: all 30).
        out_dir: output folder, created if needed.
        methods: method names (default: every FML variant and every peer).
        sat, aoi_mm: parameters of the paper-faithful FML variants.
        figures: write the per-shape figures and the overview sheet.
        workers: worker processes of the local cluster (default: the cores); 1 runs
            the shapes one after the other in this process. Results do not depend on it.
        progress: show a progress bar.
        data_dir: folder of the ``.mat`` files (default: the package's).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).

    A shape whose job fails is listed in ``failures`` (and in ``summary.md``); the
    other shapes are written as usual.
    """
    start = time.perf_counter()
    shapes = list(SHAPE_NAMES) if shapes is None else check_shape_names(shapes)
    known = method_names(sat, aoi_mm)
    methods = known if methods is None else list(methods)
    for name in methods:  # unknown names fail before any work
        if name not in known:
            raise ValueError(f"unknown method {name!r}; known: {', '.join(known)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(name, methods, sat, aoi_mm, figures, data_dir) for name in shapes]

    def write_files(_index, report: ShapeReport) -> None:
        for relative, content in report.files.items():
            target = out_dir / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(content)
        report.files = {}  # written: no need to keep them

    results = run_jobs(shape_job, jobs, [f"shape={name}" for name in shapes], workers=workers, scheduler=scheduler,
                       progress=progress, description="LASA shapes", on_result=write_files)  # fmt: skip
    rows, seconds, failures = _gathered(results.values, methods)
    write_metrics_csv(out_dir / "metrics.csv", rows)
    per_point = [row for report in results.values if report is not None for row in report.per_point]
    write_per_point_csv(out_dir / "per_point.csv", per_point)
    per_point_summary = summarize_per_point(per_point, methods)
    (out_dir / "per_point.md").write_text(per_point_summary)
    elapsed = time.perf_counter() - start
    paper = fml_variants(sat, aoi_mm)["fml-paper"]
    where = f"scheduler {scheduler}" if scheduler else (
        "this process" if workers == 1 else f"a local cluster of {workers or default_workers()} worker(s)")
    settings = (
        f"Shapes: {len(shapes)}; FML grid {GRID_RESOLUTION_MM} mm cells (1 px), margin {GRID_MARGIN_MM} mm; "
        f"paper-faithful: {paper.describe()}; improved variants: "
        + "; ".join(variant.describe() for variant in IMPROVED_VARIANTS.values())
        + f". Wall time {elapsed:.1f} s on {where}."
    )
    summary = summarize(rows, methods, seconds, failures, settings)
    if results.failures:
        summary += "\n## Shapes whose job failed (no rows)\n\n" + "".join(f"- {f}\n" for f in results.failures)
    (out_dir / "summary.md").write_text(summary + "\n")
    ran = [name for name, value in zip(shapes, results.values) if value is not None]
    if figures and ran:
        _render_overview(out_dir, rows, methods, ran)
    return BenchmarkResult(out_dir, rows, methods, time.perf_counter() - start, summary, results.failures,
                           per_point, per_point_summary)


def _gathered(reports, methods) -> tuple[list, dict, dict]:
    """Every shape's rows, each method's summed seconds and its failures by shape, in shape order."""
    rows, seconds, failures = [], {m: 0.0 for m in methods}, {}
    for report in reports:  # in shape order, whatever order the jobs finished in
        if report is None:
            continue
        rows.extend(report.rows)
        for method, value in report.seconds.items():
            seconds[method] += value
        for method, reason in report.errors.items():
            failures.setdefault(method, {})[report.shape] = reason
    return rows, seconds, failures


def _render_overview(out_dir: Path, rows, methods, ran) -> None:
    """The overview sheet, the best FML variant (lowest mean SEA) highlighted beside the DMP."""
    sea = per_shape_means(rows, "sea")
    fml = [m for m in methods if m.startswith("fml") and not is_auto(m)]

    def mean_sea(method):
        values = [sea.get((s, method), math.nan) for s in ran]
        return np.nanmean(values) if not all(math.isnan(v) for v in values) else math.inf

    highlight = min(fml, key=mean_sea) if fml else methods[0]
    second = "dmp" if "dmp" in methods and highlight != "dmp" else None
    render_overview(out_dir / "figures" / "overview.png", out_dir / "reproductions", ran, highlight, second)


SWEEP_SHAPES = ("Angle", "CShape", "GShape", "Sine", "WShape")
SWEEP_SATS = (0.002, 0.005, 0.02, 0.05, 0.1, 0.3)
SWEEP_AOIS_MM = (0.5, 1.0, 2.5, 5.0, 10.0)
SWEEP_VARIANTS = ("fml-paper",)
"""The FML configurations ``--sweep`` varies sat and aoi of (``fml-narrow`` differs
from ``fml-paper`` only in sat and aoi, so one heat map shows both)."""


def sweep_job(arguments: tuple) -> float:
    """One cell and shape of :func:`run_sweep`: ``(shape, variant, sat, aoi_mm, data_dir)`` -> mean SEA, mm².

    Raises whatever stops the variant on the shape (an invalid sat, a path not found, ...).
    """
    shape_name, variant, sat, aoi_mm, data_dir = arguments
    shape = load_shape(shape_name, data_dir)
    name = variant.name.removesuffix("-auto")
    swept = FmlVariant(name, variant.config.replace(auto_learning=False), variant.resolution_mm).with_tube(sat, aoi_mm)
    outcome = MethodOutcome(swept.name, FmlMethod(swept).reproduce(shape))
    return float(np.mean([r["sea"] for r in metric_rows(shape, outcome)]))


@dataclass
class SweepResult:
    """What :func:`run_sweep` measured.

    Attributes:
        table: mean SEA per (sat, aoi), shape (len(sats), len(aois_mm)), mm²; NaN
            in a cell where a job failed.
        failures: the failed jobs, each naming its shape, sat and aoi.
    """

    table: np.ndarray
    failures: list[JobFailure]


def run_sweep(
    shapes: Sequence[str] = SWEEP_SHAPES,
    out_dir: str | os.PathLike = "out/lasa",
    sats: Sequence[float] | None = None,
    aois_mm: Sequence[float] | None = None,
    variant: str = "fml-paper",
    workers: int | None = None,
    progress: bool = True,
    data_dir=None,
    scheduler: str | None = None,
) -> SweepResult:
    """Mean SEA of one FML configuration (no auto-learning) over sat x aoi.

    ``sats`` and ``aois_mm`` default to :data:`SWEEP_SATS` and :data:`SWEEP_AOIS_MM`.
    Every other learner option is the variant's; one job per shape and cell (see
    :func:`run_benchmark` for ``workers`` and ``scheduler``). Writes
    ``sweep/sweep_<variant>.csv`` (columns sat, aoi_mm, mean_sea_mm2; empty where a
    job failed) and the heat map ``sweep/sweep_<variant>.png`` with the benchmark's
    variants of the swept family framed. The paper-faithful (0.1, 5 mm) and
    ``fml-narrow`` (0.005, 1 mm) settings are cells of the default grid.
    """
    shapes = check_shape_names(shapes)
    sats = SWEEP_SATS if sats is None else tuple(sats)
    aois_mm = SWEEP_AOIS_MM if aois_mm is None else tuple(aois_mm)
    variants = fml_variants()
    if variant not in variants:
        raise ValueError(f"unknown FML variant {variant!r}; known: {', '.join(variants)}")
    combos = [(s, a) for s in sats for a in aois_mm]
    jobs = [(name, variants[variant], s, a, data_dir) for s, a in combos for name in shapes]
    labels = [f"{variant} shape={name} sat={s:g} aoi_mm={a:g}" for s, a in combos for name in shapes]
    results = run_jobs(sweep_job, jobs, labels, workers=workers, scheduler=scheduler, progress=progress,
                       description=f"{variant} sat x aoi")  # fmt: skip
    values = [math.nan if value is None else value for value in results.values]
    table = np.array(values, dtype=float).reshape(len(sats), len(aois_mm), len(shapes)).mean(axis=2)
    folder = Path(out_dir) / "sweep"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"sweep_{variant}.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["sat", "aoi_mm", "mean_sea_mm2"])
        for i, s in enumerate(sats):
            for j, a in enumerate(aois_mm):
                writer.writerow([f"{s:g}", f"{a:g}", "" if math.isnan(table[i, j]) else f"{table[i, j]:.6g}"])
    render_sweep(folder / f"sweep_{variant}.png", sats, aois_mm, table,
                 f"{variant} family: mean SEA (mm²) over {', '.join(shapes)}",
                 _sweep_marks(variant, sats, aois_mm))  # fmt: skip
    return SweepResult(table, results.failures)


def _sweep_marks(variant: str, sats, aois_mm) -> dict[tuple[int, int], str]:
    """Cells of the sweep grid that are benchmark variants of the swept family."""
    variants = fml_variants()
    tube = ("sat", "aoi", "auto_learning", "kappa_threshold")

    def family(candidate: FmlVariant):
        options = {k: v for k, v in candidate.config.to_dict().items() if k not in tube}
        return options, candidate.resolution_mm

    marks = {}
    for name, candidate in variants.items():
        if is_auto(name) or family(candidate) != family(variants[variant]):
            continue
        if candidate.config.sat in sats and candidate.aoi_mm in aois_mm:
            marks[(list(sats).index(candidate.config.sat), list(aois_mm).index(candidate.aoi_mm))] = name
    return marks
