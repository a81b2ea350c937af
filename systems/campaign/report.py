"""A campaign's files: the results CSV, the markdown table, the figures, the failures to replay.

Everything here reads the rows of :func:`~fml_drake.systems.campaign.evaluate.run_scene`
(:data:`~fml_drake.systems.campaign.evaluate.COLUMNS`) and writes plain files:

- ``results.csv``: one row per scene and method; ``scenes.csv``: one row per scene (its
  obstacles, goal, the scenario file);
- ``table.md``: per method, success rate, executed collisions, plan time (median, 90th
  percentile), DTW, Fréchet, path length and clearance (medians over its successful runs),
  plans the check rejected; then the targets, measured; then the failures with their
  replay commands (also ``failures.md``);
- ``campaign_success_obstacles.png`` (success against the number of obstacles),
  ``campaign_success_goal_distance.png`` (against the goal's distance from the demonstrations'
  ends), ``campaign_plan_time.png`` (plan-time distributions, log scale).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import pathlib
from dataclasses import dataclass, field

import numpy as np

from fml_drake.systems.campaign.evaluate import COLUMNS

__all__ = ["CampaignResult", "FIGURES", "prepare_campaign", "write_record", "write_tables", "summarize", "targets",
           "write_report", "write_results_csv", "write_scenes_csv"]

FIGURES = ("campaign_success_obstacles.png", "campaign_success_goal_distance.png", "campaign_plan_time.png")
GOAL_DISTANCE_BINS = (0.0, 0.08, 0.12, 0.16, 0.20, 1.0)  # m


@dataclass
class CampaignResult:
    """What a campaign run did: the rows, scenes, jobs that failed, files, wall time (s)."""

    rows: list
    specs: list
    failures: list
    files: dict = field(default_factory=dict)
    wall_s: float = 0.0


def prepare_campaign(out_dir, scenes: int, seed: int, first: int) -> tuple[pathlib.Path, pathlib.Path]:
    """(out_dir, its ``scenes`` folder), made; the scene range checked first.

    Raises:
        ValueError: fewer than one scene, a negative seed or first index.
    """
    if int(scenes) < 1 or int(seed) < 0 or int(first) < 0:
        raise ValueError(f"a campaign needs scenes >= 1, seed >= 0 and first >= 0, got {scenes}, {seed}, {first}")
    out_dir = pathlib.Path(out_dir)
    scene_dir = out_dir / "scenes"
    scene_dir.mkdir(parents=True, exist_ok=True)
    return out_dir, scene_dir


def write_record(out_dir, record: dict) -> pathlib.Path:
    """``campaign.json``: ``record`` with the machine's load average at the end."""
    record = dict(record, load_average=list(os.getloadavg()) if hasattr(os, "getloadavg") else None)
    path = pathlib.Path(out_dir) / "campaign.json"
    path.write_text(json.dumps(record, indent=2), encoding="utf-8")
    return path


def write_tables(out_dir, written: dict, lines: list, failures: list, heading: str, figures: dict) -> dict:
    """``table.md`` (``lines``, then ``heading`` with the count and the ``failures`` table),
    ``failures.md``, and each figure (name -> a function of its path) into ``written``."""
    out_dir = pathlib.Path(out_dir)
    lines = lines + ["", f"{heading} ({len(failures) - 2}):", ""] + failures
    written["table"] = out_dir / "table.md"
    written["table"].write_text("\n".join(lines) + "\n", encoding="utf-8")
    written["failures"] = out_dir / "failures.md"
    written["failures"].write_text("\n".join(failures) + "\n", encoding="utf-8")
    for name, draw in figures.items():
        written[name] = out_dir / name
        draw(written[name])
    return written


