"""The whole-arm check, and what the station does with a plan the arm cannot follow collision-free."""

import re

import numpy as np
import pytest

from _execution_checks import full_scene_checker, recompute_execution
from _systems_support import brisk, default_taught, with_box
from fml_drake.systems.check import whole_arm as mut
from fml_drake.systems.planner.system import ReplanReason
from fml_drake.systems.scenario.schema import load_scenario
from fml_drake.systems.scenario.scene import build_scene, make_collision_checker, scene_directives, workspace_grid

HOME_FOREARM_POINT = [-0.10, 0.0, 0.0273]  # in the forearm's body frame: the middle of its cylinder


def _forearm_point_at_home():
    _, scene = build_scene(scene_directives(load_scenario("default")))
    context = scene.plant.CreateDefaultContext()
    return scene, scene.plant.GetBodyByName("forearm_link").body_frame().CalcPoseInWorld(context).multiply(
        HOME_FOREARM_POINT)


def test_edges_between_free_configurations_are_checked():
    scene, p_W = _forearm_point_at_home()
    checker, _ = make_collision_checker(scene_directives(with_box("default", "blocker", p_W)))
    # the elbow swung 0.9 rad either way moves the forearm clear of the box
    q_left, q_right = scene.q_home + [0, 0, 0.9, 0, 0, 0], scene.q_home - [0, 0, 0.9, 0, 0, 0]
    assert not checker.CheckConfigCollisionFree(scene.q_home)
    result = mut.check_joint_path(checker, [q_left, q_right])
    # both ends are free; only the sweep between them passes the forearm through the box
    assert result.colliding_configurations.size == 0
    np.testing.assert_array_equal(result.colliding_edges, [0])
    assert not result.collision_free and not result.goal_collides
    assert mut.check_joint_path(checker, [q_left, q_left + [0, 0, 0.1, 0, 0, 0]]).collision_free
    with pytest.raises(ValueError, match="q_path must have shape"):
        mut.check_joint_path(checker, np.zeros((3, 5)))


def test_the_check_finds_what_drakes_check_of_every_edge_finds():
    """Edges no longer than the checker's step are their two ends (checked with the configurations);
    the verdicts on a path of short and long edges, through the box and beside it, are those of
    Drake's CheckEdgeCollisionFree on every edge between free ends."""
    scene, p_W = _forearm_point_at_home()
    checker, _ = make_collision_checker(scene_directives(with_box("default", "blocker", p_W)))
    rng = np.random.default_rng(5)
    elbow = np.concatenate([np.linspace(0.9, -0.9, 40), [-0.9, 0.9], np.linspace(0.9, 0.6, 90)])
    q_path = scene.q_home + np.outer(elbow, [0, 0, 1, 0, 0, 0]) + rng.normal(0, 1e-3, (len(elbow), 6))
    result = mut.check_joint_path(checker, q_path)
    free = [checker.CheckConfigCollisionFree(q) for q in q_path]
    expected = [k for k in range(len(q_path) - 1)
                if free[k] and free[k + 1] and not checker.CheckEdgeCollisionFree(q_path[k], q_path[k + 1])]
    np.testing.assert_array_equal(result.colliding_configurations, np.flatnonzero(~np.asarray(free)))
    np.testing.assert_array_equal(result.colliding_edges, expected)
    assert 40 in expected  # the long swing back through the box, between free ends
    assert result.colliding_configurations.size > 0  # the sweep through it, in short edges


