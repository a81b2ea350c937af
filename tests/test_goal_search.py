"""The search of the arm's configurations at a goal (systems/check/goal_search.py)."""

import numpy as np
import pytest

from _systems_support import with_box
from fml_drake.systems.check import goal_search as mut


@pytest.fixture(scope="module")
def forearm_blocked():
    """static_box with a 5 cm cube where the forearm is when the arm reaches the task's goal on the
    branch inverse kinematics finds from home: that configuration collides."""
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.station.kinematics import solve_tool_position_ik

    plain = make_workcell("static_box", resolution=0.03)
    stage = plain.stages[0]
    goal = plain.scenario.task.goal
    q_held, _ = solve_tool_position_ik(stage.checker.model(), stage.scene, goal)
    plant = stage.scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_held)
    elbow = plant.GetBodyByName("forearm_link").EvalPoseInWorld(context).translation()
    wrist = plant.GetBodyByName("wrist_1_link").EvalPoseInWorld(context).translation()
    workcell = make_workcell(with_box("static_box", "post", 0.5 * (elbow + wrist)), resolution=0.03)
    R_held = stage.scene.tool_frame.CalcPoseInWorld(context).rotation()
    return workcell, goal, q_held, R_held


def _tool_position(stage, q):
    plant = stage.scene.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return stage.scene.tool_frame.CalcPoseInWorld(context)


def test_another_branch_is_found_free_when_the_held_one_collides(forearm_blocked):
    workcell, goal, q_held, R_held = forearm_blocked
    stage = workcell.stages[0]
    assert not stage.checker.CheckConfigCollisionFree(q_held)  # the held branch collides at the goal
    search = mut.search_goal_configurations(stage.checker, stage.scene, goal, R_held, q_guesses=(q_held,), seed=0)
    assert search.found and search.configurations >= 2 and search.orientations == 1  # found at the held orientation
    for found in search.free:
        X_WE = _tool_position(stage, found.q)
        assert np.linalg.norm(X_WE.translation() - goal) < 2e-4  # the tool is on the goal (0.1 mm box, per axis)
        assert (R_held.inverse() @ X_WE.rotation()).ToAngleAxis().angle() < 1e-3 and found.tilt == 0.0
        assert stage.checker.CheckConfigCollisionFree(found.q)
        assert found.clearance >= search.margin - 1e-3
        assert mut.branch_distance(found.q, q_held) > 0.3  # another configuration, not the colliding one
    assert "free arm configuration(s)" in search.describe()
    # deterministic: the same search again gives the same configurations bit for bit
    again = mut.search_goal_configurations(stage.checker, stage.scene, goal, R_held, q_guesses=(q_held,), seed=0)
    assert [g.q.tolist() for g in again.free] == [g.q.tolist() for g in search.free]


def test_a_goal_no_configuration_clears_is_refused_saying_what_was_searched(forearm_blocked):
    workcell, goal, q_held, R_held = forearm_blocked
    stage = workcell.stages[0]
    # the tool tip in the middle of the scenario's box (12 x 8 x 14 cm on the table at x 0.33, y 0.90):
    # the wrist is inside it whatever the arm does
    low = np.array([0.33, 0.90, 0.87])
    search = mut.search_goal_configurations(stage.checker, stage.scene, low, R_held, q_guesses=(q_held,), seed=0,
                                            tilts=(0.0, 0.5), directions=4, random_guesses=2)
    assert not search.found
    assert search.orientations == 5 and search.guesses == 4 and search.largest_tilt == 0.5
    assert search.configurations >= 1 and search.nearest_clearance is not None
    assert search.nearest_clearance < search.margin
    text = search.describe()
    assert text.startswith("searched 5 tool orientation(s) at the goal (tilts up to 0.50 rad) from 4 initial guesses")
    assert f"none clears the scene by 5 mm; the nearest clearance found is {search.nearest_clearance * 1000:.1f} mm" in text


def test_bad_goal_and_margin_are_refused(forearm_blocked):
    workcell, goal, _, R_held = forearm_blocked
    stage = workcell.stages[0]
    with pytest.raises(ValueError, match="goal must be three finite numbers"):
        mut.search_goal_configurations(stage.checker, stage.scene, [0.3, np.nan, 1.0], R_held)
    with pytest.raises(ValueError, match="margin must be a finite number >= 0"):
        mut.search_goal_configurations(stage.checker, stage.scene, goal, R_held, margin=-0.01)


