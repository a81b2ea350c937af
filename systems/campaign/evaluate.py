"""One campaign scene: every method through the same station, and what each did.

:func:`run_scene` makes scene ``index`` of ``seed`` (:func:`~fml_drake.systems.campaign.scenes.make_scene`),
builds its workcell, and for each method runs
:func:`~fml_drake.systems.runs.pipeline.plan_checked_motion` with that method's planner in the
FML planner's place (:func:`~fml_drake.systems.campaign.methods.make_planner`): the same start
(home), goal, differential IK, whole-arm check, simulated arm (1 ms plant step) and replanning
rule. The demonstrations are the base scenario's, taught once per process by simulated
kinesthetic teaching (deterministic, so every worker has the same), and FML learns them once
per process on the base scene (the scenes' extra obstacles are ``late_*`` ones, unknown while
teaching, so every scene's map as taught is the base's).

Measures per method (:data:`COLUMNS`; lengths in m, distances in mm, times in s):

- ``success``: the goal reached and the executed motion collision-free at every 1 ms plant step
  against the scene as it was at that step (an obstacle from its appearance on: an arm where an
  obstacle is to appear, before it does, touches nothing); ``executed_collision``: a step of the
  executed motion collided so (the target is none, for every method), bar the steps that touch
  only an obstacle that appeared mid-motion nearer the arm than it needs to stop
  (``ExecutionResult.appeared_on_arm``): those are counted apart, in ``appeared_on_arm`` (the
  obstacles' names), and the run is no success either.
- ``status`` and ``reason``: how the run ended (:class:`~fml_drake.systems.planner.system.MotionStatus`)
  and why, in a sentence.
- ``plan_time_s``: wall time of all the method's plans in the run (the station times each
  ``plan`` call); ``first_plan_time_s`` of the first; ``plans``, ``rejected_plans`` (plans the
  whole-arm check did not release), ``replans``.
- ``dtw_mm``, ``frechet_mm``: the executed tool path against the nearest demonstration (the
  one with the smallest DTW), both resampled to :data:`MEASURE_POINTS` points evenly in arc
  length; DTW per point (the accumulated DTW cost divided by :data:`MEASURE_POINTS`) and the
  discrete Fréchet distance. Only for runs that reached the goal.
- ``path_length_m`` (executed tool path), ``min_clearance_mm`` (the whole arm against the full
  scene, every 20 ms of the executed motion), ``duration_s`` (of the executed motion),
  ``goal_error_mm``, ``wall_s`` (the method's whole run, simulation and measures included).
"""

from __future__ import annotations

import functools
import logging
import math
import pathlib
import tempfile
import time
from dataclasses import dataclass


from fml_drake.metrics import dtw_distance, frechet_distance, path_length, resample_evenly
from fml_drake.systems.campaign.methods import METHODS, make_planner
from fml_drake.systems.campaign.scenes import SceneSpec, base_workcell, write_obstacles, make_scene
from fml_drake.systems.check.whole_arm import CheckCode
from fml_drake.systems.planner.system import MotionStatus, ReplanPolicy
from fml_drake.systems.runs.measures import appeared_phrase
from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
from fml_drake.systems.scenario.schema import load_scenario
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.station.kinematics import GoalOutOfReach
from fml_drake.systems.teaching.kinesthetic import teach_task

__all__ = ["COLUMNS", "MEASURE_POINTS", "SceneJob", "SceneOutcome", "method_row", "run_scene", "run_scene_job"]

MEASURE_POINTS = 100  # points of the executed path and of each demonstration for DTW and Fréchet
COLUMNS = ("scene", "method", "obstacles", "mid_motion_obstacle", "goal_distance_from_ends_m", "success",
           "executed_collision", "appeared_on_arm", "status", "reason", "plan_time_s", "first_plan_time_s", "plans", "failed_plans",
           "rejected_plans", "replans", "dtw_mm", "frechet_mm", "path_length_m", "min_clearance_mm", "duration_s",
           "goal_error_mm", "wall_s")


@dataclass(frozen=True)
class SceneJob:
    """One scene of a campaign: what a worker needs (picklable)."""

    seed: int
    index: int
    base: str = "default"
    methods: tuple = METHODS


@dataclass
class SceneOutcome:
    """A scene and one row of measures (a dict of :data:`COLUMNS`) per method; ``wall_s``: the whole scene."""

    spec: SceneSpec
    rows: list
    wall_s: float


@functools.lru_cache(maxsize=2)
def _taught(base: str):
    """The base scenario's demonstrations and the FML learner of them, once per process."""
    workcell = base_workcell(base)
    demonstrations = teach_task(workcell).demonstrations
    return demonstrations, learn(workcell, demonstrations)


