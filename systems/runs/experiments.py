"""``fml-drake experiment N|all|pour``: the paper's five 3-D experiments (section 4.2, a UR3 in the paper), in simulation,
and the tool-orientation experiment ``pour`` (:mod:`fml_drake.systems.runs.pour`; ``all`` runs the paper's five).

Every experiment is a shipped scenario (``fml_drake/models/scenarios/<name>.scenario.yaml``:
the scene, the taught via-points, the paper's P0 and Pf, when a late obstacle appears) run
through the same steps as ``fml-drake loop`` (:mod:`fml_drake.systems.runs.skeleton`):

1. **Teach** its demonstrations by simulated kinesthetic teaching: the virtual hand grips the
   tool at each move's first via-point (the arm placed there by inverse kinematics, tool
   pointing down as in the home pose) and pulls it through the via-points; ``late_*`` obstacles
   are absent. A move the arm gets stuck on is taught again from the posture its end needs.
2. **Learn** them with FML on the paper's grid and parameters: 150^3 cells at 1 cm, aoi 5
   voxels, sat 0.25, κ threshold 0.6, and Eq. 7's reach round obstacles following the paper's
   FM² saturation (``--eq7-margin paper``, the scenarios' setting).
3. **Plan, check, execute** in the station: from P0 (the arm placed there by inverse
   kinematics, on the goal's arm branch first) to Pf, the whole arm checked before release,
   colliding plans replanned round the colliding region (Eq. 7).
4. **Auto-learn** (paper section 3.3): the executed plan's query planned again by the learner's
   own rule (κ < 0.6: the path joins the experience), and the same query once more to show it
   is now known.
5. **Write** ``experiment_N/``: ``figure.png`` (demonstrations, path, start point, and the 3-D
   velocity map, like the paper's Figs. 23-29), ``playback.html`` (meshcat), ``playback.rrd``
   (rerun), ``demonstrations.csv`` and ``results.json``.

Frames and units: the paper gives P0 and Pf in cm in the frame of its 150 x 150 x 150 cm grid;
here that grid frame is the world W, so a paper point in cm divided by 100 is a W point in
metres (:data:`PAPER_POINTS_CM` holds the paper's, the scenarios the same in metres).
"""

from __future__ import annotations

import argparse
import inspect
import logging
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from fml_drake.systems.playback.viewer import LOCAL_HOST, add_meshcat_host_argument
from fml_drake.systems.runs.measures import (added_obstacle_measures, demonstration_measures, late_cells,
                                             path_measures, run_summary, turning_angles_per_cm)
from fml_drake.systems.runs.pour import format_pour_table, run_pour
from fml_drake.systems.runs.skeleton import Query, RunOptions, RunSkeleton, meshcat_for, say_on_stderr, write_json
from fml_drake.systems.runs.tables import Column, text_table
from fml_drake.systems.scenario.schema import EQ7_MARGINS, Scenario, Task, dump_scenario, load_scenario
from fml_drake.systems.scenario.scene import scene_directives

__all__ = [
    "EXPERIMENTS",
    "Experiment",
    "ExperimentResult",
    "PAPER_POINTS_CM",
    "PAPER_RESULTS",
    "add_arguments",
    "format_table",
    "run",
    "run_all",
    "run_experiment",
    "teaching_key",
    "turning_angles_per_cm",
]


@dataclass(frozen=True)
class Experiment:
    """One of the paper's 3-D experiments.

    Attributes:
        number: 1..5. title: a short name. section: the paper's section.
        scenario: the shipped scenario holding its scene and task.
        description: what is taught and asked, in one sentence.
    """

    number: int
    title: str
    section: str
    scenario: str
    description: str


EXPERIMENTS = {
    1: Experiment(1, "empty workspace", "4.2.1", "empty", "demonstrations taught around the table only"),
    2: Experiment(2, "static box known at teaching", "4.2.2", "static_box",
                  "demonstrations avoid a box present while teaching; the goal is behind the box"),
    3: Experiment(3, "box added after teaching", "4.2.3", "box_added_later",
                  "experiment 1's demonstrations, then a box across them (Eq. 7)"),
    4: Experiment(4, "segregated data", "4.2.4", "segregated_data",
                  "only vertical motions taught; the path asked for needs a horizontal component"),
    5: Experiment(5, "incorrect data", "4.2.5", "incorrect_data",
                  "demonstrations with random turns, unrelated to the task"),
}

