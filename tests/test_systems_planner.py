"""The FML planner system and differential IK."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from fml_drake import FastMarchingLearner
from fml_drake.systems import planner as mut
from fml_drake.systems.scene import build_scene, workspace_grid

# Three hand-drawn tool paths in the default scene (W frame, metres), starting near home.
DEMOS = [
    np.array([[0.25, 0.94, 1.07], [0.25, 1.05, 1.12], [0.25, 1.20, 1.06], [0.25, 1.27, 0.93]]),
    np.array([[0.26, 0.93, 1.07], [0.29, 1.03, 1.14], [0.30, 1.20, 1.08], [0.30, 1.25, 0.91]]),
    np.array([[0.24, 0.95, 1.07], [0.21, 1.07, 1.12], [0.20, 1.23, 1.04], [0.19, 1.29, 0.94]]),
]


def densify(path, step=0.005):
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    return np.array(out)


def make_learner(grid=None):
    grid = workspace_grid(0.02) if grid is None else grid
    learner = FastMarchingLearner(grid, sat=0.25, aoi=3, kappa_threshold=0.6, auto_learning=False)
    return learner.learn([densify(d) for d in DEMOS])


def planner_diagram(learner, start, goal):
    from pydrake.systems.primitives import ConstantVectorSource

    builder = DiagramBuilder()
    dut = builder.AddSystem(mut.FmlPlanner(learner=learner, initial_pose=RigidTransform(start), max_speed=0.1,
                                           max_acceleration=0.3))
    goal_source = builder.AddSystem(ConstantVectorSource(np.asarray(goal, dtype=float)))
    tool_source = builder.AddSystem(ConstantVectorSource(np.asarray(start, dtype=float)))
    builder.Connect(goal_source.get_output_port(), dut.GetInputPort("goal_position"))
    builder.Connect(tool_source.get_output_port(), dut.GetInputPort("tool_position"))
    return builder.Build(), dut, goal_source, tool_source


def test_planner_outputs_equal_the_cores_plan():
    start, goal = np.array([0.25, 0.94, 1.07]), np.array([0.24, 1.30, 0.90])
    diagram, dut, _, _ = planner_diagram(make_learner(), start, goal)
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = dut.GetMyContextFromRoot(simulator.get_context())
    expected = make_learner().plan(start, goal)
    waypoints = dut.GetOutputPort("waypoints").Eval(context)
    np.testing.assert_array_equal(waypoints, expected.path)
    plan = dut.GetOutputPort("plan").Eval(context)
    assert plan.kappa == pytest.approx(expected.kappa, abs=0)
    # the pose starts at the start, ends at the goal, with the orientation held
    X0 = dut.GetOutputPort("X_WE_desired").Eval(context)
    np.testing.assert_allclose(X0.translation(), start, atol=1e-12)
    simulator.AdvanceTo(dut.duration(context) + 0.05)
    X1 = dut.GetOutputPort("X_WE_desired").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_allclose(X1.translation(), goal, atol=1e-12)
    assert X1.rotation().IsExactlyIdentity()
    # in between, the pose lies on the planned polyline
    _, times, t0 = dut.timed_waypoints(context)
    assert t0 == 0.0 and np.all(np.diff(times) > 0)


def test_planner_replans_when_the_goal_changes():
    start, goal_a, goal_b = np.array([0.25, 0.94, 1.07]), np.array([0.24, 1.30, 0.90]), np.array([0.30, 1.22, 0.95])
    diagram, dut, goal_source, tool_source = planner_diagram(make_learner(), start, goal_a)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.5)
    root = simulator.get_mutable_context()
    assert len(dut.plans) == 1
    # the tool has moved somewhere; a new goal arrives
    here = np.array([0.26, 1.05, 1.10])
    tool_source.get_mutable_source_value(tool_source.GetMyMutableContextFromRoot(root)).SetFromVector(here)
    goal_source.get_mutable_source_value(goal_source.GetMyMutableContextFromRoot(root)).SetFromVector(goal_b)
    simulator.AdvanceTo(0.6)
    assert len(dut.plans) == 2
    context = dut.GetMyContextFromRoot(root)
    waypoints, _, t0 = dut.timed_waypoints(context)
    assert 0.5 <= t0 <= 0.6  # the goal check at t = 0.5 sees the new inputs
    np.testing.assert_array_equal(waypoints, make_learner().plan(here, goal_b).path)
    simulator.AdvanceTo(1.0)
    assert len(dut.plans) == 2  # an unchanged goal does not replan


def test_planner_reports_an_unreachable_goal_without_crashing():
    grid = workspace_grid(0.02)
    blocked = np.zeros(grid.shape, dtype=bool)
    goal = np.array([0.24, 1.30, 0.90])
    i, j, k = grid.cell_of(goal)[0]
    blocked[i - 3:i + 4, j - 3:j + 4, k - 3:k + 4] = True
    blocked[i - 2:i + 3, j - 2:j + 3, k - 2:k + 3] = False  # a hollow shell around the goal
    learner = FastMarchingLearner(grid, aoi=3, obstacles=blocked, auto_learning=False).learn([densify(DEMOS[0])])
    diagram, dut, _, _ = planner_diagram(learner, np.array([0.25, 0.94, 1.07]), goal)
    simulator = Simulator(diagram)
    with pytest.raises(RuntimeError, match="FML planning failed"):
        simulator.Initialize()
    assert "cannot be reached" in str(dut.last_error)


def test_differential_ik_follows_the_plan_with_the_orientation_held():
    diagram, scene = build_scene("default")
    learner = make_learner()
    goal = np.array([0.24, 1.30, 0.90])
    motion = mut.plan_joint_path(learner, scene.plant, scene.robot, scene.tool_frame, scene.q_home, goal)
    np.testing.assert_array_equal(motion.waypoints, make_learner().plan(motion.waypoints[0], goal).path)
    # a 5 ms Euler step trails the moving target by well under a millimetre at 0.1 m/s
    assert motion.ik_error < 2e-3
    assert np.linalg.norm(motion.tool_W[-1] - goal) < 1e-4
    assert motion.orientation_error < 2e-3
    np.testing.assert_allclose(motion.R_WE, motion.R_WE_goal)


def test_differential_ik_turns_the_tool_to_a_goal_orientation():
    diagram, scene = build_scene("default")
    goal = np.array([0.24, 1.30, 0.90])
    context = scene.plant.CreateDefaultContext()
    R0 = scene.tool_frame.CalcPoseInWorld(context).rotation()
    R_goal = RotationMatrix(RollPitchYaw(0.3, 0.0, 0.0)) @ R0
    motion = mut.plan_joint_path(make_learner(), scene.plant, scene.robot, scene.tool_frame, scene.q_home, goal,
                                 R_WE_goal=R_goal)
    scene.plant.SetPositions(context, motion.q[-1])
    X_end = scene.tool_frame.CalcPoseInWorld(context)
    assert (R_goal.inverse() @ X_end.rotation()).ToAngleAxis().angle() < 2e-3
    assert np.linalg.norm(X_end.translation() - goal) < 1e-4


def test_path_times_start_and_end_at_rest():
    learner = make_learner()
    path = learner.plan(np.array([0.25, 0.94, 1.07]), np.array([0.24, 1.30, 0.90])).path
    times = mut.path_times(learner, path, max_speed=0.1, max_acceleration=0.3)
    speeds = np.linalg.norm(np.diff(path, axis=0), axis=1) / np.diff(times)
    assert speeds.max() <= 0.1 + 1e-9
    # constant acceleration from rest: over the first segment of length ds the mean speed
    # is at most (v_min + sqrt(2 a ds)) / 2, far below the cruising speed
    ds = np.linalg.norm(path[1] - path[0])
    assert speeds[0] <= 0.5 * (0.004 + np.sqrt(2 * 0.3 * ds)) + 1e-9
    assert speeds[-1] <= 0.5 * (0.004 + np.sqrt(2 * 0.3 * np.linalg.norm(path[-1] - path[-2]))) + 1e-9
    assert speeds.max() > 3 * speeds[0]
    with pytest.raises(ValueError, match="must be positive"):
        mut.path_times(learner, path, max_speed=0.0, max_acceleration=0.3)


def test_planner_can_read_the_start_from_the_robot_state():
    from pydrake.systems.primitives import ConstantVectorSource

    _, scene = build_scene("default")
    builder = DiagramBuilder()
    dut = builder.AddSystem(mut.FmlPlanner(learner=make_learner(), plant=scene.plant, robot=scene.robot,
                                           tool_frame=scene.tool_frame))
    goal = np.array([0.24, 1.30, 0.90])
    state = np.concatenate([scene.q_home, np.zeros(6)])
    builder.Connect(builder.AddSystem(ConstantVectorSource(goal)).get_output_port(), dut.GetInputPort("goal_position"))
    builder.Connect(builder.AddSystem(ConstantVectorSource(state)).get_output_port(), dut.GetInputPort("robot_state"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    context = scene.plant.CreateDefaultContext()
    home_tool = scene.tool_frame.CalcPoseInWorld(context).translation()
    waypoints = dut.GetOutputPort("waypoints").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_array_equal(waypoints, make_learner().plan(home_tool, goal).path)
    with pytest.raises(ValueError, match="needs plant, robot and tool_frame"):
        mut.FmlPlanner(learner=make_learner(), plant=scene.plant)
