"""A moving-obstacle campaign: its runs on Dask, and its files.

:func:`run_moving_campaign` runs FML's perceiving station on scenes ``first .. first + N - 1``
of a seed (:mod:`~fml_drake.systems.campaign.moving`), one job per scene, on the benchmark's
job machinery (a ``LocalCluster`` on 127.0.0.1 by default, or an existing scheduler), and
writes in its output folder:

- ``scenes/moving_<i>.scenario.yaml``: each scene, to replay with ``fml-drake loop --scenario FILE``;
- ``results.csv``: one row per scene (:data:`~fml_drake.systems.campaign.moving.MOVING_COLUMNS`);
- ``table.md``: the outcomes (reached, held still and ``blocked``, other endings), the executed
  collisions against the bodies' true pose (while the arm moves, and apart, into an arm at
  rest), the stops and replans, and every run that did not reach its goal, with its reason and
  replay command (also ``failures.md``);
- ``moving_outcomes_speed.png`` (how runs ended against the body's speed),
  ``moving_clearance.png`` (the smallest arm-body distance of each run);
- ``campaign.json``: the arguments, wall times, jobs that failed and the summary.
"""

from __future__ import annotations

import functools
import math
import pathlib
import time

import numpy as np

from fml_drake.systems.campaign.moving import MOVING_BASE, MOVING_COLUMNS, MovingJob, run_moving_job, write_moving_scene
from fml_drake.systems.campaign.report import (CampaignResult, _median, prepare_campaign, write_record,
                                               write_results_csv, write_tables)

__all__ = ["MOVING_FIGURES", "run_moving_campaign", "summarize_moving", "write_moving_report"]

MOVING_FIGURES = ("moving_outcomes_speed.png", "moving_clearance.png")
SPEED_BINS = (0.03, 0.06, 0.09, 0.12, 0.151)  # m/s


def run_moving_campaign(scenes: int = 100, seed: int = 0, *, out_dir="out/moving_campaign", base: str = MOVING_BASE,
                        first: int = 0, workers: int | None = None, scheduler: str | None = None,
                        progress: bool = True):
    """Run FML on moving scenes ``first .. first + scenes - 1`` of ``seed`` and write ``out_dir``.

    Returns:
        a :class:`~fml_drake.systems.campaign.report.CampaignResult`.

    Raises:
        ValueError: no scenes, a negative seed or index.
        OSError: the scheduler cannot be reached.
    """
    from fml_drake.bench.jobs import run_jobs  # lazy: the bench extra (Dask, tqdm)

    out_dir, scene_dir = prepare_campaign(out_dir, scenes, seed, first)
    started = time.perf_counter()
    jobs = [MovingJob(seed=int(seed), index=i, base=str(base)) for i in range(int(first), int(first) + int(scenes))]
    files = {}

    def on_result(_, outcome):
        files[outcome.spec.index] = str(write_moving_scene(outcome.spec, scene_dir).resolve())

    results = run_jobs(run_moving_job, jobs, [f"seed {seed} moving scene {job.index}" for job in jobs],
                       workers=workers, scheduler=scheduler, progress=progress, description="moving scenes",
                       on_result=on_result)
    outcomes = sorted((v for v in results.values if v is not None), key=lambda o: o.spec.index)
    rows = [o.row for o in outcomes]
    wall = time.perf_counter() - started
    header = (f"Moving-obstacle campaign: seed {seed}, scenes {first}-{first + scenes - 1} ({len(outcomes)} run, "
              f"{len(results.failures)} failed jobs), base scenario {base!r}, {wall:.0f} s wall")
    written = write_moving_report(out_dir, rows, files, header=header) if rows else {}
    written["campaign"] = write_record(out_dir, {
        "kind": "moving", "seed": int(seed), "scenes": int(scenes), "first": int(first), "base": str(base),
        "scheduler": scheduler, "workers": workers, "wall_s": wall, "failed_jobs": [str(f) for f in results.failures],
        "summary": summarize_moving(rows) if rows else {}})
    return CampaignResult(rows=rows, specs=[o.spec for o in outcomes], failures=results.failures,
                          files={k: str(v) for k, v in written.items()}, wall_s=wall)