def write_results_csv(path, rows, columns=COLUMNS) -> pathlib.Path:
    """One line per row, the ``columns`` in order (floats with 6 significant digits, NaN empty)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as file:
        writer = csv.DictWriter(file, fieldnames=list(columns))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row[k]) for k in columns})
    return path


def _cell(value):
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def write_scenes_csv(path, specs, files: dict) -> pathlib.Path:
    """One row per scene: index, obstacle count and shapes, the mid-motion one's time, goal, file."""
    path = pathlib.Path(path)
    with path.open("w", newline="", encoding="utf-8") as file:
        writer = csv.writer(file)
        writer.writerow(["scene", "seed", "obstacles", "shapes", "appears_at_s", "goal_x", "goal_y", "goal_z",
                         "goal_distance_from_ends_m", "scenario"])
        for spec in specs:
            late = [o.appears_at for o in spec.obstacles if o.appears_at > 0]
            writer.writerow([spec.index, spec.seed, len(spec.obstacles), " ".join(o.shape for o in spec.obstacles),
                             f"{late[0]:g}" if late else "", *[f"{v:.4f}" for v in spec.goal],
                             f"{spec.goal_distance_from_ends:.4f}", files[spec.index]])
    return path


def _planned(row) -> bool:
    """Whether the run planned at all (a plan made, or one that failed: its time counts too)."""
    return bool(row["plans"] or row.get("failed_plans", 0))


def _median(values) -> float:
    values = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(values)) if values else math.nan


def _percentile(values, q) -> float:
    values = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    return float(np.percentile(values, q)) if values else math.nan


def summarize(rows, methods) -> dict:
    """Per method: scenes, successes, rate, executed collisions, medians (see the module docstring)."""
    summary = {}
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        good = [r for r in mine if r["success"]]
        summary[method] = {
            "scenes": len(mine), "successes": len(good), "success_rate": len(good) / len(mine) if mine else math.nan,
            "executed_collisions": sum(1 for r in mine if r["executed_collision"]),
            "appeared_on_arm": sum(1 for r in mine if r.get("appeared_on_arm")),
            "plan_time_median_s": _median([r["plan_time_s"] for r in mine if _planned(r)]),
            "plan_time_p90_s": _percentile([r["plan_time_s"] for r in mine if _planned(r)], 90),
            "first_plan_time_median_s": _median([r["first_plan_time_s"] for r in mine]),
            "dtw_median_mm": _median([r["dtw_mm"] for r in good]),
            "frechet_median_mm": _median([r["frechet_mm"] for r in good]),
            "path_length_median_m": _median([r["path_length_m"] for r in good]),
            "min_clearance_median_mm": _median([r["min_clearance_mm"] for r in good]),
            "rejected_plans_mean": float(np.mean([r["rejected_plans"] for r in mine])) if mine else math.nan,
            "wall_median_s": _median([r["wall_s"] for r in mine]),
        }
    return summary


def _common_median(rows, a: str, b: str, column: str) -> tuple[float, float, int]:
    """Medians of ``column`` for methods a and b over the scenes both succeeded on, and their count."""
    ok = {m: {r["scene"]: r[column] for r in rows if r["method"] == m and r["success"]} for m in (a, b)}
    both = sorted(set(ok[a]) & set(ok[b]))
    return _median([ok[a][s] for s in both]), _median([ok[b][s] for s in both]), len(both)


def targets(rows, summary) -> list:
    """The issue's targets as (target, measured, met: True/False/None when not measurable)."""
    out = []
    if "fml" in summary and "trajopt" in summary:
        f, t = summary["fml"], summary["trajopt"]
        out.append(("FML success rate >= trajectory optimisation's",
                    f"{f['success_rate']:.1%} vs {t['success_rate']:.1%}", f["success_rate"] >= t["success_rate"]))
        ratio = t["plan_time_median_s"] / f["plan_time_median_s"] if f["plan_time_median_s"] > 0 else math.nan
        out.append(("FML median plan time >= 10x lower than trajectory optimisation's",
                    f"{f['plan_time_median_s']:.3g} s vs {t['plan_time_median_s']:.3g} s ({ratio:.3g}x)",
                    None if math.isnan(ratio) else ratio >= 10))
    for dmp in ("dmp", "dmp_tuned"):
        if "fml" in summary and dmp in summary:
            a, b, n = _common_median(rows, "fml", dmp, "dtw_mm")
            out.append((f"FML DTW <= {dmp}'s (medians over the {n} scenes both succeeded on)",
                        f"{a:.1f} mm vs {b:.1f} mm", None if n == 0 else a <= b))
    collided = {m: s["executed_collisions"] for m, s in summary.items()}
    out.append(("0 executed collisions for every method",
                ", ".join(f"{m} {c}" for m, c in collided.items()), all(c == 0 for c in collided.values())))
    return out


