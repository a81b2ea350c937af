"""The measures the runs report: numbers from a station's logs, paths, demonstrations and poses.

- The executed motion: :func:`measure_execution` (tracking, goal error, collisions at every
  logged step, clearances; an :class:`ExecutionResult`), :func:`rollout_errors` (the check's
  predicted joints against the commanded ones), :func:`execution_summary` (its JSON record),
  :func:`run_summary` (a run's record: its plans with the check's verdicts, stops, replans).
- Paths: :func:`turning_angles_per_cm` (smoothness), :func:`horizontal_extent`,
  :func:`distance_to_cells` (clearance from grid cells), :func:`tilt` (between two orientations).
- The experiments' records: :func:`demonstration_measures`, :func:`path_measures`,
  :func:`added_obstacle_measures`.
- The pour's: :func:`pose_measures` (a pose path against the demonstrations),
  :func:`demonstration_spread` (each demonstration against the others).

Units: metres and degrees as each name says (``_m``, ``_mm``, ``_deg``); paths are (n, 3) in W.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fml_drake.metrics import frechet_distance, resample_by_arc_length
from fml_drake.orientation import angles_between
from fml_drake.paths import interpolate
from fml_drake.systems.check.moving import MovingBodiesTruth
from fml_drake.systems.check.whole_arm import distance_to_polyline, min_clearance
from fml_drake.systems.planner.system import MotionKind, ReplanPolicy, planned_pose
from fml_drake.systems.scenario.scene import quaternions_of

__all__ = [
    "ExecutionResult",
    "POSE_SPACING",
    "added_obstacle_measures",
    "appeared_phrase",
    "demonstration_measures",
    "demonstration_spread",
    "distance_to_cells",
    "execution_summary",
    "horizontal_extent",
    "late_cells",
    "measure_execution",
    "path_measures",
    "pose_measures",
    "rollout_errors",
    "run_summary",
    "tilt",
    "turning_angles_per_cm",
]

# m: arc length between the samples a pose path is measured at (pose_measures)
POSE_SPACING = 0.005


# -- paths ----------------------------------------------------------------------------------------
def turning_angles_per_cm(path) -> np.ndarray:
    """Smoothness measure: the path resampled every 1 cm of arc length, the angle (degrees)
    between each pair of consecutive 1 cm chords. A straight path gives 0; a sharp corner
    gives up to 180. Returns (k,) angles (empty for paths shorter than 2 cm)."""
    chords = np.diff(resample_by_arc_length(path, 0.01), axis=0)
    if len(chords) < 2:
        return np.zeros(0)
    a, b = chords[:-1], chords[1:]
    cosine = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-15)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def horizontal_extent(path) -> float:
    """Largest horizontal (x, y) distance of a path's points from its first point, m."""
    path = np.asarray(path)
    return float(np.max(np.linalg.norm(path[:, :2] - path[0, :2], axis=1)))


def distance_to_cells(grid, cells_mask, points) -> float:
    """Smallest distance (m) from points (n, 3) to the nearest occupied cell's box; 0 inside."""
    cells = np.argwhere(cells_mask)
    if len(cells) == 0:
        return float("inf")
    lower = grid.lower + cells * grid.resolution
    upper = lower + grid.resolution
    best = np.inf
    for p in np.asarray(points):
        gap = np.maximum(np.maximum(lower - p, p - upper), 0.0)
        best = min(best, float(np.min(np.linalg.norm(gap, axis=1))))
    return best


def tilt(R_a, R_b) -> float:
    """The angle (rad) between two orientations (``RotationMatrix``)."""
    return float((R_a.inverse() @ R_b).ToAngleAxis().angle())


