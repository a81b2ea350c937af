"""``fml-drake campaign``: every method on N seeded random scenes, on Dask.

::

    fml-drake campaign --scenes 20 --seed 0                      # a LocalCluster on this machine
    fml-drake campaign --scenes 500 --seed 0 --scheduler tcp://host:8786 --out out/campaign
    fml-drake campaign --scenes 4 --seed 0 --methods fml trajopt --workers 1   # here, one after the other
    fml-drake campaign --moving --scenes 100 --seed 0            # FML against moving obstacles

Each scene is one job (:func:`~fml_drake.systems.campaign.evaluate.run_scene_job`) run by the
LASA benchmark's job machinery (:func:`fml_drake.bench.jobs.run_jobs`: a ``LocalCluster`` of
single-threaded worker processes on 127.0.0.1 by default, or an existing scheduler; a progress
bar; a job that raises is reported with its scene and the others run on). Workers make their
scene from (seed, index) and return its measures; this process writes every file, so workers
need no shared disk: ``scenes/scene_<i>.scenario.yaml`` (replay one with
``fml-drake loop --scenario FILE``), ``results.csv``, ``scenes.csv``, ``table.md``,
``failures.md``, the figures (:mod:`~fml_drake.systems.campaign.report`) and ``campaign.json``
(the arguments, wall times, jobs that failed).

``--moving`` runs the moving-obstacle campaign instead
(:mod:`~fml_drake.systems.campaign.moving_report`): FML's perceiving station alone, since the
other methods cannot take a perceived map.
"""

from __future__ import annotations

import argparse
import inspect
import pathlib
import sys
import time

from fml_drake.systems.campaign.evaluate import SceneJob, run_scene_job
from fml_drake.systems.campaign.methods import METHODS
from fml_drake.systems.campaign.moving import MOVING_BASE
from fml_drake.systems.campaign.moving_report import run_moving_campaign
from fml_drake.systems.campaign.report import CampaignResult, prepare_campaign, summarize, write_record, write_report
from fml_drake.systems.campaign.scenes import write_scene

__all__ = ["CampaignResult", "add_arguments", "run", "run_campaign"]


def run_campaign(scenes: int = 20, seed: int = 0, *, methods=METHODS, out_dir="out/campaign", base: str = "default",
                 first: int = 0, workers: int | None = None, scheduler: str | None = None,
                 progress: bool = True) -> CampaignResult:
    """Run ``methods`` on scenes ``first .. first + scenes - 1`` of ``seed`` and write ``out_dir``.

    Args:
        scenes: how many scenes. seed: the campaign seed (scene i is a function of (seed, i)).
        methods: names from :data:`~fml_drake.systems.campaign.methods.METHODS`.
        out_dir: the output folder.
        base: the base scenario (its table, obstacles known while teaching, demonstrations).
        first: the first scene's index.
        workers: local worker processes (default: the benchmark's); 1 runs here, in order.
        scheduler: an existing Dask scheduler's address (``tcp://host:8786``).
        progress: show the progress bar.

    Raises:
        ValueError: no scenes, a negative seed or index, or an unknown method.
        OSError: the scheduler cannot be reached.
    """
    from fml_drake.bench.jobs import run_jobs  # lazy: the bench extra (Dask, tqdm)

    methods = tuple(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"unknown or no method(s) {unknown}; the methods are {', '.join(METHODS)}")
    out_dir, scene_dir = prepare_campaign(out_dir, scenes, seed, first)
    started = time.perf_counter()
    jobs = [SceneJob(seed=int(seed), index=i, base=str(base), methods=methods)
            for i in range(int(first), int(first) + int(scenes))]
    files = {}

    def on_result(_, outcome):  # each scene's file as soon as its measures are in
        files[outcome.spec.index] = str(write_scene(outcome.spec, scene_dir).resolve())

    results = run_jobs(run_scene_job, jobs, [f"seed {seed} scene {job.index}" for job in jobs], workers=workers,
                       scheduler=scheduler, progress=progress, description="scenes", on_result=on_result)
    outcomes = [v for v in results.values if v is not None]
    rows = [row for outcome in outcomes for row in outcome.rows]
    specs = [outcome.spec for outcome in outcomes]
    wall = time.perf_counter() - started
    header = (f"Campaign: seed {seed}, scenes {first}-{first + scenes - 1} ({len(outcomes)} run, "
              f"{len(results.failures)} failed jobs), base scenario {base!r}, {wall:.0f} s wall")
    written = write_report(out_dir, rows, specs, files, methods, header=header, wall_s=wall) if rows else {}
    written["campaign"] = write_record(out_dir, {
        "seed": int(seed), "scenes": int(scenes), "first": int(first), "base": str(base), "methods": list(methods),
        "scheduler": scheduler, "workers": workers, "wall_s": wall,
        "scene_wall_s": {str(o.spec.index): o.wall_s for o in outcomes},
        "failed_jobs": [str(f) for f in results.failures], "summary": summarize(rows, methods) if rows else {}})
    return CampaignResult(rows=rows, specs=specs, failures=results.failures,
                          files={k: str(v) for k, v in written.items()}, wall_s=wall)