# The paper's P0 and Pf (section 4.2), cm, grid frame; each scenario's task.start / task.goal
# are these divided by 100.
PAPER_POINTS_CM = {
    1: ((30, 130, 110), (40, 78, 87)),
    2: ((30, 130, 110), (40, 78, 87)),
    3: ((28, 130, 100), (25, 87, 89)),
    4: ((140, 5, 120), (100, 55, 70)),
    5: ((40, 87, 90), (40, 78, 87)),
}

# What the paper reports (section 4.2); experiment 5 gives no κ.
PAPER_RESULTS = {
    1: {"kappa": 0.635, "auto_learned": False},
    2: {"kappa": 0.7894, "auto_learned": False},
    3: {"kappa": 0.2096, "auto_learned": True},
    4: {"kappa": 0.105, "auto_learned": True},
    5: {"kappa": None, "auto_learned": None, "note": "smooth path ignoring the bad data"},
}


# -- one experiment ---------------------------------------------------------------------------
@dataclass
class ExperimentResult:
    """One experiment's run.

    Attributes:
        number: the experiment. results: the record written to ``results.json``.
        taught: its teaching (reusable by another experiment taught the same, see :func:`teaching_key`).
        run: the :class:`~fml_drake.systems.runs.pipeline.MotionRun` (None if rejected before it).
        learned: the auto-learning (None if nothing reached the goal). files: output files.
    """

    number: int
    results: dict
    taught: object = None
    run: object = None
    learned: object = None
    files: dict = field(default_factory=dict)

    @property
    def executed(self) -> bool:
        return bool(self.results.get("executed"))


def teaching_key(scenario) -> str:
    """Two scenarios with the same key teach the same demonstrations (same scene as taught, same
    moves), so one teaching serves both (experiment 3 is taught with experiment 1's moves)."""
    task = scenario.task
    taught = Scenario(robot=scenario.robot, directives=scene_directives(scenario, ()).directives,
                      task=Task(demonstrations=task.demonstrations, teach_from=task.teach_from,
                                teaching_time_step=task.teaching_time_step, goal=np.zeros(3)))
    return dump_scenario(taught)


def run_experiment(number: int, out_dir="out/experiment", *, html: bool = True, rrd: bool = True,
                   figure: bool = True, meshcat=None, meshcat_host: str = LOCAL_HOST, taught=None,
                   eq7_margin: str | None = None, policy=None, say=None) -> ExperimentResult:
    """Run experiment ``number`` (1..5) and write its files to ``out_dir/experiment_<number>``.

    Args:
        number: the experiment.
        out_dir: parent output directory (created once the experiment is accepted).
        html, rrd, figure: write ``playback.html`` / ``playback.rrd`` / ``figure.png``.
        meshcat: a Meshcat for the HTML recording (default: start one listening on ``meshcat_host``).
        meshcat_host: where a Meshcat started here listens (see :func:`~fml_drake.systems.playback.viewer.start_meshcat`).
        taught: demonstrations already taught for this experiment's scene and moves.
        eq7_margin: ``"paper"`` or ``"core"`` (default: the scenario's, ``paper``).
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy` (default constants).
        say: called with a line of text as each long stage starts and ends (None: quiet).

    Raises:
        ValueError: an unknown experiment, or a goal out of the workspace or the arm's reach
            (then ``results.json`` says so).
    """
    if number not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {number}")
    experiment = EXPERIMENTS[number]
    options = RunOptions(out=pathlib.Path(out_dir) / f"experiment_{number}", record="results.json",
                         label=f"experiment {number}: ", eq7_margin=eq7_margin, taught=taught, html=html, rrd=rrd,
                         figure=figure, meshcat=meshcat, meshcat_host=meshcat_host, policy=policy, say=say)
    done = _ExperimentRun(experiment, options).run()
    (motion,) = done.motions
    return ExperimentResult(number=number, results=done.record, taught=done.taught, run=motion.run,
                            learned=motion.learned, files=done.files)