# -- the executed motion ---------------------------------------------------------------------------
@dataclass
class ExecutionResult:
    """What the simulated arm did (logged at every 1 ms plant step).

    Attributes:
        times: (K,) s. q: (K, nq) executed joints. q_desired: (K, nq) commanded (differential IK).
        tool_W: (K, 3) executed tool positions. tool_desired_W: (K, 3) forward kinematics of q_desired.
        tracking_error_max, tracking_error_mean: |tool_W - tool_desired_W|, m.
        final_error: |tool at the end - the last commanded tool position|, m.
        goal_error: |tool at the end - the final goal|, m.
        collision_free: no logged step collides with the full scene (late obstacles included,
            also before they appear; moving ones at their logged pose).
        colliding_steps: how many logged steps do.
        colliding_steps_present: how many logged steps collide with the scene as it is at that
            step (a ``late_*`` obstacle from its appearance on): the arm where an obstacle is to
            appear, before it does, touches nothing.
        min_clearance: smallest arm-environment signed distance, every 20 ms, full scene, m.
        min_clearance_after: ``late_*`` name -> smallest clearance after it appeared, m.
        appeared_on_arm: ``late_*`` name -> ``(distance, reach)`` (m) for each obstacle that
            appeared mid-motion nearer the arm than the arm needs to stop (``reach``: the tool's
            speed then squared over twice the emergency deceleration, plus the distance it
            covers in one check period; ``distance`` <= 0: it appeared into the arm): nothing
            the station does can keep the arm off it.
        colliding_steps_appeared: the steps of ``colliding_steps_present`` that touch only
            such obstacles: collisions the scene, not the motion, made.
        path_deviation_max: executed tool's largest distance from the released paths, m.
        duration: s from the first release to the arrival (or the end of the run).
        orientation_tracking_error_max, orientation_tracking_error_mean: rad between the executed
            tool orientation and the commanded one (forward kinematics of q_desired).
        orientation_error_to_plan_max, orientation_error_to_plan_mean: rad between the executed
            tool orientation and the planned one at the same instant (the planner's
            ``X_WE_desired``; includes differential IK's and the joint PD's lag).
        tool_orientations_W: (K, 4) executed tool orientations R_WE, unit quaternions (w, x, y, z).
        v: (K, nv) executed joint velocities.
        moving: with moving obstacles, the :class:`~fml_drake.systems.check.moving.MovingScore` of
            every step against them at their logged true pose (``collision_free`` and
            ``colliding_steps`` count those steps too), else None.
    """

    times: np.ndarray
    q: np.ndarray
    q_desired: np.ndarray
    tool_W: np.ndarray
    tool_desired_W: np.ndarray
    tracking_error_max: float
    tracking_error_mean: float
    final_error: float
    goal_error: float
    collision_free: bool
    colliding_steps: int
    min_clearance: float
    min_clearance_after: dict
    path_deviation_max: float
    duration: float
    orientation_tracking_error_max: float = float("nan")
    orientation_tracking_error_mean: float = float("nan")
    orientation_error_to_plan_max: float = float("nan")
    orientation_error_to_plan_mean: float = float("nan")
    tool_orientations_W: np.ndarray | None = None
    v: np.ndarray | None = None
    moving: object = None
    colliding_steps_present: int = 0
    appeared_on_arm: dict = dataclasses.field(default_factory=dict)
    colliding_steps_appeared: int = 0

    @property
    def moving_collisions_while_moving(self) -> int:
        """Steps the arm, moving, touches a moving obstacle (0 without any)."""
        return 0 if self.moving is None else self.moving.while_moving

    @property
    def moving_collisions_while_stopped(self) -> int:
        """Steps a moving obstacle touches the arm at rest: it moved into the stopped arm."""
        return 0 if self.moving is None else self.moving.while_stopped