@pytest.mark.parametrize("dimension,points,vertices", [(3, 400, 60), (6, 3000, 500), (3, 200, 2)])
def test_distance_to_polyline_is_every_segments_distance_bit_for_bit(dimension, points, vertices):
    rng = np.random.default_rng(dimension + vertices)
    polyline = np.cumsum(rng.normal(0, 0.01, (vertices, dimension)), axis=0)
    if vertices > 2:
        polyline[vertices // 2] = polyline[vertices // 2 - 1]  # a segment of length 0
        polyline[3] += 0.4  # and two long ones
    query = polyline[rng.integers(0, vertices, points)] + rng.normal(0, 0.03, (points, dimension))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    u = np.clip(np.sum((query[:, None] - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0.0, 1.0)
    every = np.min(np.linalg.norm(query[:, None] - (a + u[..., None] * ab), axis=2), axis=1)
    np.testing.assert_array_equal(mut.distance_to_polyline(query, polyline), every)
    np.testing.assert_array_equal(mut.distance_to_polyline(query[:0], polyline), np.zeros(0))
    np.testing.assert_array_equal(mut.distance_to_polyline(query, polyline[:1]),
                                  np.linalg.norm(query - polyline[0], axis=1))


def test_min_clearance_is_the_nearest_environment_pair_within_the_influence_distance():
    from pydrake.planning import RobotCollisionType

    checker, scene = make_collision_checker(scene_directives(load_scenario("static_box")))
    rng = np.random.default_rng(8)
    samples = scene.q_home + rng.uniform(-1.2, 1.2, (60, 6))  # near the box and table, far, and colliding

    def asked_once(q, influence):
        clearance = checker.CalcRobotClearance(q, influence)
        environment = [d for d, t in zip(clearance.distances(), clearance.collision_types())
                       if t == RobotCollisionType.kEnvironmentCollision]
        return min(environment) if environment else influence

    for influence in (0.3, 0.08, 0.03):
        values = [mut.min_clearance(checker, [q], influence_distance=influence) for q in samples]
        assert values == [asked_once(q, influence) for q in samples]
        assert mut.min_clearance(checker, samples, influence_distance=influence) == min(values)
    assert any(v < 0 for v in values) and any(v == 0.03 for v in values)


def test_colliding_region_is_a_ball_around_each_tool_position():
    grid = workspace_grid(0.01)
    region = mut.colliding_region(grid, [[0.5, 0.5, 0.5], [0.9, 0.9, 0.9]], 0.05)
    expected = 2 * 4 / 3 * np.pi * 0.05 ** 3 / 0.01 ** 3
    assert abs(region.sum() - expected) / expected < 0.1  # cell-centre counting of a 5-cell ball
    assert region[50, 50, 50] and not region[50, 50, 56]


def test_colliding_region_never_walls_in_a_free_goal():
    from scipy.ndimage import label

    grid = workspace_grid(0.01)
    goal = np.array([0.505, 0.505, 0.505])
    # the arm collided with the tool 2 cm before the goal (the goal configuration itself is free)
    colliding = goal + np.array([[-0.02, 0.0, 0.0], [-0.04, 0.0, 0.0], [-0.06, 0.0, 0.0], [-0.10, 0.0, 0.0]])

    def goal_reachable(region):
        components, _ = label(~region)
        cell = tuple(grid.cell_of(goal)[0])
        return components[cell] != 0 and components[cell] == components[0, 0, 0]

    # cutting a free ball out of full 6 cm balls leaves the goal a sealed pocket
    carved = mut.colliding_region(grid, colliding, 0.06) & ~mut.colliding_region(grid, goal, 0.03)
    assert not carved[tuple(grid.cell_of(goal)[0])] and not goal_reachable(carved)
    region = mut.colliding_region(grid, colliding, 0.06, keep_free=[goal], keep_free_radius=0.03)
    assert goal_reachable(region)
    centres = grid.lower + (np.argwhere(region) + 0.5) * grid.resolution
    assert np.min(np.linalg.norm(centres - goal, axis=1)) > 0.03
    # far from the goal the region is the full ball
    assert region[tuple(grid.cell_of(colliding[-1] + [0, 0.045, 0])[0])]


def test_distance_to_polyline():
    polyline = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], dtype=float)
    points = np.array([[0.5, 0.2, 0], [2, 0, 0], [1.1, 0.5, 0.3], [-1, 0, 0]])
    np.testing.assert_allclose(mut.distance_to_polyline(points, polyline), [0.2, 1.0, np.hypot(0.1, 0.3), 1.0])


# -- the station with a box only the whole-arm check can see ---------------------------------------
def _run(scenario):
    """The default task in ``scenario``, learned at 2 cm from the default scene's taught moves."""
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.station.diagram import make_workcell

    workcell = make_workcell(brisk(scenario), resolution=0.02)
    return workcell, plan_checked_motion(workcell, learn(workcell, default_taught().demonstrations))


def test_a_plan_whose_goal_configuration_collides_is_replanned_with_a_tilted_tool():
    """A small box where the forearm rests at the goal: the tool-point planner cannot see it."""
    box_centre = np.array([0.4654, 1.2119, 1.1125])
    workcell, run = _run(with_box("default", "blocker", box_centre))
    first, last = run.plans[0], run.final_plan
    verdict = run.verdict(first.id)
    # the first plan: its tool path stays far from the box, yet the arm collides at the goal
    assert np.min(np.linalg.norm(first.waypoints - box_centre, axis=1)) > 0.2
    assert verdict.code is mut.CheckCode.GOAL_CONFIGURATION_COLLIDES
    assert "forearm_link - blocker::box_link" in verdict.text and "tool tilted" in verdict.text
    assert first.released_at is None  # never executed
    # the replan turns the tool at the goal; that joint path is free and is the one executed
    assert run.reached and last.reason is ReplanReason.GOAL_CONFIGURATION_COLLIDES
    assert last.R_WE_goal is not None and run.verdict(last.id).code is mut.CheckCode.FREE
    _assert_collision_free_at_the_goal(workcell, run)
    # the tilt: the one the verdict names is the angle from the held orientation to the replan's
    # goal orientation, and the arm, at rest at the goal (its logged joints, forward kinematics
    # here), holds the tool that much tilted
    tilt = float(re.search(r"tool tilted ([0-9.]+) rad", verdict.text).group(1))
    assert tilt > 0.0
    assert _angle(first.R_WE, last.R_WE_goal) == pytest.approx(tilt, abs=0.005)  # the text rounds to 0.01
    R_end = workcell.controller.X_WE(run.execution.q[-1]).rotation()
    assert _angle(R_end, last.R_WE_goal) < 1e-3
    assert _angle(first.R_WE, R_end) == pytest.approx(tilt, abs=0.005)


def _angle(a, b) -> float:
    return float(a.InvertAndCompose(b).ToAngleAxis().angle())


def test_a_path_the_wrist_collides_on_is_replanned_round_the_colliding_region():
    """A box overhead that the wrist, not the tool, runs into half-way."""
    box_centre = np.array([0.2559, 1.129, 1.2469])
    workcell, run = _run(with_box("default", "blocker", box_centre))
    first, last = run.plans[0], run.final_plan
    verdict = run.verdict(first.id)
    assert verdict.code is mut.CheckCode.PATH_COLLIDES
    assert "wrist" in verdict.text and "blocker::box_link" in verdict.text
    # the tool itself never came near: only the whole-arm check could catch this
    assert np.min(np.linalg.norm(first.waypoints - box_centre, axis=1)) > 0.1
    assert len(verdict.colliding_positions) > 0 and len(run.report.regions) >= 1
    # the replanned path differs, is collision-free, and is what ran
    assert run.reached and last is not first and last.reason is ReplanReason.PATH_COLLIDES
    assert run.verdict(last.id).code is mut.CheckCode.FREE
    _assert_collision_free_at_the_goal(workcell, run)


def _assert_collision_free_at_the_goal(workcell, run):
    """Every logged step free of the full scene and the tool within 1 mm of the goal at the end, both
    recomputed from the logged joints (and so reported)."""
    free = full_scene_checker(workcell.scenario).CheckConfigsCollisionFree(list(run.execution.q))
    assert all(free) and run.execution.collision_free
    goal_error = recompute_execution(workcell, run.execution, run.goal).goal_error
    assert goal_error < 1e-3 and run.execution.goal_error == pytest.approx(goal_error, rel=0, abs=1e-12)


def _blocked_start(late_obstacles: str):
    """The default scene with a late box at 0 s right where the forearm rests at home."""
    import dataclasses

    from fml_drake.systems.scenario.schema import PerceptionConfig, load_scenario
    from fml_drake.systems.station.diagram import make_workcell

    scene, p_W = _forearm_point_at_home()
    scenario = with_box("default", "late_blocker", p_W)
    perception = dataclasses.replace(load_scenario("default").perception, late_obstacles=late_obstacles)
    return scene, make_workcell(dataclasses.replace(scenario, perception=perception), resolution=0.03)


def test_a_colliding_start_is_reported_before_anything_is_planned():
    """Announced: the station is told of the box at 0 s, so the start is refused before it is built."""
    from fml_drake.systems.runs.pipeline import run_checked_motion
    from fml_drake.systems.planner.system import MotionStatus

    scene, workcell = _blocked_start("announced")
    run = run_checked_motion(workcell, None, q_start=scene.q_home, goal=workcell.scenario.task.goal)
    assert run.status is MotionStatus.START_COLLIDES and run.report is None and run.plans == []
    assert "start configuration collides (forearm_link - late_blocker::box_link" in run.text


def test_a_start_among_perceived_cells_is_refused_by_the_check_and_nothing_moves():
    """Perceived: the station knows of the box only from its cameras' first frame; the check then
    finds the start configuration among the perceived cells and no motion is released."""
    from _systems_support import hand_drawn_learner
    from fml_drake.systems.runs.pipeline import run_checked_motion
    from fml_drake.systems.planner.system import MotionStatus

    scene, workcell = _blocked_start("perceived")
    assert workcell.perceives and workcell.known is workcell.taught
    run = run_checked_motion(workcell, hand_drawn_learner(workcell), q_start=scene.q_home,
                             goal=workcell.scenario.task.goal)
    assert run.status is MotionStatus.START_COLLIDES, run.text
    assert run.report is not None and run.report.released == []
    assert "start configuration collides (forearm_link - the perceived cells" in run.text


def test_an_obstacle_that_appears_into_the_arm_is_counted_apart_from_the_motions_collisions():
    """A box that appears mid-motion at 0.5 s where the forearm rests: against the full scene
    every step collides, against the scene as it was only the steps from 0.5 s on; it appeared
    nearer than the arm needs to stop (into it), so those steps are the scene's doing
    (``appeared_on_arm``). An arm swung clear of the box meets none, and a box there from the
    start is the motion's own collision."""
    import dataclasses

    from fml_drake.systems.runs import measures
    from fml_drake.systems.scenario.schema import LateObstacle
    from fml_drake.systems.station.diagram import make_workcell

    scene, p_W = _forearm_point_at_home()
    base = with_box("default", "late_blocker", p_W)

    def workcell_with_box_at(appears_at):
        return make_workcell(dataclasses.replace(
            base, perception=dataclasses.replace(base.perception, late_obstacles="announced"),
            task=dataclasses.replace(base.task, late_obstacles=[LateObstacle(model="late_blocker",
                                                                              appears_at=appears_at)])),
            resolution=0.03)

    def measured(workcell, q):
        free = np.asarray(workcell.full_checker.CheckConfigsCollisionFree(list(q)), dtype=bool)
        present, stage_of = measures._free_as_it_was(workcell, times, q, free)
        return free, present, measures._appeared_on_arm(workcell, times, q, tool, present, stage_of, None)

    times = np.arange(0.0, 0.8, 0.001)
    resting = np.tile(scene.q_home, (len(times), 1))
    tool = np.tile(scene.X_WE(scene.q_home).translation(), (len(times), 1))
    free, present, (appeared, apart) = measured(workcell_with_box_at(0.5), resting)
    assert not free.any()
    np.testing.assert_array_equal(present, times < 0.5 - 1e-9)
    assert list(appeared) == ["late_blocker"] and appeared["late_blocker"][0] < 0  # into the arm
    assert appeared["late_blocker"][1] == 0.0  # at rest, the arm needs no room to stop
    assert apart == np.count_nonzero(~present) == 300
    free, present, found = measured(workcell_with_box_at(0.5), resting + [0, 0, 0.9, 0, 0, 0])
    assert free.all() and present.all() and found == ({}, 0)
    free, present, found = measured(workcell_with_box_at(0.0), resting)
    assert not present.any() and found == ({}, 0)


@pytest.mark.parametrize("turning", ["held", "to a goal orientation", "per waypoint"])
def test_a_rollout_is_the_arms_steps_one_by_one_bit_for_bit(turning):
    """The check rolls a plan out with its poses interpolated all at once; the joints, commanded
    positions and arcs are those of stepping the differential IK with the planner's pose of each step."""
    import dataclasses

    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

    from fml_drake.systems.planner.system import Motion, MotionKind, ReplanPolicy, planned_pose
    from fml_drake.systems.scenario.scene import make_controller_plant, quaternions_of
    from fml_drake.systems.station.control import DifferentialIK

    _, scene = build_scene(scene_directives(load_scenario("default")))
    plant, controller = make_controller_plant(scene)
    dik = DifferentialIK(plant=plant, tool_frame=controller.tool_frame, q_start=scene.q_home)
    X_home = scene.X_WE(scene.q_home)
    start = np.asarray(X_home.translation())
    waypoints = start + np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.01], [0.04, 0.015, 0.01], [0.05, 0.03, 0.0]])
    times = np.array([0.0, 0.25, 0.45, 0.6])
    R_goal = X_home.rotation() @ RotationMatrix(RollPitchYaw(0.0, 0.2, 0.1))
    orientations = None
    if turning == "per waypoint":
        orientations = quaternions_of([X_home.rotation() @ RotationMatrix(RollPitchYaw(0.0, 0.05 * i, 0.0))
                                       for i in range(len(waypoints))])
    motion = Motion(id=0, kind=MotionKind.PLAN, reason=ReplanReason.FIRST_PLAN, waypoints=waypoints, times=times,
                    R_WE=X_home.rotation(), R_WE_goal=R_goal if turning == "to a goal orientation" else None,
                    goal=waypoints[-1], created_at=0.0, orientations=orientations)
    policy = ReplanPolicy()
    t_check = 0.0125  # between two of differential IK's steps
    # held a millimetre off the path's start, so a step held or released tells apart
    X_hold = RigidTransform(X_home.rotation(), start + [0.001, 0.0, 0.0])
    rollout = mut.roll_out(dik, motion, scene.q_home, t_check, X_hold, check_period=policy.check_period,
                           settle=policy.rollout_settle)
    released = dataclasses.replace(motion, released_at=t_check + policy.check_period)
    q, qs, desired, arcs = scene.q_home, [scene.q_home], [X_hold.translation()], [0.0]
    for t in rollout.times[1:]:
        held = t < released.released_at - 1e-9
        X = X_hold if held else planned_pose((released,), t)
        q = dik.step(q, X)
        qs.append(q)
        desired.append(np.asarray(X.translation()))
        arcs.append(0.0 if held else motion.arc_at(t - released.released_at))
    assert rollout.times[-1] >= released.released_at + motion.duration + policy.rollout_settle - dik.time_step
    assert np.array_equal(rollout.q, np.asarray(qs))
    assert np.array_equal(rollout.desired_W, np.asarray(desired))
    assert np.array_equal(rollout.arc, np.asarray(arcs))
    assert np.array_equal(rollout.tool_W, np.stack([dik.tool_position(q) for q in qs]))
    # the arm turns as asked: the last rolled-out configuration holds the motion's end orientation
    R_end = controller.X_WE(rollout.q[-1]).rotation()
    assert (R_end.inverse() @ motion.end_orientation).ToAngleAxis().angle() < 0.01
    poses, _ = motion.poses_at([0.0, 0.3, 0.6, 0.9])
    for tau, X in zip([0.0, 0.3, 0.6, 0.9], poses):
        assert np.array_equal(X.GetAsMatrix4(), motion.pose_at(tau).GetAsMatrix4())