class _ExperimentRun(RunSkeleton):
    """One of the paper's experiments: its scenario's motion (from P0), the paper's measures, a figure."""

    def __init__(self, experiment: Experiment, options: RunOptions):
        super().__init__(experiment.scenario, options)
        self.experiment, self.kappa_before = experiment, None

    def after_learning(self) -> None:
        self.kappa_before = _kappa_on_the_map_as_taught(self.workcell, self.learner)

    def queries(self) -> list:
        number, title = self.experiment.number, self.experiment.title
        return [Query(seed=number, application_id=f"fml_drake_experiment_{number}",
                      title=f"Experiment {number}: {title}")]

    def results(self) -> dict:
        (motion,) = self.motions
        workcell, run, learned = self.workcell, motion.run, motion.learned
        results = dict(_identity(self.experiment, workcell), parameters=self.parameters(),
                       demonstrations=demonstration_measures(workcell, self.taught), **run_summary(run, learned))
        results["demonstrations"]["reused_from_previous_run"] = self.options.taught is not None
        results["executed"] = run.execution is not None and run.final_plan is not None
        if run.reached:
            results.update(_reached_measures(self.experiment, workcell, self.learner, run))
            if workcell.late_occupancy:
                results["added_obstacle"] = added_obstacle_measures(workcell, self.taught, run, self.kappa_before)
            if learned.plan.auto_learned:
                task = workcell.scenario.task
                started = time.perf_counter()
                again = learned.learner.plan(task.start, task.goal)
                results["replanned_same_query"] = {"kappa": float(again.kappa),
                                                   "planning_time_s": time.perf_counter() - started,
                                                   "path_length_m": float(again.length)}
        return results

    def rejected(self, error) -> dict:
        return dict(_identity(self.experiment, self.workcell), executed=False, status="goal_out_of_reach",
                    reason=str(error))

    def figure(self):
        (motion,) = self.motions
        if not motion.run.reached:
            return None
        return _figure(self.options.out, self.experiment, self.workcell, self.learner, motion.run, motion.learned,
                       self.record, self.demonstrations.in_world())


def _kappa_on_the_map_as_taught(workcell, learner) -> float | None:
    """κ of the same query before any late obstacle entered the map (for comparison only)."""
    if not workcell.late_occupancy:
        return None
    task = workcell.scenario.task
    return float(learner.plan(task.start, task.goal).kappa)


def _identity(experiment, workcell) -> dict:
    task = workcell.scenario.task
    return {"experiment": experiment.number, "title": experiment.title, "paper_section": experiment.section,
            "scenario": experiment.scenario, "description": experiment.description,
            "start_W_m": None if task.start is None else task.start.tolist(), "goal_W_m": task.goal.tolist(),
            "paper": PAPER_RESULTS[experiment.number]}


def _reached_measures(experiment, workcell, learner, run) -> dict:
    """The measures of a run that reached the goal: the executed plan's, the paper's κ side, the execution's."""
    paper, execution = PAPER_RESULTS[experiment.number], run.execution
    measures = path_measures(workcell, learner, run)
    measures["kappa_side_matches_paper"] = (None if paper["kappa"] is None else
                                            bool((measures["kappa"] < 0.6) == (paper["kappa"] < 0.6)))
    measures["planning_time_s"] = run.plan_seconds.get(run.plans[0].id, float("nan"))  # the query's first plan
    measures.update(goal_error_m=execution.goal_error, goal_error_cells=execution.goal_error / workcell.grid.resolution,
                    min_clearance_m=execution.min_clearance, tracking_error_max_m=execution.tracking_error_max,
                    tracking_error_mean_m=execution.tracking_error_mean, motion_duration_s=execution.duration,
                    ik_error_mm=run.verdict(run.final_plan.id).ik_error * 1000)
    return measures