def measure_execution(workcell, logs, context, report, goal, policy=None) -> ExecutionResult:
    """Tracking, goal error, collisions at every logged step and clearances of a station run.

    ``policy``: the run's :class:`~fml_drake.systems.planner.system.ReplanPolicy` (default: the
    default one), whose emergency deceleration and check period say how far the arm needs to stop."""
    scene = workcell.scene
    nq = scene.plant.num_positions(scene.robot)
    state = logs["robot_state"].FindLog(context)
    times, q, v = state.sample_times(), state.data().T[:, :nq], state.data().T[:, nq:]
    q_desired = logs["desired_state"].FindLog(context).data().T[:, :nq]
    poses, poses_desired = scene.tool_poses(q), scene.tool_poses(q_desired)
    tool = np.array([X.translation() for X in poses])
    tool_desired = np.array([X.translation() for X in poses_desired])
    error = np.linalg.norm(tool - tool_desired, axis=1)
    executed_R = quaternions_of([X.rotation() for X in poses])
    turn_error = angles_between(executed_R, quaternions_of([X.rotation() for X in poses_desired]))
    released = report.released
    plan_error = np.full(len(times), np.nan)
    if released:
        plan_error = angles_between(executed_R, quaternions_of([planned_pose(released, t).rotation() for t in times]))
    checker = workcell.full_checker
    free = np.asarray(checker.CheckConfigsCollisionFree(list(q)), dtype=bool)
    sampled = np.arange(0, len(times), 20)  # every 20 ms
    clearances = np.array([min_clearance(checker, [q[i]]) for i in sampled])
    after = {name: float(clearances[times[sampled] >= at].min(initial=np.inf))
             for name, at in workcell.appearances.items() if name not in workcell.moving_models}
    present, stage_of = _free_as_it_was(workcell, times, q, free)
    appeared, apart = _appeared_on_arm(workcell, times, q, tool, present, stage_of, policy)
    moving = _moving_score(workcell, logs, context, times, q)
    if moving is not None:
        free &= ~moving.colliding
        present &= ~moving.colliding
        for name in workcell.moving_models:
            after[name] = float(moving.clearance[times >= workcell.appearances[name]].min(initial=np.inf))
    paths = [m.waypoints for m in released]
    deviation = float(np.min([distance_to_polyline(tool[sampled], p) for p in paths], axis=0).max()) if paths else np.nan
    start = released[0].released_at if released else 0.0
    end = report.arrived_at if report.arrived_at is not None else float(times[-1])
    return ExecutionResult(
        times=times, q=q, q_desired=q_desired, tool_W=tool, tool_desired_W=tool_desired,
        tracking_error_max=float(error.max()), tracking_error_mean=float(error.mean()),
        final_error=float(error[-1]), goal_error=float(np.linalg.norm(tool[-1] - goal)),
        collision_free=bool(free.all()), colliding_steps=int(np.count_nonzero(~free)),
        colliding_steps_present=int(np.count_nonzero(~present)),
        min_clearance=float(clearances.min()), min_clearance_after=after, path_deviation_max=deviation,
        duration=float(end - start), orientation_tracking_error_max=float(turn_error.max()),
        orientation_tracking_error_mean=float(turn_error.mean()), orientation_error_to_plan_max=float(plan_error.max()),
        orientation_error_to_plan_mean=float(plan_error.mean()), tool_orientations_W=executed_R, v=v,
        moving=moving, appeared_on_arm=appeared, colliding_steps_appeared=apart,
    )


def _free_as_it_was(workcell, times, q, free) -> tuple[np.ndarray, np.ndarray]:
    """``(present, stage_of)``: whether each step is collision-free against the scene as it is
    then (``workcell.stages``: a late obstacle from its appearance on), given ``free`` against
    the full scene (the last stage's), and each step's stage. Every stage holds a part of the
    full scene, so only the steps that collide with the full scene are checked again."""
    stage_of = np.searchsorted([stage.start for stage in workcell.stages], times + 1e-9, side="right") - 1
    present = np.asarray(free, dtype=bool).copy()
    for k, stage in enumerate(workcell.stages[:-1]):
        steps = np.flatnonzero((stage_of == k) & ~present)
        if len(steps):
            present[steps] = np.asarray(stage.checker.CheckConfigsCollisionFree(list(q[steps])), dtype=bool)
    return present, stage_of


def _appeared_on_arm(workcell, times, q, tool, present, stage_of, policy) -> tuple[dict, int]:
    """The late obstacles that appeared mid-motion within the arm's stopping reach
    (``ExecutionResult.appeared_on_arm``), and the steps colliding with the scene as it is then
    (``present`` False; ``stage_of``: each step's stage) that touch only them."""
    policy = ReplanPolicy() if policy is None else policy
    stages = workcell.stages

    def bodies_of(stage, names) -> set:
        plant = stage.checker.plant()
        return {int(b) for name in names for b in plant.GetBodyIndices(plant.GetModelInstanceByName(name))}

    appeared = {}
    for k, stage in enumerate(stages):
        new = [name for name in stage.late_models if k == 0 or name not in stages[k - 1].late_models]
        i = int(np.searchsorted(times, stage.start - 1e-9))
        if stage.start <= 0 or not new or i >= len(times):
            continue
        j = min(i + 10, len(times) - 1)  # the tool's speed over the next 10 ms
        speed = float(np.linalg.norm(tool[j] - tool[i]) / max(times[j] - times[i], 1e-9))
        reach = speed ** 2 / (2.0 * policy.emergency_deceleration) + speed * policy.check_period
        for name in new:
            distance = _distance_to_bodies(stage.checker, q[i], bodies_of(stage, [name]), reach)
            if distance < reach:
                appeared[name] = (distance, reach)
    apart, bodies = 0, {}
    for i in np.flatnonzero(~present) if appeared else ():
        k = int(stage_of[i])
        names = [name for name in appeared if name in stages[k].late_models]
        if not names:
            continue
        if k not in bodies:
            bodies[k] = bodies_of(stages[k], names)
        clearance = stages[k].checker.CalcRobotClearance(q[i], 1e-6)
        touching = [int(o) for o, d in zip(clearance.other_indices(), clearance.distances()) if d <= 0]
        if touching and all(b in bodies[k] for b in touching):
            apart += 1
    return appeared, apart