def summarize_moving(rows) -> dict:
    """Counts and medians over a moving campaign's rows."""
    n = len(rows)
    statuses = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    ended = [r for r in rows if not r["reached"]]
    return {
        "runs": n,
        "reached": sum(1 for r in rows if r["reached"]),
        "statuses": dict(sorted(statuses.items())),
        "runs_colliding_while_arm_moves": sum(1 for r in rows if r["colliding_steps_while_arm_moves"] > 0),
        "colliding_steps_while_arm_moves": int(sum(r["colliding_steps_while_arm_moves"] for r in rows)),
        "runs_colliding_arm_at_rest": sum(1 for r in rows if r["colliding_steps_arm_at_rest"] > 0),
        "colliding_steps_arm_at_rest": int(sum(r["colliding_steps_arm_at_rest"] for r in rows)),
        "runs_colliding_static": sum(1 for r in rows if _positive(r["colliding_steps_static"])),
        "not_reached_without_reason": sum(1 for r in ended if not str(r["reason"]).strip()),
        "not_reached_not_at_rest": sum(1 for r in ended if r["ended_at_rest"] is not True),
        "runs_stopped": sum(1 for r in rows if r["stops"] > 0),
        "runs_replanned": sum(1 for r in rows if r["replans"] > 0),
        "min_clearance_moving_median_mm": _median([r["min_clearance_moving_mm"] for r in rows
                                                   if math.isfinite(r["min_clearance_moving_mm"])]),
        "plan_time_median_s": _median([r["plan_time_median_s"] for r in rows]),
        "wall_median_s": _median([r["wall_s"] for r in rows]),
        "wall_total_s": float(sum(r["wall_s"] for r in rows)),
    }


def _positive(value) -> bool:
    return isinstance(value, (int, float)) and not (isinstance(value, float) and math.isnan(value)) and value > 0


def write_moving_report(out_dir, rows, files: dict, *, header: str = "") -> dict:
    """Write ``results.csv``, ``table.md``, ``failures.md`` and the figures in ``out_dir``.

    Returns:
        file kind -> path.
    """
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"results": write_results_csv(out_dir / "results.csv", rows, MOVING_COLUMNS)}
    s = summarize_moving(rows)
    lines = ([header, ""] if header else []) + [
        "| | runs |", "|---|---|",
        f"| scenes run | {s['runs']} |",
        f"| reached the goal | {s['reached']} |",
    ]
    lines += [f"| ended `{status}` | {count} |" for status, count in s["statuses"].items() if status != "reached"]
    lines += [
        f"| **executed collisions while the arm moves** (true pose, every 1 ms step) | "
        f"{s['runs_colliding_while_arm_moves']} runs, {s['colliding_steps_while_arm_moves']} steps |",
        f"| a body moving into the arm at rest (counted apart) | {s['runs_colliding_arm_at_rest']} runs, "
        f"{s['colliding_steps_arm_at_rest']} steps |",
        f"| collisions with the rest of the scene | {s['runs_colliding_static']} runs |",
        f"| not reached, with no reason given | {s['not_reached_without_reason']} |",
        f"| not reached, the arm not at rest at the end | {s['not_reached_not_at_rest']} |",
        f"| stopped at least once / replanned at least once | {s['runs_stopped']} / {s['runs_replanned']} |",
        f"| smallest arm-body distance, median over runs | {_format(s['min_clearance_moving_median_mm'])} mm |",
        f"| FML plan time, median of the runs' medians | {_format(s['plan_time_median_s'])} s |",
        f"| wall time per run, median / all runs | {_format(s['wall_median_s'])} s / {s['wall_total_s']:.0f} s |",
    ]
    return write_tables(out_dir, written, lines, _failures(rows, files), "Runs that did not reach the goal or collided",
                        {name: functools.partial(draw, rows=rows)
                         for name, draw in zip(MOVING_FIGURES, (_outcomes_by_speed, _clearances))})