def _figure(out, experiment, workcell, learner, run, learned, results, demos_W):
    # lazy: the figures module pulls matplotlib
    from fml_drake.systems.playback.figures import FigureData, experiment_figure

    task = workcell.scenario.task
    late = late_cells(workcell)
    title = (f"Experiment {experiment.number}: {experiment.title} (κ = {results['kappa']:.3f}, auto-learned: "
             f"{'yes' if results['auto_learned'] else 'no'})")
    return experiment_figure(out / "figure.png", FigureData(
        title=title, grid=workcell.grid, demonstrations_W=demos_W, path_W=run.final_plan.waypoints,
        start_W=task.start, goal_W=task.goal, velocity_map=np.asarray(learned.learner.velocity_map),
        obstacles=np.asarray(learned.learner.obstacles), late_obstacles=late,
        velocity_map_before=np.asarray(learner.velocity_map) if late is not None else None))


def run_all(out_dir="out/experiment", *, numbers=(1, 2, 3, 4, 5), html: bool = True, rrd: bool = True,
            figure: bool = True, meshcat=None, meshcat_host: str = LOCAL_HOST, progress=None,
            eq7_margin: str | None = None, say=None) -> list:
    """Run several experiments in order, teaching each scene-and-moves once (:func:`teaching_key`).

    ``progress``, if given, is called with each :class:`ExperimentResult` as soon as it finishes;
    ``say`` with a line of text as each long stage starts and ends.
    Writes ``summary.json`` and ``summary.txt`` (the table) and returns the results.
    """
    meshcat, _ = meshcat_for(meshcat, html, meshcat_host)  # one server for all (a run that cannot start one says why)
    taught, everything = {}, []
    for number in numbers:
        key = teaching_key(load_scenario(EXPERIMENTS[number].scenario))
        result = run_experiment(number, out_dir, html=html, rrd=rrd, figure=figure, meshcat=meshcat,
                                taught=taught.get(key), eq7_margin=eq7_margin, say=say)
        taught[key] = result.taught
        everything.append(result)
        if progress is not None:
            progress(result)
    out = pathlib.Path(out_dir)
    write_json(out / "summary.json", [r.results for r in everything])
    (out / "summary.txt").write_text(format_table([r.results for r in everything]) + "\n", encoding="utf-8")
    return everything


TABLE_COLUMNS = (
    Column("exp", 3), Column("scenario", 16, left=True, gap=2), Column("kappa", 7, spec=".3f"), Column("paper", 7),
    Column("side", 5), Column("auto-learned", 13, "ours/paper"), Column("again", 6, "kappa"),
    Column("goal err", 9, "mm", ".3f"), Column("free", 5), Column("clearance", 10, "mm", ".1f"),
    Column("track max", 10, "mm", ".3f"), Column("length", 7, "m", ".3f"), Column("plan", 6, "s", ".2f"),
    Column("total", 6, "s", ".1f"),
)  # fmt: skip
"""The columns of :func:`format_table`."""


def format_table(results: list) -> str:
    """One table of the experiments (their ``results`` records) next to the paper's κ values."""
    lines = text_table(TABLE_COLUMNS, [_table_row(r) for r in results])
    for r in results:
        if r.get("reached") and r["experiment"] == 5:
            lines.append(
                f"exp 5 smoothness (max turning angle between consecutive 1 cm chords): path "
                f"{r['path_max_turning_angle_deg_per_cm']:.1f} deg/cm, demonstrations "
                f"{min(r['demonstrations']['max_turning_angle_deg_per_cm']):.1f}-"
                f"{max(r['demonstrations']['max_turning_angle_deg_per_cm']):.1f} deg/cm "
                f"(paper: {r['paper']['note']})")
    lines.append("kappa threshold 0.6; 'side': our kappa on the same side of it as the paper's; "
                 "'again': kappa of the same query planned after auto-learning")
    return "\n".join(lines)