def test_a_start_chosen_toward_a_goal_configuration_arrives_there():
    """starts_toward runs differential IK back from the goal configuration to the start: a motion
    from that start (differential IK forward along the same line) arrives in the configuration."""
    from pydrake.math import RigidTransform

    from fml_drake.systems.station.control import DifferentialIK
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.station.kinematics import solve_tool_position_ik

    workcell = make_workcell("static_box", resolution=0.03)
    stage, controller = workcell.stages[0], workcell.controller
    goal, start = workcell.scenario.task.goal, workcell.scenario.task.start
    q_goal, _ = solve_tool_position_ik(stage.checker.model(), stage.scene, goal)
    R_goal = _tool_position(stage, q_goal).rotation()
    target = mut.GoalConfiguration(q=q_goal, R_WE=R_goal, tilt=0.0, clearance=0.01)
    ((q_start, toward),) = list(mut.starts_toward(workcell, start, [target]))
    assert toward is target
    assert stage.checker.CheckConfigCollisionFree(q_start)
    assert np.linalg.norm(_tool_position(stage, q_start).translation() - start) <= 1e-3
    dik = DifferentialIK(plant=controller.plant, tool_frame=controller.tool_frame, q_start=q_start)
    q, begin = q_start, dik.tool_position(q_start)
    steps = int(np.ceil(np.linalg.norm(goal - begin) / 0.001))
    for k in range(1, steps + 200):
        q = dik.step(q, RigidTransform(R_goal, begin + min(k / steps, 1.0) * (goal - begin)))
    assert mut.branch_distance(q, q_goal) < 0.01  # the same configuration at the goal
    # a start too close to one given in exclude is left out
    assert list(mut.starts_toward(workcell, start, [target], exclude=(q_start,))) == []


@pytest.mark.slow
def test_the_run_refuses_only_after_the_search_and_says_what_it_searched(forearm_blocked, tmp_path):
    """The whole pipeline on the blocked scene: the generic starts' motions arrive in a colliding goal
    configuration; the search finds free ones, the starts chosen toward them do not get there
    (the arm cannot follow those branches from the task's start, or its motion strays), so the
    run is refused, saying what was searched, and nothing colliding is executed."""
    from _systems_support import brisk
    from fml_drake.systems.planner.system import MotionStatus
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.teaching.kinesthetic import teach_task

    blocked, goal, _, _ = forearm_blocked
    workcell = make_workcell(brisk(blocked.scenario), resolution=0.03)
    learner = learn(workcell, teach_task(workcell).demonstrations)
    run = plan_checked_motion(workcell, learner)
    assert not run.reached and run.status is not MotionStatus.START_COLLIDES
    # the search is made only after a run whose goal configuration collided
    assert run.goal_search is not None and run.goal_search.found
    assert "before refusing, the goal's arm configurations were searched 1 tool orientation(s)" in run.text
    assert ("the arm cannot follow those branches from the start" in run.text
            or "start(s) chosen on their branches did not reach them collision-free" in run.text)
    assert run.execution is not None and run.execution.collision_free  # nothing colliding was executed


@pytest.fixture(scope="module")
def wrist_blocked():
    """static_box with a 5 cm cube at (0.4106, 0.9346, 1.0488) m, 2 cm above the forearm (80 % of the
    way from the elbow to wrist_1) of the arm at the task's goal on the branch inverse kinematics
    finds from home: that configuration collides, and a configuration the search finds can be
    followed from the task's start (found by trying cubes along that arm's links; whether a
    generic start gets round the cube instead depends on the cube's place to a fraction of a mm)."""
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.station.kinematics import solve_tool_position_ik

    plain = make_workcell("static_box", resolution=0.03)
    stage = plain.stages[0]
    q_held, _ = solve_tool_position_ik(stage.checker.model(), stage.scene, plain.scenario.task.goal)
    return with_box("static_box", "post", [0.4106, 0.9346, 1.0488]), q_held


@pytest.mark.slow
def test_the_run_reaches_the_goal_on_a_branch_the_search_found(wrist_blocked, tmp_path):
    """The whole pipeline where the search pays: the held branch collides at the goal, every generic
    start arrives there, the search finds a free configuration, the start chosen toward it reaches
    the goal in that configuration, and every executed step is collision-free."""
    from _systems_support import brisk
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.teaching.kinesthetic import teach_task

    scenario, q_held = wrist_blocked
    workcell = make_workcell(brisk(scenario), resolution=0.03)
    stage = workcell.stages[0]
    assert not stage.checker.CheckConfigCollisionFree(q_held)  # the held branch collides at the goal
    learner = learn(workcell, teach_task(workcell).demonstrations)
    run = plan_checked_motion(workcell, learner)
    # the search is made only after a run whose goal configuration collided: it ran, so the generic starts failed
    assert run.goal_search is not None and run.goal_search.found
    assert run.reached, run.text
    assert run.steered_to is not None and any(run.steered_to is g for g in run.goal_search.free)
    assert run.execution is not None and run.execution.collision_free
    q_end = run.execution.q[-1]
    assert mut.branch_distance(q_end, run.steered_to.q) < 0.05  # arrived in the configuration it was steered to
    assert mut.branch_distance(q_end, q_held) > 0.3  # not the colliding one
    assert np.linalg.norm(_tool_position(stage, q_end).translation() - workcell.scenario.task.goal) < 0.005