def _per_point_measures(path, demonstrations_W) -> tuple[float, float]:
    """(per-point DTW, Fréchet) in mm of ``path`` against the nearest demonstration."""
    path = resample_evenly(path, MEASURE_POINTS)
    best = (math.inf, math.inf)
    for demo in demonstrations_W:
        demo = resample_evenly(demo, MEASURE_POINTS)
        dtw = dtw_distance(path, demo) / MEASURE_POINTS
        if dtw < best[0]:
            best = (dtw, frechet_distance(path, demo))
    return best[0] * 1000, best[1] * 1000


def method_row(spec: SceneSpec, method: str, run, wall_s: float, demonstrations_W) -> dict:
    """The measures (:data:`COLUMNS`) of one method's MotionRun on a scene."""
    execution = None if run is None else run.execution
    # against the scene as it was at each step; the steps that touch only an obstacle that
    # appeared within the arm's stopping reach are the scene's doing
    collided = execution is not None and execution.colliding_steps_present > 0
    by_motion = collided and execution.colliding_steps_present > execution.colliding_steps_appeared
    appeared = {} if execution is None or execution.colliding_steps_appeared == 0 else execution.appeared_on_arm
    reached = run is not None and run.reached
    success = reached and not collided
    plans = [] if run is None else run.plans
    seconds = {} if run is None else run.plan_seconds
    failed = [] if run is None else run.failed_plan_seconds
    rejected = sum(1 for m in plans if (v := run.verdict(m.id)) is not None and v.code is not CheckCode.FREE)
    row = {
        "scene": spec.index, "method": method, "obstacles": len(spec.obstacles),
        "mid_motion_obstacle": spec.has_mid_motion_obstacle, "goal_distance_from_ends_m": spec.goal_distance_from_ends,
        "success": success, "executed_collision": by_motion, "appeared_on_arm": " ".join(sorted(appeared)),
        "status": "error" if run is None else run.status.value,
        "reason": "" if success else ("the executed motion collided" if by_motion and reached else
                                      (_appeared_text(appeared) if collided and reached else
                                       ("" if run is None else run.text))),
        "plan_time_s": float(sum(seconds.values()) + sum(failed)),
        "first_plan_time_s": float(seconds.get(0, math.nan)), "plans": len(plans), "failed_plans": len(failed),
        "rejected_plans": rejected, "replans": 0 if run is None else len(run.replans),
        "dtw_mm": math.nan, "frechet_mm": math.nan, "path_length_m": math.nan,
        "min_clearance_mm": math.nan if execution is None else execution.min_clearance * 1000,
        "duration_s": math.nan if execution is None else execution.duration,
        "goal_error_mm": math.nan if execution is None else execution.goal_error * 1000,
        "wall_s": wall_s,
    }
    if reached and execution is not None:
        row["dtw_mm"], row["frechet_mm"] = _per_point_measures(execution.tool_W, demonstrations_W)
        row["path_length_m"] = path_length(execution.tool_W)
    return row


def _appeared_text(appeared: dict) -> str:
    return "touched only by what appeared within the arm's stopping reach: " + "; ".join(
        appeared_phrase(name, distance, reach) for name, (distance, reach) in sorted(appeared.items()))


def run_scene(job: SceneJob, *, policy: ReplanPolicy | None = None) -> SceneOutcome:
    """Make the job's scene and run each of its methods on it (see the module docstring).

    A method whose run raises is recorded with status ``error`` and the exception as its
    reason; the other methods run on.

    Raises:
        ValueError: an unknown method, or no valid scene for (seed, index).
    """
    unknown = [m for m in job.methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; the methods are {', '.join(METHODS)}")
    logging.getLogger("drake").setLevel(logging.WARNING)
    started = time.perf_counter()
    spec = make_scene(job.seed, job.index, job.base)
    demonstrations, learner = _taught(job.base)
    with tempfile.TemporaryDirectory() as folder:  # the obstacles' SDF files, parsed by every station built
        scenario = load_scenario(spec.scenario(write_obstacles(spec, pathlib.Path(folder))))
        workcell = make_workcell(scenario)
        rows = [_run_method(spec, method, workcell, learner, demonstrations, policy) for method in job.methods]
    return SceneOutcome(spec=spec, rows=rows, wall_s=time.perf_counter() - started)


def _run_method(spec, method, workcell, learner, demonstrations, policy) -> dict:
    began = time.perf_counter()
    run, error = None, None
    try:
        planner = make_planner(method, workcell, learner, demonstrations)
        run = plan_checked_motion(workcell, planner, policy=policy)
    except GoalOutOfReach as out_of_reach:
        error = (MotionStatus.GOAL_OUT_OF_REACH.value, str(out_of_reach))
    except Exception as failure:  # recorded with the method; the other methods run on
        error = ("error", " ".join(f"{type(failure).__name__}: {failure}".split()))
    row = method_row(spec, method, run, time.perf_counter() - began, demonstrations.in_world())
    if error is not None:
        row["status"], row["reason"] = error
    return row


def run_scene_job(job: SceneJob) -> SceneOutcome:
    """:func:`run_scene` with the default policy: the function a campaign's workers run."""
    return run_scene(job)
