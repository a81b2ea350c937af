"""``fml-drake loop``: record -> learn -> plan -> check -> execute -> playback, headless.

1. **Teach** three (or the task's) demonstrations by simulated kinesthetic teaching in the
   scene as taught (``late_*`` obstacles absent); they are saved to ``demonstrations.csv``.
2. **Learn** them with FML on the paper's 150^3 workspace at 1 cm; the obstacles present at
   teaching time are known to the learner, ``late_*`` obstacles are added afterwards (Eq. 7).
3. **Plan** from the tool's home position to the goal and turn the path into joints with
   differential IK (tool orientation held).
4. **Check** the whole arm along the joint path. A colliding plan is never executed. If the
   arm collides on the way, the tool positions where it collided, grown by
   ``--region-radius``, are added to the planner's obstacles (Eq. 7) and it plans again. If
   the arm collides *at the goal*, no tool path can help (six joints, six pose constraints):
   the loop then looks for a tilted tool orientation whose goal configuration is free
   (:func:`~fml_drake.systems.check.repair_goal_orientation`) and replans turning the tool to
   it. Colliding regions never cover small balls round the start and the goal
   (``KEEP_FREE_RADIUS``), and shrink near them, so they cannot wall in a free goal.
   Before any of that, the joint path must follow the planned tool path: if differential
   IK strays more than ``--max-ik-deviation`` from it (e.g. stuck at a joint limit or a
   singularity), the plan is not executed; the tool positions it could not follow become
   obstacles the same way and the loop plans again.
   Up to ``--max-replans`` replans; otherwise the loop reports why it cannot.
   A checked plan with κ below the threshold is then auto-learned (added to the experience).
5. **Execute** the joint path on the simulated arm (PD + gravity feed-forward).
6. **Playback**: ``loop.html`` (meshcat animation) and ``loop.rrd`` (rerun), plus
   ``summary.json``.

The scenario's task file (``<scenario>.task.yaml`` beside it) gives the via-points of the
demonstrations and the default goal; see ``fml_drake/models/scenarios/default.task.yaml``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import numpy as np

__all__ = ["add_arguments", "run", "run_loop", "load_task", "LoopFailure", "KEEP_FREE_RADIUS", "MAX_IK_DEVIATION"]

# m: no added obstacle cell lies within this distance of the start or the goal
KEEP_FREE_RADIUS = 0.03
# m: the largest distance allowed between the joint path's tool and the planned tool path
# at the same instant (differential IK lags the target by ~1 mm when it follows)
MAX_IK_DEVIATION = 0.005


class LoopFailure(RuntimeError):
    """The loop could not produce a collision-free plan; the message says why."""


def load_task(scenario) -> dict:
    """The task (demonstrations' via-points, goal) beside a scenario file."""
    import yaml

    from fml_drake.models import scenario_path

    path = scenario_path(scenario)
    name = path.name[: -len(".dmd.yaml")] if path.name.endswith(".dmd.yaml") else path.stem
    task_path = path.with_name(f"{name}.task.yaml")
    if not task_path.is_file():
        raise FileNotFoundError(
            f"scenario {str(scenario)!r} has no task file {task_path.name} beside it "
            "(it lists the demonstrations' via-points and the goal)"
        )
    task = yaml.safe_load(task_path.read_text(encoding="utf-8")) or {}
    demos = task.get("demonstrations")
    if not demos:
        raise ValueError(f"{task_path}: 'demonstrations' must list at least one demonstration")
    for i, demo in enumerate(demos):
        via = np.asarray(demo.get("via_points", []), dtype=float)
        if via.ndim != 2 or via.shape[1] != 3 or len(via) < 1:
            raise ValueError(f"{task_path}: demonstration {i} needs 'via_points' as a list of [x, y, z]")
    task["path"] = str(task_path)
    return task


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="default", help="shipped scenario name or a *.dmd.yaml file (default: default)")
    parser.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), default=None,
                        help="goal of the tool in the world/grid frame, metres (default: the task's goal)")
    parser.add_argument("--out", default="loop_output", help="directory for the playback files and summary.json")
    parser.add_argument("--resolution", type=float, default=0.01, help="grid cell size in metres (default 0.01: 150^3 cells)")
    parser.add_argument("--max-replans", type=int, default=3, help="replans after whole-arm collisions (default 3)")
    parser.add_argument("--region-radius", type=float, default=0.06,
                        help="radius (m) of the colliding region added around the tool per colliding configuration")
    parser.add_argument("--max-ik-deviation", type=float, default=MAX_IK_DEVIATION,
                        help="largest distance (m) of the joint path's tool from the planned tool path before a plan "
                             f"is rejected (default {MAX_IK_DEVIATION})")
    parser.add_argument("--demonstrations", default=None, metavar="FILE",
                        help="use recorded demonstrations (fml_drake CSV, e.g. from a real arm) instead of teaching")
    parser.add_argument("--no-html", action="store_true", help="skip the meshcat HTML recording")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")


