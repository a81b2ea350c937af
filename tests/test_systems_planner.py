"""The FML planner system on its own: outputs, replans, failures, timed motions and safe stops."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from _systems_support import HAND_DRAWN, densify
from fml_drake import FastMarchingLearner
from fml_drake.systems.planner import system as mut
from fml_drake.systems.scenario.scene import workspace_grid

START, GOAL, OTHER_GOAL = np.array([0.25, 0.94, 1.07]), np.array([0.24, 1.30, 0.90]), np.array([0.30, 1.22, 0.95])


def make_learner(obstacles=None):
    learner = FastMarchingLearner(workspace_grid(0.02), sat=0.25, aoi=3, kappa_threshold=0.6, auto_learning=False,
                                  obstacles=obstacles)
    return learner.learn([densify(d) for d in HAND_DRAWN])


def planner_diagram(learner, start, goal, **options):
    """FmlPlanner alone (no check connected), its inputs from constant sources."""
    builder = DiagramBuilder()
    dut = builder.AddSystem(mut.FmlPlanner(learner=learner, initial_pose=RigidTransform(start), max_speed=0.1,
                                           max_acceleration=0.3, **options))
    goal_source = builder.AddSystem(ConstantVectorSource(np.asarray(goal, dtype=float)))
    tool_source = builder.AddSystem(ConstantVectorSource(np.asarray(start, dtype=float)))
    builder.Connect(goal_source.get_output_port(), dut.GetInputPort("goal_position"))
    builder.Connect(tool_source.get_output_port(), dut.GetInputPort("tool_position"))
    return builder.Build(), dut, goal_source, tool_source


def test_planner_outputs_equal_the_cores_plan_and_leave_the_learner_untouched():
    learner = make_learner()
    diagram, dut, _, _ = planner_diagram(learner, START, GOAL)
    simulator = Simulator(diagram)
    simulator.Initialize()
    context = dut.GetMyContextFromRoot(simulator.get_context())
    expected = make_learner().plan(START, GOAL)
    motion = dut.GetOutputPort("plan").Eval(context)
    np.testing.assert_array_equal(motion.waypoints, expected.path)
    assert motion.plan.kappa == expected.kappa and motion.released_at == 0.0  # no check: released at once
    assert len(learner.experience) == len(HAND_DRAWN)  # planned on a copy, never auto-learned
    X0 = dut.GetOutputPort("X_WE_desired").Eval(context)
    np.testing.assert_allclose(X0.translation(), START, atol=1e-12)
    simulator.AdvanceTo(motion.duration + 0.05)
    context = dut.GetMyContextFromRoot(simulator.get_context())
    X1 = dut.GetOutputPort("X_WE_desired").Eval(context)
    np.testing.assert_allclose(X1.translation(), GOAL, atol=1e-12)
    assert X1.rotation().IsExactlyIdentity()  # the orientation held
    report = dut.GetOutputPort("plan_history").Eval(context)
    assert report.phase is mut.PlannerPhase.ARRIVED and report.status is mut.MotionStatus.REACHED
    assert np.all(np.diff(motion.times) > 0)


def test_planner_replans_when_the_goal_changes():
    diagram, dut, goal_source, tool_source = planner_diagram(make_learner(), START, GOAL)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.5)
    root = simulator.get_mutable_context()
    # the tool has moved somewhere; a new goal arrives
    here = np.array([0.26, 1.05, 1.10])
    tool_source.get_mutable_source_value(tool_source.GetMyMutableContextFromRoot(root)).SetFromVector(here)
    goal_source.get_mutable_source_value(goal_source.GetMyMutableContextFromRoot(root)).SetFromVector(OTHER_GOAL)
    simulator.AdvanceTo(0.6)
    report = dut.GetOutputPort("plan_history").Eval(dut.GetMyContextFromRoot(root))
    # the moving plan is first stopped along its path, then the new goal planned from where the tool is
    kinds = [m.kind for m in report.plans]
    assert kinds[:2] == [mut.MotionKind.PLAN, mut.MotionKind.STOP]
    assert [r.reason for r in report.replans] in ([], [mut.ReplanReason.GOAL_MOVED])
    simulator.AdvanceTo(2.0)
    report = dut.GetOutputPort("plan_history").Eval(dut.GetMyContextFromRoot(root))
    assert [m.kind for m in report.plans] == [mut.MotionKind.PLAN, mut.MotionKind.STOP, mut.MotionKind.PLAN]
    (replan,) = report.replans
    assert replan.reason is mut.ReplanReason.GOAL_MOVED and "goal moved" in replan.text
    np.testing.assert_array_equal(report.plans[-1].waypoints, make_learner().plan(here, OTHER_GOAL).path)
    simulator.AdvanceTo(2.5)
    assert len(dut.GetOutputPort("plan_history").Eval(dut.GetMyContextFromRoot(root)).plans) == 3


def test_an_unreachable_goal_ends_in_a_failed_status_not_an_exception():
    grid = workspace_grid(0.02)
    blocked = np.zeros(grid.shape, dtype=bool)
    i, j, k = grid.cell_of(GOAL)[0]
    blocked[i - 3:i + 4, j - 3:j + 4, k - 3:k + 4] = True
    blocked[i - 2:i + 3, j - 2:j + 3, k - 2:k + 3] = False  # a hollow shell around the goal
    told = []
    diagram, dut, _, _ = planner_diagram(make_learner(blocked), START, GOAL,
                                         on_plan=lambda motion, seconds: told.append((motion, seconds)))
    simulator = Simulator(diagram)
    simulator.Initialize()
    report = dut.GetOutputPort("plan_history").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    assert report.phase is mut.PlannerPhase.FAILED and report.status is mut.MotionStatus.NO_PLAN
    assert "cannot be reached" in report.status_text
    # the failed plan's wall time is told too, with no motion
    assert len(told) == 1 and told[0][0] is None and told[0][1] > 0
    # it holds the pose it had
    X = dut.GetOutputPort("X_WE_desired").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    np.testing.assert_array_equal(X.translation(), START)


def test_scheduled_obstacles_enter_the_map_when_they_appear():
    learner = make_learner()
    grid = learner.grid
    wall = np.zeros(grid.shape, dtype=bool)
    wall[tuple(grid.cell_of([0.25, 1.15, 1.08])[0])] = True
    dut = mut.FmlPlanner(learner=learner, obstacle_schedule=[(1.0, "late_wall", wall)])
    assert not dut.working_learner(0.99).obstacles.any()
    assert dut.working_learner(1.0).obstacles[tuple(grid.cell_of([0.25, 1.15, 1.08])[0])]
    assert not learner.obstacles.any()


def _motion(R_WE_goal=None):
    learner = make_learner()
    path = learner.plan(START, GOAL).path
    times = mut.path_times(learner, path, max_speed=0.1, max_acceleration=0.3)
    R = RotationMatrix(RollPitchYaw(np.pi, 0.0, 0.0))
    return mut.Motion(id=0, kind=mut.MotionKind.PLAN, reason=mut.ReplanReason.FIRST_PLAN, waypoints=path, times=times,
                      R_WE=R, R_WE_goal=R_WE_goal, goal=GOAL, created_at=0.0, released_at=0.0)


def test_a_stop_brakes_along_the_path_at_the_deceleration_asked():
    motion = _motion()
    tau = 1.2
    v, s = motion.speed_at(tau), motion.arc_at(tau)
    assert v > 0.05
    stop = mut.stop_motion(motion, tau, 1.2, id=1, deceleration=0.25)
    # v^2 / (2 a) of braking, from where the motion was, on its path
    assert stop.length == pytest.approx(v * v / (2 * 0.25), rel=1e-6)
    assert stop.arc_offset == pytest.approx(s)
    assert stop.duration == pytest.approx(v / 0.25, rel=1e-6)
    np.testing.assert_allclose(stop.waypoints[0], motion.pose_at(tau).translation(), atol=1e-12)
    from fml_drake.systems.check.whole_arm import distance_to_polyline

    assert distance_to_polyline(stop.waypoints, motion.waypoints).max() < 1e-12
    # the speed falls from the motion's to rest
    assert stop.speed_at(0.0) == pytest.approx(v, rel=0.05) and stop.speed_at(stop.duration) == 0.0
    assert stop.root == motion.id and stop.parent == motion.id and stop.released_at == 1.2


def test_a_stop_with_little_room_brakes_harder_up_to_the_emergency_limit():
    motion = _motion()
    tau = 1.2
    v, s = motion.speed_at(tau), motion.arc_at(tau)
    room = 0.5 * v * v / (2 * 0.25)  # half the normal braking distance
    stop = mut.stop_motion(motion, tau, 1.2, id=1, deceleration=0.25, limit_arc=s + room, emergency_deceleration=2.0)
    assert stop.arc_offset + stop.length == pytest.approx(s + room, rel=1e-9)
    halted = mut.stop_motion(motion, tau, 1.2, id=2, deceleration=np.inf)
    assert halted.length == 0.0 and halted.duration == 0.0


def test_a_turn_to_the_goal_orientation_follows_the_arc_length():
    R_goal = RotationMatrix(RollPitchYaw(np.pi, 0.4, 0.0))
    motion = _motion(R_goal)
    assert (motion.pose_at(0.0).rotation().inverse() @ motion.R_WE).ToAngleAxis().angle() < 1e-12
    assert (motion.end_pose.rotation().inverse() @ R_goal).ToAngleAxis().angle() < 1e-9
    half = motion.orientation_at_arc(motion.length / 2)
    assert (motion.R_WE.inverse() @ half).ToAngleAxis().angle() == pytest.approx(0.2, abs=1e-9)


def test_path_times_start_and_end_at_rest():
    learner = make_learner()
    path = learner.plan(START, GOAL).path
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


def test_a_grown_mask_holds_every_cell_within_the_radius():
    rng = np.random.default_rng(3)
    mask = np.zeros((14, 12, 10), dtype=bool)
    mask[tuple(rng.integers(2, 9, size=(3, 4)))] = True
    before = mask.copy()
    grown = mut.grown_mask(mask, 0.02, 0.05)
    centres = np.argwhere(mask) * 0.02
    every = np.stack(np.meshgrid(*[np.arange(n) for n in mask.shape], indexing="ij"), axis=-1).reshape(-1, 3) * 0.02
    near = (np.linalg.norm(every[:, None, :] - centres[None, :, :], axis=2) <= 0.05).any(axis=1)
    np.testing.assert_array_equal(grown.reshape(-1), near)
    np.testing.assert_array_equal(mask, before)  # the mask given is not changed
    assert mut.grown_mask(mask, 0.02, 0.019) is mask and mut.grown_mask(mask, 0.02, 0.0) is mask


def test_grown_obstacles_enter_the_map_and_a_plan_they_block_is_made_on_them_as_they_are():
    """The scheduled obstacles enter the map grown by ``obstacle_dilation``; where the growth
    closes the only way (a hole in a shell round the goal), the plan is made on the obstacles as
    they are, and its time counts both tries."""
    from fml_drake.paths import NoPathError

    learner = make_learner()
    grid = learner.grid
    shell = np.zeros(grid.shape, dtype=bool)
    i, j, k = grid.cell_of(GOAL)[0]
    shell[i - 3:i + 4, j - 3:j + 4, k - 3:k + 4] = True
    shell[i - 2:i + 3, j - 2:j + 3, k - 2:k + 3] = False
    shell[i - 1:i + 2, j - 3, k - 1:k + 2] = False  # a 3 x 3 cell hole towards the start
    told = []
    diagram, dut, _, _ = planner_diagram(learner, START, GOAL, obstacle_schedule=[(0.0, "late_shell", shell)],
                                         obstacle_dilation=0.04,
                                         on_plan=lambda motion, seconds: told.append((motion, seconds)))
    grown = dut.working_learner(0.0, grown=True).obstacles
    assert grown[i, j - 3, k] and not dut.working_learner(0.0, grown=False).obstacles[i, j - 3, k]
    with pytest.raises(NoPathError):  # the growth closes the hole
        dut.working_learner(0.0, keep_free=(START, GOAL)).plan(START, GOAL)
    simulator = Simulator(diagram)
    simulator.Initialize()
    report = dut.GetOutputPort("plan_history").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    (motion,) = report.plans
    expected = dut.working_learner(0.0, keep_free=(START, GOAL), grown=False).plan(START, GOAL)
    np.testing.assert_array_equal(motion.waypoints, expected.path)
    assert len(told) == 1 and told[0][0] is motion and told[0][1] > 0
    with pytest.raises(ValueError, match="obstacle_dilation must be"):
        mut.FmlPlanner(learner=learner, obstacle_dilation=-0.01)


def test_policy_and_planner_reject_bad_settings():
    with pytest.raises(ValueError, match="ReplanPolicy.region_radius must be"):
        mut.ReplanPolicy(region_radius=-0.01)
    with pytest.raises(ValueError, match="max_replans >= 0"):
        mut.ReplanPolicy(max_replans=-1)
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import build_scene, scene_directives

    _, scene = build_scene(scene_directives(load_scenario("default")))
    with pytest.raises(ValueError, match="needs plant, robot and tool_frame"):
        mut.FmlPlanner(learner=make_learner(), plant=scene.plant)


def test_planner_state_copies_are_the_values_themselves():
    import copy

    state = mut.PlannerState(motion=_motion())
    assert copy.deepcopy(state) is state  # immutable: Drake's per-update copy costs nothing
    with pytest.raises(ValueError):
        state.motion.waypoints[0, 0] = 1.0  # and its arrays are read-only