def _table_row(r: dict) -> tuple:
    if not r.get("reached"):
        return r["experiment"], r["scenario"], f"not executed: {r['reason']}"
    paper = r["paper"]
    paper_kappa = "-" if paper["kappa"] is None else f"{paper['kappa']:.4g}"
    side = "-" if r.get("kappa_side_matches_paper") is None else ("same" if r["kappa_side_matches_paper"] else "DIFF")
    paper_auto = "-" if paper["auto_learned"] is None else ("yes" if paper["auto_learned"] else "no")
    auto = f"{'yes' if r['auto_learned'] else 'no'}/{paper_auto}"
    again = f"{r['replanned_same_query']['kappa']:.3f}" if "replanned_same_query" in r else "-"
    return (r["experiment"], r["scenario"], r["kappa"], paper_kappa, side, auto, again, r["goal_error_m"] * 1000,
            "yes" if r["collision_free"] else "no", r["min_clearance_m"] * 1000, r["tracking_error_max_m"] * 1000,
            r["path_length_m"], r["planning_time_s"], r["wall_time_s"]["total"])


# -- command line -------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = {name: p.default for name, p in inspect.signature(run_all).parameters.items()}
    parser.add_argument("which", help="experiment number 1..5, 'all' (the paper's five), or 'pour' (teaching and "
                                      "reproducing the tool's orientation, against a Cartesian DMP)")
    parser.add_argument("--out", default=defaults["out_dir"],
                        help=f"output directory; each experiment writes experiment_<N>/ (default: {defaults['out_dir']})")
    parser.add_argument("--no-html", action="store_true", help="skip the meshcat HTML recording")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    parser.add_argument("--no-figure", action="store_true", help="skip the matplotlib figure")
    add_meshcat_host_argument(parser)
    parser.add_argument("--eq7-margin", choices=EQ7_MARGINS, default=defaults["eq7_margin"],
                        help="how far Eq. 7 slows F round obstacles: 'paper' (within sat^2 of the largest obstacle "
                             "distance, the paper's FM2 saturation) or 'core' (the learner's default: within aoi cells, "
                             "obstacle_aoi = aoi) (default: the scenario's, 'paper' in the shipped ones)")


def run(args) -> int:
    logging.getLogger("drake").setLevel(logging.WARNING)
    which = str(args.which).strip().lower()
    if which == "pour":
        return _run_pour(args)
    if which == "all":
        numbers = tuple(sorted(EXPERIMENTS))
    elif which.isdigit() and int(which) in EXPERIMENTS:
        numbers = (int(which),)
    else:
        print(f"fml-drake experiment: expected 1..5, 'all' or 'pour', got {args.which!r}", file=sys.stderr)
        return 2
    started = time.perf_counter()

    def report(result):
        r = result.results
        state = (f"kappa {r['kappa']:.3f}, auto-learned {r['auto_learned']}" if r.get("reached")
                 else f"not executed: {r['reason']}")
        print(f"experiment {r['experiment']} ({r['title']}): {state}, {r['wall_time_s']['total']:.1f} s", flush=True)

    try:
        results = run_all(args.out, numbers=numbers, html=not args.no_html, rrd=not args.no_rrd,
                          figure=not args.no_figure, meshcat_host=args.meshcat_host, progress=report,
                          eq7_margin=args.eq7_margin, say=say_on_stderr)
    except (FileNotFoundError, ValueError) as error:
        print(f"fml-drake experiment: {error}", file=sys.stderr)
        return 2
    print(format_table([r.results for r in results]))
    print(f"wall time {time.perf_counter() - started:.1f} s; files in {pathlib.Path(args.out).resolve()}")
    return 0 if all(r.results.get("reached") for r in results) else 1


def _run_pour(args) -> int:
    started = time.perf_counter()
    try:
        result = run_pour(args.out, html=not args.no_html, rrd=not args.no_rrd, figure=not args.no_figure,
                          meshcat_host=args.meshcat_host, say=say_on_stderr)
    except (FileNotFoundError, ValueError) as error:
        print(f"fml-drake experiment: {error}", file=sys.stderr)
        return 2
    print(format_pour_table(result.results))
    print(f"wall time {time.perf_counter() - started:.1f} s; files in {(pathlib.Path(args.out) / 'pour').resolve()}")
    return 0 if all(r["status"] == "reached" for r in result.results["reproductions"]) else 1