def run(args) -> int:
    import logging

    import pydrake.common  # noqa: F401  (links Python's "drake" logger to Drake's C++ log)

    # Drake's informational lines (e.g. about context parallelism) would bury the summary
    logging.getLogger("drake").setLevel(logging.WARNING)
    try:
        summary = run_loop(
            scenario=args.scenario,
            goal=args.goal,
            out_dir=args.out,
            resolution=args.resolution,
            max_replans=args.max_replans,
            region_radius=args.region_radius,
            max_ik_deviation=args.max_ik_deviation,
            demonstrations_file=args.demonstrations,
            html=not args.no_html,
            rrd=not args.no_rrd,
        )
    except (FileNotFoundError, ValueError) as error:
        print(f"fml-drake loop: {error}")
        return 2
    print(format_summary(summary))
    return 0 if summary["executed"] else 1


def format_summary(summary: dict) -> str:
    lines = [f"fml-drake loop on scenario '{summary['scenario']}'"]
    lines.append(
        f"  demonstrations: {summary['demonstrations']['count']} "
        f"({', '.join(str(n) for n in summary['demonstrations']['points'])} points)"
    )
    if summary.get("kappa") is not None:
        lines.append(f"  plan: kappa {summary['kappa']:.3f}, auto-learned {summary['auto_learned']}, "
                     f"replans {summary['replans']}, collision-free {summary['collision_free']}")
    if summary["executed"]:
        e = summary["execution"]
        lines.append(
            f"  execution: tracking error max {e['tracking_error_max_mm']:.3g} mm, mean {e['tracking_error_mean_mm']:.3g} mm, "
            f"final {e['final_error_mm']:.3g} mm, goal error {e['goal_error_mm']:.3g} mm, "
            f"deviation from the planned path {e['path_deviation_max_mm']:.3g} mm, "
            f"min clearance {e['min_clearance_m'] * 1000:.1f} mm, duration {e['duration_s']:.2f} s"
        )
    else:
        lines.append(f"  NOT executed: {summary['reason']}")
    stages = ", ".join(f"{k} {v:.2f}" for k, v in summary["wall_time_s"].items())
    lines.append(f"  wall time (s): {stages}")
    lines.append(f"  files: {', '.join(summary['files'].values())}")
    return "\n".join(lines)