def _run_moving(args) -> CampaignResult:
    """The moving-obstacle campaign of ``args`` (``--methods`` other than fml are refused)."""
    d = _defaults()
    if list(args.methods) not in (list(d["methods"]), ["fml"]):
        raise ValueError("--moving runs FML alone (the other methods cannot take a perceived map): "
                         f"leave --methods out, got {' '.join(args.methods)}")
    base = MOVING_BASE if args.base == d["base"] else args.base
    out = "out/moving_campaign" if args.out == d["out_dir"] else args.out
    return run_moving_campaign(scenes=args.scenes, seed=args.seed, out_dir=out, base=base, first=args.first,
                               workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress)


def _defaults() -> dict:
    return {name: p.default for name, p in inspect.signature(run_campaign).parameters.items()
            if p.default is not inspect.Parameter.empty}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = _defaults()
    parser.add_argument("--scenes", type=int, default=d["scenes"], help="number of random scenes")
    parser.add_argument("--seed", type=int, default=d["seed"], help="campaign seed (scene i depends on seed and i only)")
    parser.add_argument("--first", type=int, default=d["first"], help="index of the first scene")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(d["methods"]), metavar="METHOD",
                        help=f"methods to run ({', '.join(METHODS)})")
    parser.add_argument("--base", default=d["base"], help="base scenario: table, known obstacles, demonstrations")
    parser.add_argument("--workers", type=int, default=d["workers"],
                        help="local worker processes (default: the machine's cores, at most 4; 1: run here)")
    parser.add_argument("--scheduler", default=d["scheduler"], metavar="ADDRESS",
                        help="an existing Dask scheduler, e.g. tcp://127.0.0.1:8786 (default: a LocalCluster)")
    parser.add_argument("--out", default=d["out_dir"], help="output directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--moving", action="store_true",
                        help="moving-obstacle scenes instead: FML's perceiving station alone, one body moving "
                             "through the taught moves per scene (base scenario default: box_slides_across; "
                             "output default: out/moving_campaign)")


def run(args) -> int:
    try:
        if args.moving:
            result = _run_moving(args)
        else:
            result = run_campaign(scenes=args.scenes, seed=args.seed, methods=args.methods, out_dir=args.out,
                                  base=args.base, first=args.first, workers=args.workers, scheduler=args.scheduler,
                                  progress=not args.no_progress)
    except (ValueError, OSError) as error:
        print(f"fml-drake campaign: {error}", file=sys.stderr)
        return 2
    table = result.files.get("table")
    if table:
        print(pathlib.Path(table).read_text(encoding="utf-8"))
    for failure in result.failures:
        print(f"job failed: {failure}", file=sys.stderr)
    raised = [row for row in result.rows if row.get("status") == "error"]
    for row in raised:  # a method that raised is a fault to mend, not a verdict on the method
        print(f"run raised: scene {row['scene']} {row['method']}: {row['reason']}", file=sys.stderr)
    print(f"files: {', '.join(result.files.values())}")
    return 0 if not result.failures and not raised else 1