def appeared_phrase(name: str, distance: float, reach: float) -> str:
    """A sentence part on an obstacle that appeared within the arm's stopping reach (m)."""
    where = f"{-distance * 1000:.1f} mm into the arm" if distance <= 0 else f"{distance * 1000:.1f} mm from the arm"
    return f"{name} appeared {where}, which needed {reach * 1000:.1f} mm to stop"


def _distance_to_bodies(checker, q, bodies: set, radius: float) -> float:
    """The arm's smallest signed distance (m) to ``bodies`` (body indices of ``checker``'s plant)
    at ``q``; ``radius`` when none is nearer."""
    clearance = checker.CalcRobotClearance(np.asarray(q, dtype=float), max(radius, 1e-6))
    near = [d for o, d in zip(clearance.other_indices(), clearance.distances()) if int(o) in bodies]
    return float(min(near)) if near else float(radius)


def _moving_score(workcell, logs, context, times, q):
    """The steps against the moving obstacles at their logged true pose (None without any)."""
    names = [name for name in workcell.moving_models if f"{name}_state" in logs]
    if not names:
        return None
    nq = q.shape[1]
    states = {name: logs[f"{name}_state"].FindLog(context).data().T for name in names}
    # the arm moves when it is commanded to (a body pushing the held arm makes it move, not the arm)
    velocities = logs["desired_state"].FindLog(context).data().T[:, nq:]
    truth = MovingBodiesTruth(workcell.scenario, names)
    return truth.score(times, q, states, velocities, present_from={n: workcell.appearances[n] for n in names})


def rollout_errors(station, logs, context, execution) -> tuple[float, float]:
    """(rad, rad): the check's predicted joints of the last released plan against differential
    IK's states, and the commanded joint positions' distance from that predicted joint path."""
    rollout = _last_plan_rollout(station, context)
    if rollout is None:
        return float("nan"), float("nan")
    log = logs["joint_positions_commanded"].FindLog(context)
    times, q = log.sample_times(), log.data().T
    # a publish at t logs the state before differential IK's update at t, i.e. the one after t - h
    shifted = rollout.times + station.dik.time_step
    inside = (times >= shifted[0] - 1e-9) & (times <= shifted[-1] + 1e-9)
    predicted = np.stack([np.interp(times[inside], shifted, rollout.q[:, j]) for j in range(q.shape[1])], axis=1)
    error = float(np.abs(predicted - q[inside]).max()) if inside.any() else float("nan")
    during = (execution.times >= rollout.times[0]) & (execution.times <= rollout.times[-1])
    deviation = distance_to_polyline(execution.q_desired[during], rollout.q)
    return error, float(deviation.max()) if len(deviation) else float("nan")


def _last_plan_rollout(station, context):
    """The rollout of the last released plan, up to where it ran (a stop along it retimes the rest)."""
    state = station.check.state(station.check.GetMyContextFromRoot(context))
    report = station.report(context)
    plans = [m for m in report.released if m.kind is MotionKind.PLAN]
    if state.rollout is None or not plans or state.rollout.plan_id != plans[-1].id:
        return None
    rollout = state.rollout
    stops = [m for m in report.released if m.kind is MotionKind.STOP and m.root == plans[-1].id]
    if stops:
        keep = rollout.times <= stops[0].released_at - station.dik.time_step
        rollout = dataclasses.replace(rollout, times=rollout.times[keep], q=rollout.q[keep],
                                      tool_W=rollout.tool_W[keep], desired_W=rollout.desired_W[keep],
                                      arc=rollout.arc[keep])
    return rollout