def run_loop(
    scenario="default",
    goal=None,
    out_dir="loop_output",
    *,
    resolution: float = 0.01,
    max_replans: int = 3,
    region_radius: float = 0.06,
    max_ik_deviation: float = MAX_IK_DEVIATION,
    html: bool = True,
    rrd: bool = True,
    meshcat=None,
    task: dict | None = None,
    learner_options: dict | None = None,
    return_details: bool = False,
    demonstrations_file=None,
):
    """Run the whole loop; returns the summary (also written to ``out_dir/summary.json``).

    Args:
        scenario: shipped scenario name or file.
        goal: (3,) tool goal in W, metres (default: the task's ``goal``).
        out_dir: output directory (created).
        resolution: grid cell size, m.
        max_replans: how many times a plan may be redone after a whole-arm collision.
        region_radius: radius (m) of the colliding region per colliding configuration.
        max_ik_deviation: a joint path whose tool strays further (m) from the planned tool
            path is not executed (see the module's step 4).
        html, rrd: write ``loop.html`` / ``loop.rrd``.
        meshcat: a Meshcat to use for the HTML recording (default: start one on localhost).
        task: a task dict overriding the scenario's task file.
        learner_options: extra keyword arguments for FastMarchingLearner.
        return_details: also return a dict with the learner, teaching results, every
            planned motion (rejected and executed) and the execution result.
        demonstrations_file: a demonstrations CSV (see
            :mod:`fml_drake.systems.demonstrations`) used instead of simulated teaching;
            base-frame data without ``X_WB`` are placed with this scenario's base pose.

    Returns:
        the summary dict, or ``(summary, details)`` with ``return_details``.
    """
    total_start = time.perf_counter()
    timings: dict[str, float] = {}

    def stage(name, started):
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - started

    started = time.perf_counter()
    from fml_drake import FastMarchingLearner, NoPathError
    from pydrake.math import RotationMatrix

    from fml_drake.systems.check import (
        check_joint_path,
        colliding_region,
        describe_collision,
        distance_to_polyline,
        repair_goal_orientation,
    )
    from fml_drake.systems.demonstrations import save_demonstrations
    from fml_drake.systems.execution import execute_joint_path, min_clearance
    from fml_drake.systems.planner import plan_joint_path
    from fml_drake.systems.scene import build_scene, make_collision_checker, obstacle_occupancy, workspace_grid
    from fml_drake.systems.teaching import teach_many

    stage("import", started)
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    task = load_task(scenario) if task is None else task
    goal = np.asarray(task["goal"] if goal is None else goal, dtype=float).reshape(-1)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal must be three finite numbers x y z (metres, W frame), got {goal.tolist()}")
    grid = workspace_grid(resolution)
    if not grid.contains(goal)[0]:
        raise ValueError(f"goal {goal.tolist()} lies outside the workspace [{grid.lower.tolist()}, {grid.upper.tolist()}]")

    # 1. teach (or read what was taught elsewhere)
    started = time.perf_counter()
    if demonstrations_file is None:
        teaching, demonstrations = teach_many(scenario, task["demonstrations"], include_late=False)
        times = [r.times for r in teaching]
    else:
        from fml_drake.systems.demonstrations import load_demonstrations

        teaching, demonstrations = [], load_demonstrations(demonstrations_file)
        if demonstrations.frame == "base" and demonstrations.X_WB is None:
            demonstrations.X_WB = build_scene(scenario, include_late=False)[1].X_WB.GetAsMatrix4()
        times = demonstrations.times
    demos_W = demonstrations.in_world()
    for i, demo in enumerate(demos_W):
        grid.check_inside(demo, f"demonstration {i}")
    files = {"demonstrations": str(save_demonstrations(out / "demonstrations.csv", demonstrations))}
    stage("teach", started)

    # 2. obstacles and learning
    started = time.perf_counter()
    taught_obstacles = obstacle_occupancy(scenario, grid, include_late=False)
    all_obstacles = obstacle_occupancy(scenario, grid, include_late=True)
    stage("occupancy", started)
    started = time.perf_counter()
    options = dict(sat=0.25, aoi=5, kappa_threshold=0.6)
    options.update(learner_options or {})
    learner = FastMarchingLearner(grid, obstacles=taught_obstacles, **options)
    learner.learn(demos_W, times=times)
    late = all_obstacles & ~taught_obstacles
    if late.any():
        learner.add_obstacles(late)
    stage("learn", started)

    # 3-4. plan, IK, whole-arm check, replan
    diagram, scene = build_scene(scenario, include_late=True)
    checker, checker_scene = make_collision_checker(scenario, include_late=True)
    teaching_clearance = None
    if teaching:
        started = time.perf_counter()
        teaching_checker, _ = make_collision_checker(scenario, include_late=False)
        # did the taught arm itself stay clear of the scene as it was while teaching?
        teaching_clearance = min(min_clearance(teaching_checker, r.q_trace[::20]) for r in teaching)
        del teaching_checker
        stage("check", started)
    q_start = scene.q_home
    context = scene.plant.CreateDefaultContext()
    scene.plant.SetPositions(context, scene.robot, q_start)
    start = scene.tool_frame.CalcPoseInWorld(context).translation()
    attempts, rejected_paths, motions = [], [], []
    motion, reason, R_WE_goal = None, "", None
    if not checker.CheckConfigCollisionFree(q_start):
        reason = f"the start configuration collides ({describe_collision(checker, q_start)})"
        max_replans = -1  # nothing to plan from
    for attempt in range(max_replans + 1):
        started = time.perf_counter()
        try:
            candidate = plan_joint_path(learner, scene.plant, scene.robot, scene.tool_frame, q_start, goal,
                                        auto_learn=False, R_WE_goal=R_WE_goal)
        except (ValueError, NoPathError) as error:
            stage("plan_ik", started)
            reason = f"no plan after {attempt} replan(s): {error}" if attempt else f"no plan: {error}"
            break
        stage("plan_ik", started)
        motions.append(candidate)
        started = time.perf_counter()
        check = check_joint_path(checker, candidate.q)
        stage("check", started)
        ik_followed = bool(candidate.ik_error <= max_ik_deviation)
        attempts.append({
            "kappa": candidate.plan.kappa,
            "path_points": int(len(candidate.waypoints)),
            "ik_error_mm": candidate.ik_error * 1000,
            "ik_followed_path": ik_followed,
            "collision_free": check.collision_free,
            "colliding_samples": int(len(check.colliding_indices)),
            "goal_configuration_collides": check.goal_collides,
            "first_collision": check.first_collision,
            "tool_tilt_at_goal_rad": float((RotationMatrix(candidate.R_WE).inverse()
                                            @ RotationMatrix(candidate.R_WE_goal)).ToAngleAxis().angle()),
        })
        if not ik_followed:
            rejected_paths.append(candidate.waypoints)
            deviation = np.linalg.norm(candidate.tool_W - candidate.desired_W, axis=1)
            strayed = candidate.desired_W[deviation > max_ik_deviation]
            reason = (f"differential IK did not follow the planned tool path (deviation up to "
                      f"{candidate.ik_error * 1000:.1f} mm, allowed {max_ik_deviation * 1000:.1f} mm, first at "
                      f"{np.round(strayed[0], 3).tolist()} m)")
            region = colliding_region(grid, strayed, region_radius, keep_free=np.vstack([start, goal]),
                                      keep_free_radius=KEEP_FREE_RADIUS)
            if not region.any():
                reason += "; it strays next to the start or the goal, where no tool path can avoid it"
                break
            if attempt == max_replans:
                reason += f", after {max_replans} replans"
            learner.add_obstacles(region)
            continue
        if check.collision_free:
            motion = candidate
            break
        rejected_paths.append(candidate.waypoints)
        reason = f"whole-arm collision not resolved after {max_replans} replans ({check.first_collision})"
        if check.goal_collides:
            started = time.perf_counter()
            repair = repair_goal_orientation(checker, checker_scene.tool_frame, candidate.q[-1], goal, candidate.R_WE)
            stage("check", started)
            if repair is None:
                reason = (f"the arm collides at the goal configuration ({describe_collision(checker, candidate.q[-1])}) "
                          "and no tilted "
                          "tool orientation up to 1 rad frees it; a tool path alone cannot change the arm's "
                          "configuration at the goal")
                break
            attempts[-1]["repair"] = f"tool tilted {repair.tilt:.2f} rad at the goal (clearance {repair.clearance * 1000:.1f} mm)"
            R_WE_goal = RotationMatrix(repair.R_WE_goal)
            continue
        # the start and the goal themselves must stay free, and reachable, for the planner
        region = colliding_region(grid, candidate.tool_W[check.colliding_indices], region_radius,
                                  keep_free=np.vstack([start, goal]), keep_free_radius=KEEP_FREE_RADIUS)
        learner.add_obstacles(region)

    summary = {
        "scenario": str(scenario),
        "goal": goal.tolist(),
        "grid": {"shape": list(grid.shape), "resolution_m": grid.resolution},
        "demonstrations": {
            "count": len(demos_W),
            "points": [int(len(d)) for d in demos_W],
            "ends": [d[-1].tolist() for d in demos_W],
            "min_clearance_while_teaching_m": teaching_clearance,
        },
        "attempts": attempts,
        "replans": max(len(attempts) - 1, 0),
        "collision_free": motion is not None,
        "kappa": attempts[-1]["kappa"] if attempts else None,
        "auto_learned": False,
        "executed": False,
        "reason": "" if motion is not None else reason,
        "wall_time_s": timings,
        "files": files,
    }
    execution = None
    if motion is not None:
        if motion.plan.kappa < learner.kappa_threshold:
            learner.add_path(motion.waypoints, auto_learned=True)
            summary["auto_learned"] = True
        # 5. execute (recorded in meshcat)
        started = time.perf_counter()
        if html and meshcat is None:
            from pydrake.geometry import StartMeshcat

            try:
                meshcat = StartMeshcat()  # serves on localhost only; no browser is opened
            except RuntimeError as error:  # e.g. DRAKE_ALLOW_NETWORK=none switches Meshcat off
                html = False
                summary["html_skipped"] = str(error)
        lines = {f"demonstration_{i}": (d, (0.12, 0.47, 0.71, 1.0)) for i, d in enumerate(demos_W)}
        lines["planned_path"] = (motion.waypoints, (1.0, 0.5, 0.05, 1.0))
        execution = execute_joint_path(
            scenario, motion.times, motion.q, goal=goal, include_late=True, checker=checker,
            meshcat=meshcat if html else None, recording_path_lines=lines,
        )
        stage("execute", started)
        summary["executed"] = True
        summary["execution"] = {
            "tracking_error_max_mm": execution.tracking_error_max * 1000,
            "tracking_error_mean_mm": execution.tracking_error_mean * 1000,
            "final_error_mm": execution.final_error * 1000,
            "goal_error_mm": execution.goal_error * 1000,
            "min_clearance_m": execution.min_clearance,
            "duration_s": execution.duration,
            "ik_error_mm": motion.ik_error * 1000,
            # executed tool against the planned tool path itself (adds the IK's lag)
            "path_deviation_max_mm": float(distance_to_polyline(execution.tool_W, motion.waypoints).max() * 1000),
            "path_length_m": float(motion.plan.length),
        }
        # 6. playback
        if html:
            from fml_drake.systems.playback import save_meshcat_html

            started = time.perf_counter()
            files["html"] = str(save_meshcat_html(meshcat, out / "loop.html"))
            stage("playback_html", started)
        if rrd:
            from fml_drake.systems.playback import arm_chain, write_rerun_recording

            started = time.perf_counter()
            arm_times, arm_points = arm_chain(scene, execution.times, execution.q)
            files["rrd"] = str(write_rerun_recording(
                out / "loop.rrd", grid=grid, velocity_map=learner.velocity_map, demonstrations_W=demos_W,
                planned_path_W=motion.waypoints, executed_times=execution.times, executed_tool_W=execution.tool_W,
                joint_times=execution.times, q=execution.q, q_desired=execution.q_desired, goal_W=goal,
                obstacles=learner.obstacles, rejected_paths_W=rejected_paths,
                arm_times=arm_times, arm_points_W=arm_points,
            ))
            stage("playback_rrd", started)
    timings["total"] = time.perf_counter() - total_start
    files["summary"] = str(out / "summary.json")
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    if return_details:
        details = {"learner": learner, "teaching": teaching, "motions": motions, "executed_motion": motion,
                   "execution": execution, "grid": grid}
        return summary, details
    return summary
