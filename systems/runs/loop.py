"""``fml-drake loop``: record -> learn -> plan -> check -> execute -> playback, headless.

The stages of :mod:`fml_drake.systems.runs.pipeline`, in order:

1. **Scene**: the scenario (``models/scenarios/<name>.scenario.yaml``, or a file of your own)
   becomes a workcell: plants, whole-arm checkers, occupancy grids. The goal is checked to lie in
   the workspace and in the arm's reach before anything slow runs.
2. **Teach** the task's demonstrations by simulated kinesthetic teaching in the scene as taught
   (``late_*`` obstacles absent), or read them from ``--demonstrations FILE``; they are saved to
   ``demonstrations.csv``.
3. **Learn** them with FML on the paper's 150^3 workspace at 1 cm; obstacles present while
   teaching are known to the learner, ``late_*`` obstacles enter the map when they appear (Eq. 7).
4. **Plan, check, execute** in one station simulation (:mod:`fml_drake.systems.station.diagram`): the
   planner plans from the arm's start, the whole-arm check rolls differential IK out and checks
   every link along the joint path before the motion is released; a colliding plan is replanned
   with the colliding region added to the map, a colliding goal configuration with a tilted tool.
   While the arm moves, an obstacle that appears across the rest of the motion (a ``late_*``
   model with an appearance time, e.g. ``--scenario box_appears_mid_motion``) makes the station
   stop the arm safely before it and replan from where it stopped; a goal change does the same.
5. **Auto-learn**: the executed plan's query planned again with the learner's own κ rule.
6. **Playback**: ``loop.html`` (meshcat animation), ``loop.rrd`` (rerun) and ``summary.json``
   (status, every plan with the check's verdict, every stop and replan with its time, code and
   reason, when each late obstacle appeared, the clearance after it, tracking, goal error).
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import logging
import pathlib
import sys
from dataclasses import dataclass, field

import numpy as np

from fml_drake.models import scenario_names
from fml_drake.systems.planner.system import MotionStatus, ReplanPolicy
from fml_drake.systems.playback.viewer import LOCAL_HOST, add_meshcat_host_argument
from fml_drake.systems.runs.measures import appeared_phrase, run_summary
from fml_drake.systems.runs.skeleton import Query, RunOptions, RunSkeleton, say_on_stderr

__all__ = ["LoopResult", "add_arguments", "format_summary", "run", "run_loop"]


@dataclass
class LoopResult:
    """What ``run_loop`` did.

    Attributes:
        summary: the JSON record written to ``summary.json``.
        workcell: the scenario's workcell. taught: the teaching (None for recorded demonstrations).
        demonstrations: the Demonstrations used. learner: the learner as taught.
        run: the :class:`~fml_drake.systems.runs.pipeline.MotionRun`. learned: its auto-learning (or None).
        files: output files by kind.
    """

    summary: dict
    workcell: object
    taught: object
    demonstrations: object
    learner: object
    run: object
    learned: object = None
    files: dict = field(default_factory=dict)


def run_loop(scenario="default", goal=None, out_dir="out/loop", *, resolution: float | None = None, policy=None,
             html: bool = True, rrd: bool = True, meshcat=None, meshcat_host: str = LOCAL_HOST, demonstrations_file=None,
             say=None) -> LoopResult:
    """Run the whole loop and write ``out_dir`` (created only once the inputs are accepted).

    Args:
        scenario: a shipped scenario name, a scenario file, or a Scenario.
        goal: (3,) tool goal in W, metres (default: the task's goal).
        out_dir: output directory.
        resolution: grid cell size, m (default: the scenario's).
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy` (default constants).
        html, rrd: write ``loop.html`` / ``loop.rrd``.
        meshcat: a Meshcat for the HTML recording (default: start one listening on ``meshcat_host``).
        meshcat_host: where a Meshcat started here listens (see :func:`~fml_drake.systems.playback.viewer.start_meshcat`).
        demonstrations_file: a demonstrations CSV (see :mod:`fml_drake.systems.teaching.demonstrations`)
            used instead of simulated teaching; base-frame data without ``X_WB`` are placed at
            this scenario's base.
        say: called with a line of text as each long stage starts and ends (None: quiet).

    Raises:
        FileNotFoundError, ValueError: a bad scenario, demonstrations file or goal (nothing written).
        GoalOutOfReach: the arm cannot reach the goal (``summary.json`` says so).
    """
    options = RunOptions(out=pathlib.Path(out_dir), record="summary.json", goal=goal, resolution=resolution,
                         demonstrations_file=demonstrations_file, figure=False, html=html, rrd=rrd, meshcat=meshcat,
                         meshcat_host=meshcat_host, policy=policy, say=say)
    loop = _LoopRun(scenario, options).run()
    (motion,) = loop.motions
    return LoopResult(summary=loop.record, workcell=loop.workcell, taught=loop.taught,
                      demonstrations=loop.demonstrations, learner=loop.learner, run=motion.run, learned=motion.learned,
                      files=loop.files)


class _LoopRun(RunSkeleton):
    """The loop: the task's one motion, a playback named ``loop``, ``summary.json``."""

    def queries(self) -> list:
        return [Query(playback="loop", title=f"fml-drake loop: scenario '{self.scenario.name}'")]

    def results(self) -> dict:
        (motion,) = self.motions
        demos_W, taught = self.demonstrations.in_world(), self.taught
        return {
            "scenario": self.scenario.name,
            "robot": _robot(self.workcell),
            "parameters": self.parameters(),
            "demonstrations": {"count": len(demos_W), "points": [int(len(d)) for d in demos_W],
                               "ends": [d[-1].tolist() for d in demos_W],
                               "min_clearance_while_teaching_m": None if taught is None else taught.min_clearance},
            "late_obstacles": _late_obstacles(self.workcell),
            **run_summary(motion.run, motion.learned),
        }

    def rejected(self, error) -> dict:
        return {"scenario": self.scenario.name, "robot": _robot(self.workcell),
                "status": MotionStatus.GOAL_OUT_OF_REACH.value, "reached": False, "reason": str(error),
                "goal": np.asarray(self.goal).tolist(), "late_obstacles": _late_obstacles(self.workcell),
                "plans": [], "replans": [], "wall_time_s": dict(self.timings)}


def _robot(workcell) -> dict:
    """The arm the run used: its instance name, model file, tool frame and joint count."""
    robot, scene = workcell.scenario.robot, workcell.scene
    return {"name": robot.name, "model": robot.model, "tool_frame": scene.tool_frame.name(),
            "joints": int(scene.plant.num_positions(scene.robot))}


def _late_obstacles(workcell) -> list:
    return [{"model": name, "appears_at_s": at} for name, at in workcell.appearances.items()]


# -- command line -------------------------------------------------------------------------------
def _defaults(function) -> dict:
    """A function's keyword defaults, so the command line and the function cannot drift apart."""
    return {name: p.default for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    loop, policy = _defaults(run_loop), ReplanPolicy()
    parser.add_argument("--scenario", default=loop["scenario"],
                        help=f"shipped scenario name ({', '.join(scenario_names())}) or a *.scenario.yaml "
                             f"file (default: {loop['scenario']})")
    parser.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), default=loop["goal"],
                        help="goal of the tool in the world/grid frame, metres (default: the task's goal)")
    parser.add_argument("--out", default=loop["out_dir"], help=f"output directory (default: {loop['out_dir']})")
    parser.add_argument("--resolution", type=float, default=loop["resolution"],
                        help="grid cell size in metres (default: the scenario's, 0.01 for the shipped ones: 150^3 cells)")
    parser.add_argument("--max-replans", type=int, default=policy.max_replans,
                        help=f"replans of one query after the check rejected a plan (default {policy.max_replans})")
    parser.add_argument("--region-radius", type=float, default=policy.region_radius,
                        help=f"radius (m) of the colliding region added round each colliding tool position "
                             f"(default {policy.region_radius})")
    parser.add_argument("--max-ik-deviation", type=float, default=policy.max_ik_deviation,
                        help="largest distance (m) of the joint path's tool from the planned tool path before a plan "
                             f"is rejected (default {policy.max_ik_deviation})")
    parser.add_argument("--demonstrations", default=loop["demonstrations_file"], metavar="FILE",
                        help="use recorded demonstrations (fml_drake CSV, e.g. from a real arm) instead of teaching")
    parser.add_argument("--no-html", action="store_true", help="skip the meshcat HTML recording")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    add_meshcat_host_argument(parser)


def run(args) -> int:
    # Drake's informational lines (e.g. about context parallelism) would bury the summary
    logging.getLogger("drake").setLevel(logging.WARNING)
    try:
        policy = dataclasses.replace(ReplanPolicy(), max_replans=args.max_replans, region_radius=args.region_radius,
                                     max_ik_deviation=args.max_ik_deviation)
        result = run_loop(scenario=args.scenario, goal=args.goal, out_dir=args.out, resolution=args.resolution,
                          policy=policy, demonstrations_file=args.demonstrations, html=not args.no_html,
                          rrd=not args.no_rrd, meshcat_host=args.meshcat_host, say=say_on_stderr)
    except (FileNotFoundError, ValueError) as error:  # GoalOutOfReach is a ValueError
        print(f"fml-drake loop: {error}", file=sys.stderr)
        return 2
    print(format_summary(result.summary))
    return 0 if result.summary["reached"] else 1


def format_summary(summary: dict) -> str:
    lines = [f"fml-drake loop on scenario '{summary['scenario']}': {summary['status']}"]
    lines.append(f"  demonstrations: {summary['demonstrations']['count']} "
                 f"({', '.join(str(n) for n in summary['demonstrations']['points'])} points)")
    for late in summary["late_obstacles"]:
        lines.append(f"  {late['model']} appears at {late['appears_at_s']:.2f} s")
    for plan in summary["plans"]:
        check = plan.get("check", {})
        lines.append(f"  plan {plan['id']} at {plan['created_at_s']:.2f} s ({plan['reason']}): kappa {plan['kappa']:.3f}, "
                     f"check {check.get('code', '-')}")
    for replan in summary["replans"]:
        lines.append(f"  replan at {replan['time_s']:.2f} s [{replan['code']}]: {replan['text']}")
    if summary.get("kappa") is not None:
        lines.append(f"  executed plan: kappa {summary['kappa']:.3f}, auto-learned {summary['auto_learned']}")
    if "execution" in summary:
        e = summary["execution"]
        after = ", ".join(f"{k} {v * 1000:.1f} mm" for k, v in e["min_clearance_after_appearance_m"].items())
        lines.append(
            f"  execution: tracking error max {e['tracking_error_max_mm']:.3g} mm, mean {e['tracking_error_mean_mm']:.3g} mm, "
            f"goal error {e['goal_error_mm']:.3g} mm, deviation from the planned paths {e['path_deviation_max_mm']:.3g} mm, "
            f"min clearance {e['min_clearance_m'] * 1000:.1f} mm{f' (after appearance: {after})' if after else ''}, "
            f"collision-free at all {e['steps_checked']} steps: {e['collision_free_every_step']}, "
            f"duration {e['duration_s']:.2f} s")
        for name, where in e.get("appeared_within_stopping_reach", {}).items():
            lines.append(f"  {appeared_phrase(name, where['distance_m'], where['stopping_reach_m'])}: "
                         f"{e['colliding_steps_with_what_appeared_there']} colliding steps touch only what appeared so")
        moving = e.get("moving_obstacles")
        if moving is not None:
            lines.append(f"  moving obstacles at their true pose: {moving['colliding_steps_while_arm_moves']} colliding "
                         f"steps while the arm moves, {moving['colliding_steps_arm_at_rest']} with the arm at rest, "
                         f"min clearance {moving['min_clearance_m'] * 1000:.1f} mm")
    if not summary["reached"]:
        lines.append(f"  NOT reached: {summary['reason']}")
    lines.append("  wall time (s): " + ", ".join(f"{k} {v:.2f}" for k, v in summary["wall_time_s"].items()))
    lines.append(f"  files: {', '.join(summary['files'].values())}")
    return "\n".join(lines)