def execution_summary(execution: ExecutionResult) -> dict:
    summary = {
        "tracking_error_max_mm": execution.tracking_error_max * 1000,
        "tracking_error_mean_mm": execution.tracking_error_mean * 1000,
        "final_error_mm": execution.final_error * 1000,
        "goal_error_mm": execution.goal_error * 1000,
        "collision_free_every_step": execution.collision_free,
        "colliding_steps": execution.colliding_steps,
        "steps_checked": int(len(execution.times)),
        "min_clearance_m": execution.min_clearance,
        "min_clearance_after_appearance_m": execution.min_clearance_after,
        "appeared_within_stopping_reach": {name: {"distance_m": d, "stopping_reach_m": r}
                                           for name, (d, r) in execution.appeared_on_arm.items()},
        "colliding_steps_with_the_scene_as_it_was": execution.colliding_steps_present,
        "colliding_steps_with_what_appeared_there": execution.colliding_steps_appeared,
        "path_deviation_max_mm": execution.path_deviation_max * 1000,
        "duration_s": execution.duration,
        "orientation_tracking_error_max_deg": float(np.degrees(execution.orientation_tracking_error_max)),
        "orientation_tracking_error_mean_deg": float(np.degrees(execution.orientation_tracking_error_mean)),
        "orientation_error_to_plan_max_deg": float(np.degrees(execution.orientation_error_to_plan_max)),
        "orientation_error_to_plan_mean_deg": float(np.degrees(execution.orientation_error_to_plan_mean)),
    }
    if execution.moving is not None:
        summary["moving_obstacles"] = {
            "colliding_steps_while_arm_moves": execution.moving_collisions_while_moving,
            "colliding_steps_arm_at_rest": execution.moving_collisions_while_stopped,
            "min_clearance_m": float(execution.moving.clearance.min(initial=np.inf)),
            "scored_against": "the bodies' logged true pose at every step",
        }
    return summary


# -- a run's record -------------------------------------------------------------------------------
def _plan_record(run, motion, learned) -> dict:
    verdict = run.verdict(motion.id)
    # plans are queries: only the executed one is offered to the learner's rule (auto_learn)
    taken = learned is not None and motion is run.final_plan and bool(learned.plan.auto_learned)
    record = {
        "id": motion.id, "reason": motion.reason.value, "text": motion.text, "created_at_s": motion.created_at,
        "released_at_s": motion.released_at, "kappa": float(motion.plan.kappa),
        "auto_learned": taken, "path_points": int(len(motion.waypoints)),
        "path_length_m": float(motion.plan.length),
        "tool_tilt_at_goal_rad": 0.0 if motion.R_WE_goal is None and motion.orientations is None else
        float((motion.R_WE.inverse() @ motion.end_orientation).ToAngleAxis().angle()),
    }
    if verdict is not None:
        record["check"] = {"code": verdict.code.value, "text": verdict.text, "time_s": verdict.time,
                           "ik_error_mm": verdict.ik_error * 1000, "configurations": verdict.configurations,
                           "colliding_samples": int(len(verdict.colliding_positions))}
    return record


def run_summary(run, learned) -> dict:
    """The JSON-ready record of a :class:`~fml_drake.systems.runs.pipeline.MotionRun`: status,
    every plan with the check's verdict, every stop and replan (time, code, sentence), the
    executed motion's measures, and auto-learning (``learned``: the run's
    :class:`~fml_drake.systems.runs.pipeline.AutoLearning`, or None)."""
    report = run.report
    stops = [] if report is None else [m for m in report.plans if m.kind is MotionKind.STOP]
    final = run.final_plan
    summary = {
        "status": run.status.value,
        "reached": run.reached,
        "reason": "" if run.reached else run.text,
        "goal": np.asarray(run.goal).tolist(),
        "start_configuration": np.asarray(run.q_start).tolist(),
        "start_configurations_tried": run.start_configurations_tried,
        "plans": [_plan_record(run, m, learned) for m in run.plans],
        "stops": [{"id": m.id, "time_s": m.released_at, "stops_plan": m.root, "text": m.text,
                   "braking_distance_m": m.length, "braking_time_s": m.duration} for m in stops],
        "replans": [{"time_s": r.time, "code": r.reason.value, "text": r.text, "plan": r.motion_id} for r in run.replans],
        "kappa": None if final is None else float(final.plan.kappa),
        # the learner's rule on the executed plan (carried over to the map kept after the run)
        "auto_learned": bool(learned is not None and learned.plan.auto_learned),
        "plan_wall_time_s": {str(k): v for k, v in run.plan_seconds.items()},
        "failed_plan_wall_time_s": list(run.failed_plan_seconds),
        "rollout_error_rad": run.rollout_error,
        "commanded_deviation_from_checked_path_rad": run.commanded_deviation,
    }
    if run.execution is not None:
        summary["execution"] = execution_summary(run.execution)
        summary["collision_free"] = run.execution.collision_free
    perceived = getattr(run, "perceived", None)
    if perceived is not None:
        summary["perceived"] = {
            "first_seen_s": perceived.changes[0][0] if perceived.changes else None,
            "cells_seen": int(perceived.seen.sum()), "growths": perceived.version,
            "last_frame_s": perceived.time, "cameras": list(perceived.cameras)}
        if run.execution is not None and run.execution.moving is not None:
            summary["execution"]["moving_obstacles"]["stops"] = stop_timeline(run)
        if perceived.forgotten:  # a forgetting map: its version counts the drops too
            summary["perceived"].update(growths=len(perceived.changes), drops=len(perceived.forgotten),
                                        version=perceived.version)
    return summary