def _format(value) -> str:
    return "-" if isinstance(value, float) and math.isnan(value) else f"{value:.3g}"


def _failures(rows, files) -> list:
    lines = ["| scene | status | collisions (moving / at rest / scene) | reason | replay |", "|---|---|---|---|---|"]
    for r in rows:
        collided = r["collision_free"] is not True
        if r["reached"] and not collided:
            continue
        reason = " ".join(str(r["reason"]).split()).replace("|", "/")
        replay = f"`fml-drake loop --scenario {files[r['scene']]}`" if r["scene"] in files else "-"
        lines.append(f"| {r['scene']} | {r['status']} | {r['colliding_steps_while_arm_moves']} / "
                     f"{r['colliding_steps_arm_at_rest']} / {r['colliding_steps_static']} | {reason} | {replay} |")
    return lines


def _outcome(row) -> str:
    if row["colliding_steps_while_arm_moves"] > 0:
        return "collided while moving"
    if row["reached"]:
        return "reached" if row["stops"] == 0 else "reached after a stop"
    return "stopped safely" if row["status"] == "blocked" else f"other ({row['status']})"


OUTCOMES = ("reached", "reached after a stop", "stopped safely", "collided while moving")
OUTCOME_COLOURS = ("#2ca02c", "#98df8a", "#ff7f0e", "#d62728", "#7f7f7f")


def _outcomes_by_speed(path, rows) -> None:
    from fml_drake.bench.figures import _new_figure, _save  # lazy: matplotlib loads only when a figure is drawn

    edges = SPEED_BINS
    figure = _new_figure(7, 4, layout="constrained")
    axes = figure.add_subplot()
    groups = list(range(len(edges) - 1))
    bin_of = [int(np.clip(np.searchsorted(edges, r["speed_m_s"], side="right") - 1, 0, len(groups) - 1))
              for r in rows]
    kinds = list(OUTCOMES) + sorted({_outcome(r) for r in rows} - set(OUTCOMES))
    bottom = np.zeros(len(groups))
    for kind, colour in zip(kinds, OUTCOME_COLOURS + ("#bcbd22",) * len(kinds)):
        counts = np.array([sum(1 for r, b in zip(rows, bin_of) if b == g and _outcome(r) == kind) for g in groups])
        if counts.any() or kind in OUTCOMES[:3]:
            axes.bar(groups, counts, 0.7, bottom=bottom, label=kind, color=colour)
        bottom += counts
    axes.set_xticks(groups, [f"{100 * edges[g]:.0f}-{100 * min(edges[g + 1], 0.15):.0f} cm/s" for g in groups])
    axes.set_xlabel("the body's speed")
    axes.set_ylabel("runs")
    axes.set_ylim(0, max(bottom.max(), 1) * 1.3)
    axes.legend(fontsize=8, ncol=2, loc="upper center")
    axes.set_title("How the runs ended, by the moving body's speed")
    _save(figure, path)


def _clearances(path, rows) -> None:
    from fml_drake.bench.figures import _new_figure, _save  # lazy: matplotlib loads only when a figure is drawn

    figure = _new_figure(7, 4, layout="constrained")
    axes = figure.add_subplot()
    values = np.array([r["min_clearance_moving_mm"] for r in rows], dtype=float)
    finite = values[np.isfinite(values)]
    if finite.size:
        axes.hist(np.clip(finite, None, 200.0), bins=np.linspace(min(finite.min(), 0.0), 200.0, 41), color="#1f77b4")
    axes.axvline(0.0, color="#d62728", lw=1)
    axes.set_xlabel("smallest arm-body signed distance in the run (mm; 200: 200 or more)")
    axes.set_ylabel("runs")
    axes.set_title(f"Clearance to the moving body at its true pose ({finite.size} runs)")
    _save(figure, path)