def _format(value, digits=3) -> str:
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.{digits}g}"
    return str(value)


def _failures(rows, files: dict) -> list:
    lines = ["| scene | method | status | reason | replay |", "|---|---|---|---|---|"]
    for r in rows:
        if r["success"]:
            continue
        reason = r["reason"].replace("|", "/")
        lines.append(f"| {r['scene']} | {r['method']} | {r['status']} | {reason} | "
                     f"`fml-drake loop --scenario {files[r['scene']]}` |")
    return lines


def markdown_table(summary) -> list:
    lines = ["| method | scenes | success | executed collisions | touched by what appeared | plan time median (s) | "
             "plan time p90 (s) | DTW median (mm) | Fréchet median (mm) | path length median (m) | "
             "clearance median (mm) | rejected plans / run | wall / run median (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for method, s in summary.items():
        lines.append(f"| {method} | {s['scenes']} | {s['successes']} ({s['success_rate']:.0%}) | "
                     f"{s['executed_collisions']} | {s.get('appeared_on_arm', 0)} | {_format(s['plan_time_median_s'])} | "
                     f"{_format(s['plan_time_p90_s'])} | "
                     f"{_format(s['dtw_median_mm'])} | {_format(s['frechet_median_mm'])} | "
                     f"{_format(s['path_length_median_m'])} | {_format(s['min_clearance_median_mm'])} | "
                     f"{_format(s['rejected_plans_mean'])} | {_format(s['wall_median_s'])} |")
    return lines


def cost_lines(rows, methods, wall_s: float, scenes: int, target_scenes: int = 500) -> list:
    """What each method cost (the sum of its runs' wall, worker seconds) and what
    ``target_scenes`` scenes would take at this run's rate (``wall_s`` for ``scenes`` scenes)."""
    spent = {m: sum(float(r["wall_s"]) for r in rows if r["method"] == m) for m in methods}
    total = sum(spent.values())
    lines = ["What each method cost (worker time: the sum of its runs' wall, station build, simulation and "
             "measures):", "", "| method | worker time (s) | share |", "|---|---|---|"]
    lines += [f"| {m} | {spent[m]:.0f} | {spent[m] / total:.0%} |" if total > 0 else f"| {m} | 0 | - |" for m in methods]
    if scenes > 0 and wall_s > 0:
        lines += ["", f"At this run's rate ({wall_s:.0f} s of wall for {scenes} scene{'s' if scenes != 1 else ''}, "
                      f"teaching and learning once per worker included) {target_scenes} scenes "
                      f"would take about {wall_s / scenes * target_scenes / 60:.0f} minutes."]
    return lines


def write_report(out_dir, rows, specs, files: dict, methods, *, header: str = "", wall_s: float = 0.0) -> dict:
    """Write ``results.csv``, ``scenes.csv``, ``table.md``, ``failures.md`` and the figures in ``out_dir``.

    ``wall_s``: the campaign's wall time, for what each method cost and what 500 scenes would take
    (:func:`cost_lines`; 0 leaves the estimate out).

    Returns:
        file kind -> path.
    """
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"results": write_results_csv(out_dir / "results.csv", rows),
               "scenes": write_scenes_csv(out_dir / "scenes.csv", specs, files)}
    summary = summarize(rows, methods)
    lines = ([header, ""] if header else []) + markdown_table(summary)
    lines += ["", "| target | measured | met |", "|---|---|---|"]
    for target, measured, met in targets(rows, summary):
        lines.append(f"| {target} | {measured} | {'-' if met is None else ('yes' if met else 'no')} |")
    lines += [""] + cost_lines(rows, methods, wall_s, len({r["scene"] for r in rows}))
    drawings = (_success_by_obstacles, _success_by_goal_distance, _plan_times)
    return write_tables(out_dir, written, lines, _failures(rows, files), "Runs that did not succeed",
                        {name: functools.partial(draw, rows=rows, methods=methods)
                         for name, draw in zip(FIGURES, drawings)})