def stop_timeline(run) -> list:
    """Each stop for a perceived map change, in simulated seconds: the frame whose change the check
    found across the rest of the motion, the verdict, the stop's release, the next plan made and
    the next plan released (None if none was)."""
    perceived = getattr(run, "perceived", None)
    if perceived is None or run.report is None:
        return []
    version_times = sorted([t for t, _ in perceived.changes] + [t for t, _ in perceived.forgotten])
    plans = list(run.report.plans)
    out, used = [], set()
    for check in run.checks:
        if check.code.value != "remaining_collides":
            continue
        # the stop the planner made at its next update (every 10 ms) after the verdict
        stop = next((m for m in plans if m.kind is MotionKind.STOP and m.id not in used
                     and check.time - 1e-9 <= m.created_at <= check.time + 0.05), None)
        if stop is None:
            continue
        used.add(stop.id)
        after = [m for m in plans if m.kind is MotionKind.PLAN and m.created_at >= stop.created_at - 1e-9]
        released = [m for m in after if m.released_at is not None]
        out.append({
            "map_changed_s": version_times[check.stage - 1] if 0 < check.stage <= len(version_times) else None,
            "check_found_s": check.time, "stop_released_s": stop.released_at,
            "replan_made_s": after[0].created_at if after else None,
            "replan_released_s": released[0].released_at if released else None})
    return out


# -- the experiments ------------------------------------------------------------------------------
def demonstration_measures(workcell, taught) -> dict:
    """The taught demonstrations: count, points, via-points, turning, extent, end gaps, clearance."""
    demos_W = taught.demonstrations.in_world()
    return {"count": len(demos_W), "points": [int(len(d)) for d in demos_W],
            "via_points_W_m": [np.asarray(d.via_points).tolist() for d in workcell.scenario.task.demonstrations],
            "max_turning_angle_deg_per_cm": [float(np.max(turning_angles_per_cm(d), initial=0.0)) for d in demos_W],
            "horizontal_extent_m": [horizontal_extent(d) for d in demos_W],
            "end_gap_m": [float(g) for g in taught.end_gaps],
            # the virtual hand got stuck (TeachingResult.stuck): the move did not reach its end
            "stuck": [bool(r.stuck) for r in taught.results],
            "min_clearance_while_teaching_m": taught.min_clearance}


def path_measures(workcell, learner, run) -> dict:
    """The executed plan of a run that reached the task's goal: κ, length, turning, how much of it
    the experience covers, the tool's tilt at its ends."""
    task, grid, final = workcell.scenario.task, workcell.grid, run.final_plan
    path, plan = final.waypoints, final.plan
    angles = turning_angles_per_cm(path)
    R_home = workcell.scene.X_WE(workcell.scene.q_home).rotation()
    return {
        "kappa": float(plan.kappa),
        "path_length_m": float(plan.length),
        "straight_line_m": float(np.linalg.norm(task.goal - task.start)),
        "planned_goal_error_m": float(np.linalg.norm(path[-1] - task.goal)),
        "path_max_turning_angle_deg_per_cm": float(np.max(angles, initial=0.0)),
        "path_p95_turning_angle_deg_per_cm": float(np.percentile(angles, 95)) if len(angles) else 0.0,
        "path_horizontal_extent_m": horizontal_extent(path),
        # before any auto-learning: how much of the path runs inside the demonstrations' tubes
        "path_fraction_in_tube": float(np.mean(np.asarray(learner.tube)[tuple(grid.cell_of(path).T)])),
        "path_fraction_F_above_threshold": float(np.mean(interpolate(np.asarray(learner.velocity_map),
                                                                     grid.to_index(path)) >= learner.kappa_threshold)),
        # the tool's angle from the home pose's (pointing down) at the start and at the goal
        "start_tool_tilt_rad": tilt(R_home, final.R_WE),
        "goal_tool_tilt_rad": tilt(R_home, final.end_orientation),
    }