def _bars(axes, groups, rows, methods, key) -> None:
    width = 0.8 / max(len(methods), 1)
    for k, method in enumerate(methods):
        rates = []
        for group in groups:
            mine = [r for r in rows if r["method"] == method and key(r) == group]
            rates.append(100 * np.mean([r["success"] for r in mine]) if mine else np.nan)
        axes.bar(np.arange(len(groups)) + (k - (len(methods) - 1) / 2) * width, rates, width, label=method)
    axes.set_ylabel("success (%)")
    axes.set_ylim(0, 130)  # room above 100 % for the legend, so it covers no bar
    axes.set_yticks(range(0, 101, 20))
    axes.legend(fontsize=8, ncol=len(methods), loc="upper center")


def _success_by_obstacles(path, rows, methods) -> None:
    from fml_drake.bench.figures import _new_figure, _save  # lazy: matplotlib loads only when a figure is drawn

    figure = _new_figure(7, 4, layout="constrained")
    axes = figure.add_subplot()
    groups = sorted({r["obstacles"] for r in rows})
    _bars(axes, groups, rows, methods, lambda r: r["obstacles"])
    counts = [len({r['scene'] for r in rows if r['obstacles'] == g}) for g in groups]
    axes.set_xticks(range(len(groups)), [f"{g} ({n} scenes)" for g, n in zip(groups, counts)])
    axes.set_xlabel("obstacles in the scene")
    axes.set_title("Success against the number of obstacles")
    _save(figure, path)


def _success_by_goal_distance(path, rows, methods) -> None:
    from fml_drake.bench.figures import _new_figure, _save  # lazy: matplotlib loads only when a figure is drawn

    edges = GOAL_DISTANCE_BINS
    figure = _new_figure(7, 4, layout="constrained")
    axes = figure.add_subplot()

    def bin_of(r):
        return int(np.searchsorted(edges, r["goal_distance_from_ends_m"], side="right") - 1)

    groups = list(range(len(edges) - 1))
    _bars(axes, groups, rows, methods, bin_of)
    counts = [len({r["scene"] for r in rows if bin_of(r) == g}) for g in groups]
    labels = [f"{edges[g] * 100:.0f}-{edges[g + 1] * 100:.0f} cm ({n})" if g < len(groups) - 1
              else f">{edges[g] * 100:.0f} cm ({n})" for g, n in zip(groups, counts)]
    axes.set_xticks(range(len(groups)), labels, fontsize=8)
    axes.set_xlabel("goal's distance from the nearest demonstration end (scenes)")
    axes.set_title("Success against the goal's distance from the demonstrations' ends")
    _save(figure, path)


def _plan_times(path, rows, methods) -> None:
    from fml_drake.bench.figures import _new_figure, _save  # lazy: matplotlib loads only when a figure is drawn

    figure = _new_figure(7, 4, layout="constrained")
    axes = figure.add_subplot()
    data = [[max(r["plan_time_s"], 1e-4) for r in rows if r["method"] == m and _planned(r)] for m in methods]
    shown = [(m, d) for m, d in zip(methods, data) if d]
    if shown:
        axes.boxplot([d for _, d in shown], whis=(5, 95))
        axes.set_xticks(range(1, len(shown) + 1), [m for m, _ in shown])
    axes.set_yscale("log")
    axes.set_ylabel("plan time per run, all plans (s, wall)")
    axes.set_title("Plan time (whiskers 5-95 %)")
    _save(figure, path)