def late_cells(workcell) -> np.ndarray | None:
    """The cells of the ``late_*`` obstacles that the scene as taught does not occupy (None without any)."""
    if not workcell.late_occupancy:
        return None
    return np.logical_or.reduce(list(workcell.late_occupancy.values())) & ~workcell.taught_occupancy


def added_obstacle_measures(workcell, taught, run, kappa_before) -> dict:
    """The obstacles added after teaching: their cells, the demonstration points inside them, the
    executed plan's distance from them, κ of the same query before they entered the map."""
    grid, task = workcell.grid, workcell.scenario.task
    late = late_cells(workcell)
    inside_each = [int(np.count_nonzero(late[tuple(grid.cell_of(d).T)])) for d in taught.demonstrations.in_world()]
    return {"cells": int(late.sum()), "demonstration_points_inside": int(sum(inside_each)),
            # recorded points of each demonstration inside the added obstacle's cells
            "demonstration_points_inside_each": inside_each,
            "start_goal_inside": [bool(late[tuple(grid.cell_of(p)[0])]) for p in (task.start, task.goal)],
            "path_min_distance_m": distance_to_cells(grid, late, run.final_plan.waypoints),
            "kappa_same_query_before_it": kappa_before}


# -- poses (the pour) -----------------------------------------------------------------------------
def pose_measures(positions, orientations, demonstrations_W, demonstration_orientations_W, goal) -> dict:
    """How close a reproduced pose path stays to the demonstrations.

    The path is resampled every :data:`POSE_SPACING` of arc length; at each sample, the angle
    between its orientation and the orientation of the nearest demonstration sample (nearest in
    position, over all demonstrations), mean and max in degrees; position fidelity as the distance
    to the nearest demonstration (mean, max) and the discrete Fréchet distance to the closest one.

    Args:
        positions: (m, 3) tool positions in W, m. orientations: (m, 4) R_WE, unit quaternions (w, x, y, z).
        demonstrations_W, demonstration_orientations_W: lists of (N_i, 3) and (N_i, 4).
        goal: (3,) the goal, m.
    """
    points, quaternions = resample_by_arc_length(positions, POSE_SPACING, orientations)
    samples, sample_orientations = np.concatenate(demonstrations_W), np.concatenate(demonstration_orientations_W)
    _, nearest = cKDTree(samples).query(points)
    error = np.degrees(angles_between(quaternions, sample_orientations[nearest]))
    distance = np.min([distance_to_polyline(points, d) for d in demonstrations_W], axis=0)
    resampled = [resample_by_arc_length(d, POSE_SPACING) for d in demonstrations_W]
    turn = np.degrees(angles_between(quaternions, quaternions[0]))
    return {
        "orientation_error_mean_deg": float(error.mean()), "orientation_error_max_deg": float(error.max()),
        "distance_to_demonstrations_mean_mm": float(distance.mean() * 1000),
        "distance_to_demonstrations_max_mm": float(distance.max() * 1000),
        "frechet_to_closest_demonstration_mm": float(min(frechet_distance(points, d) for d in resampled) * 1000),
        "goal_error_mm": float(np.linalg.norm(points[-1] - np.asarray(goal)) * 1000),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))),
        "largest_turn_from_start_deg": float(turn.max()),
    }


def demonstration_spread(demonstrations_W, orientations_W) -> list:
    """Each demonstration measured against the others (the floor any reproduction meets)."""
    spread = []
    for i, (points, quaternions) in enumerate(zip(demonstrations_W, orientations_W)):
        others = [j for j in range(len(demonstrations_W)) if j != i]
        measures = pose_measures(points, quaternions, [demonstrations_W[j] for j in others],
                                 [orientations_W[j] for j in others], points[-1])
        spread.append({k: measures[k] for k in ("orientation_error_mean_deg", "orientation_error_max_deg",
                                                "distance_to_demonstrations_mean_mm")})
    return spread
