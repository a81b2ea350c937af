"""The station: one Diagram with the planner, differential IK and the whole-arm check inside."""

import numpy as np
import pytest

from _execution_checks import recompute_execution, sampled_clearances
from _systems_support import brisk, hand_drawn_learner
from fml_drake.systems.station import diagram as mut
from fml_drake.systems.check.whole_arm import CheckCode, distance_to_polyline
from fml_drake.systems.runs.pipeline import run_checked_motion, simulate, simulation_diagram
from fml_drake.systems.planner.system import MotionKind, ReplanReason
from fml_drake.systems.values import NO_PLAN

GOAL = np.array([0.24, 1.30, 0.90])  # behind the default scene's box, off every demonstration's end
OTHER_GOAL = np.array([0.33, 1.24, 0.98])


@pytest.fixture(scope="module")
def cell():
    """The default scene on a 2 cm grid with a learner of three hand-drawn moves (no teaching)."""
    workcell = mut.make_workcell("default", resolution=0.02)
    return workcell, hand_drawn_learner(workcell)


@pytest.fixture(scope="module")
def brisk_cell(cell):
    """The same with motions twice as fast (shorter simulations of the same decisions)."""
    workcell = mut.make_workcell(brisk("default"), resolution=0.02)
    return workcell, cell[1]


def test_station_exports_named_ports_and_starts_at_its_start_configuration(cell):
    workcell, learner = cell
    q_start = workcell.scene.q_home + np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    dut = mut.MakeStation(workcell, learner=learner, q_start=q_start)
    diagram = dut.diagram
    assert [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())] == ["goal"]
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert {"robot_state", "X_WE", "X_WE_desired", "plan", "plan_history", "check_status", "check_history"} <= outputs
    assert diagram.GetSubsystemByName("whole_arm_check") is dut.check
    context = diagram.CreateDefaultContext()
    np.testing.assert_array_equal(diagram.GetOutputPort("robot_state").Eval(context)[:6], q_start)
    np.testing.assert_array_equal(diagram.GetOutputPort("joint_positions_commanded").Eval(context), q_start)
    np.testing.assert_array_equal(diagram.GetOutputPort("desired_state").Eval(context), np.r_[q_start, np.zeros(6)])
    X_WE = diagram.GetOutputPort("X_WE").Eval(context)
    np.testing.assert_allclose(X_WE.GetAsMatrix4(), workcell.scene.X_WE(q_start).GetAsMatrix4(), atol=1e-15)
    assert diagram.GetOutputPort("plan").Eval(context) is NO_PLAN  # nothing planned before initialization


def test_the_station_plans_each_start_by_its_corridor_on_a_copy_of_the_learner(cell):
    """The station's planner plans on a copy of the learner with the experience region off
    (``corridor_learner``); the learner given keeps its parameters and is not the copy. Among
    moving bodies the copy also takes ``replanning_options`` (finer coarse blocks, a smaller
    exact budget)."""
    from fml_drake.planners import replanning_options

    workcell, learner = cell
    dut = mut.MakeStation(workcell, learner=learner)
    planning = dut.planner.learner.config
    assert dut.planner.learner is not learner
    assert (planning.region_budget, planning.coarsening, planning.exact_budget) == (0, None, 300_000)
    assert learner.config.region_budget > 0
    np.testing.assert_array_equal(dut.planner.learner.velocity_map, learner.velocity_map)
    assert mut.corridor_learner(dut.planner.learner) is dut.planner.learner  # set so already: no copy
    moving = mut.corridor_learner(learner, moving=True)
    assert replanning_options(learner.grid.shape) == {"region_budget": 0, "coarsening": 2, "exact_budget": 50_000}
    assert (moving.config.region_budget, moving.config.coarsening, moving.config.exact_budget) == (0, 2, 50_000)
    assert mut.corridor_learner(moving, moving=True) is moving and mut.corridor_learner(moving) is moving
    assert (learner.config.coarsening, learner.config.exact_budget) == (None, 300_000)


def test_a_planner_that_is_not_a_learner_is_planned_with_as_it_is(cell):
    """The campaign's peers (here the straight line) have no planning settings: the station
    plans with the planner given, not a copy, and its run ends with a verdict, not an error."""
    from fml_drake.systems.campaign.methods import StraightLinePlanner

    workcell, learner = cell
    straight = StraightLinePlanner(workcell, [np.array([[0.4, 1.0, 1.1], [0.3, 1.2, 1.0]])])
    assert mut.corridor_learner(straight) is straight and mut.corridor_learner(straight, moving=True) is straight
    dut = mut.MakeStation(workcell, learner=straight)
    assert dut.planner.learner is straight
    run = run_checked_motion(workcell, straight, q_start=workcell.scene.q_home, goal=OTHER_GOAL)
    np.testing.assert_allclose(run.plans[0].waypoints[-1], OTHER_GOAL, atol=1e-9)  # the segment, to the goal
    assert run.reached or run.text, run.status


def test_station_reaches_the_goal_releasing_only_a_checked_plan(cell):
    workcell, learner = cell
    run = run_checked_motion(workcell, learner, q_start=workcell.scene.q_home, goal=GOAL)
    assert run.reached, run.text
    plan = run.final_plan
    verdict = run.verdict(plan.id)
    # the check passed the plan inside the diagram before the planner released it
    assert verdict.code is CheckCode.FREE and verdict.time < plan.released_at
    assert verdict.configurations > 500  # the whole joint path, one configuration per 5 ms
    # what was checked is what the arm was commanded: the rollout equals differential IK's joints,
    # and the joint PD's target at every plant step stays on that checked joint path
    assert run.rollout_error < 1e-9
    assert run.commanded_deviation < 1e-4
    execution = run.execution
    np.testing.assert_allclose(np.diff(execution.times), 1e-3, atol=1e-9)  # every plant step is logged
    # the targets, on the errors and clearances recomputed here from the logged joints ...
    recomputed = recompute_execution(workcell, execution, GOAL)
    assert recomputed.tracking_error_max <= 2e-3  # target: tool tracking within 2 mm
    assert recomputed.goal_error <= 1e-3
    _, clearances = sampled_clearances(workcell.scenario, execution)
    assert execution.collision_free and clearances.min() > 0.005
    # ... and the run reports those values
    np.testing.assert_allclose(execution.tool_W, recomputed.tool_W, rtol=0, atol=1e-12)
    for name in ("tracking_error_max", "tracking_error_mean", "final_error", "goal_error"):
        assert getattr(execution, name) == pytest.approx(getattr(recomputed, name), rel=0, abs=1e-12), name
    assert execution.min_clearance == pytest.approx(clearances.min(), rel=0, abs=1e-9)


def test_a_goal_changed_mid_motion_is_reached_from_where_the_arm_was(brisk_cell):
    workcell, learner = brisk_cell
    run = run_checked_motion(workcell, learner, q_start=workcell.scene.q_home, goal=GOAL,
                             goal_changes=((1.0, OTHER_GOAL),))
    assert run.reached, run.text
    np.testing.assert_array_equal(run.goal, OTHER_GOAL)
    goal_error = recompute_execution(workcell, run.execution, OTHER_GOAL).goal_error
    assert goal_error <= 1e-3 and run.execution.goal_error == pytest.approx(goal_error, rel=0, abs=1e-12)
    (replan,) = run.replans
    assert replan.reason is ReplanReason.GOAL_MOVED and replan.time >= 1.0
    released = run.report.released
    assert [m.kind for m in released] == [MotionKind.PLAN, MotionKind.STOP, MotionKind.PLAN]
    first, stop, second = released
    # the arm braked along the first path (no step off it) as soon as the goal moved ...
    assert 1.0 <= stop.released_at <= 1.01
    assert distance_to_polyline(stop.waypoints, first.waypoints).max() < 1e-9
    # ... and the new path starts where the arm was when it was planned
    execution = run.execution
    here = execution.tool_W[np.searchsorted(execution.times, second.created_at)]
    assert np.linalg.norm(second.waypoints[0] - here) < 1e-3
    np.testing.assert_array_equal(second.waypoints[-1], OTHER_GOAL)
    assert run.verdict(second.id).code is CheckCode.FREE


def test_two_simulations_from_the_default_context_are_bit_identical(brisk_cell):
    workcell, learner = brisk_cell
    station = mut.MakeStation(workcell, learner=learner)
    changes = ((0.8, OTHER_GOAL),)
    diagram, logs = simulation_diagram(station, GOAL, changes)
    runs = []
    for _ in range(2):
        context = simulate(diagram, station, goal_changes=changes, settle_time=0.2)
        report = station.report(context)
        runs.append(({name: log.FindLog(context).data().copy() for name, log in logs.items()},
                     [(m.id, m.kind, m.created_at, m.released_at, m.waypoints.copy()) for m in report.plans],
                     report.replans, station.check_history(context)))
    (logs_a, plans_a, replans_a, checks_a), (logs_b, plans_b, replans_b, checks_b) = runs
    assert len(plans_a) >= 3  # the first plan, the stop, the plan to the new goal
    for name in logs_a:
        np.testing.assert_array_equal(logs_a[name], logs_b[name])
    for a, b in zip(plans_a, plans_b, strict=True):
        assert a[:4] == b[:4]
        np.testing.assert_array_equal(a[4], b[4])
    assert replans_a == replans_b
    assert [(c.plan_id, c.code, c.time) for c in checks_a] == [(c.plan_id, c.code, c.time) for c in checks_b]
    # the learner the planner was built with is untouched: every plan used a copy with its obstacles
    assert not np.any(np.asarray(learner.obstacles) & ~workcell.taught_occupancy)


# -- a box appears across the path while the arm moves -------------------------------------------
@pytest.fixture(scope="module")
def box_run():
    """``box_appears_mid_motion`` through the whole pipeline: taught, learned at 1 cm, executed."""
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.teaching.kinesthetic import teach_task

    workcell = mut.make_workcell("box_appears_mid_motion")
    learner = learn(workcell, teach_task(workcell).demonstrations)
    return workcell, plan_checked_motion(workcell, learner)


def test_the_post_appears_one_second_into_the_motion(box_run):
    workcell, run = box_run
    assert workcell.appearances == {"late_post": 1.0}
    first = run.report.released[0]
    assert first.kind is MotionKind.PLAN and first.released_at < 0.1
    # the first plan was checked (and released) against the scene without the post
    assert run.verdict(first.id).stage == 0 and workcell.stages[0].late_models == ()
    # its joints, rolled out again here and checked against the full scene, would hit the post
    check = run.station.check
    stage = workcell.stages[-1]
    assert stage.late_models == ("late_post",) and stage.start == 1.0
    rollout = check.rollout(first, run.q_start, 0.0, workcell.scene.X_WE(run.q_start))
    assert not np.all(stage.checker.CheckConfigsCollisionFree(list(rollout.q)))


def test_the_station_stops_before_the_post_and_replans_online(box_run):
    workcell, run = box_run
    assert run.reached, run.text
    obstacle_replans = [r for r in run.replans if r.reason is ReplanReason.OBSTACLE_APPEARED]
    assert len(obstacle_replans) >= 1 and obstacle_replans[0].time > 1.0
    remaining = [c for c in run.checks if c.code is CheckCode.REMAINING_COLLIDES]
    assert remaining and 1.0 <= remaining[0].time <= 1.02  # seen at the first check after it appeared
    stops = [m for m in run.report.released if m.kind is MotionKind.STOP]
    assert stops and stops[0].released_at <= 1.03
    # the stop ends before the first predicted collision, with the policy's margin
    policy = run.station.planner.policy
    assert stops[0].arc_offset + stops[0].length <= remaining[0].first_collision_arc - policy.stop_margin + 1e-9
    replanned = run.final_plan
    assert replanned.reason is ReplanReason.OBSTACLE_APPEARED
    assert run.verdict(replanned.id).code is CheckCode.FREE
    recomputed = recompute_execution(workcell, run.execution, run.goal)
    assert recomputed.goal_error <= 1e-3 and recomputed.tracking_error_max <= 2e-3
    assert run.execution.goal_error == pytest.approx(recomputed.goal_error, rel=0, abs=1e-12)
    assert run.execution.tracking_error_max == pytest.approx(recomputed.tracking_error_max, rel=0, abs=1e-12)


def test_no_logged_step_of_the_executed_motion_collides(box_run):
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives

    workcell, run = box_run
    execution = run.execution
    np.testing.assert_allclose(np.diff(execution.times), 1e-3, atol=1e-9)
    # a fresh checker of the full scene, the post present from t = 0 (stricter than the run's)
    checker, _ = make_collision_checker(scene_directives(workcell.scenario))
    free = np.asarray(checker.CheckConfigsCollisionFree(list(execution.q)), dtype=bool)
    assert free.all(), f"{np.count_nonzero(~free)} colliding steps"
    assert execution.collision_free and execution.colliding_steps == 0
    # the clearances, recomputed from the logged joints against the full scene: the arm keeps off
    # the post once it is there, and the run reports the same smallest clearances
    times, clearances = sampled_clearances(workcell.scenario, execution)
    after = clearances[times >= workcell.appearances["late_post"]]
    assert after.min() > 0.0
    assert execution.min_clearance_after["late_post"] == pytest.approx(after.min(), rel=0, abs=1e-9)
    assert execution.min_clearance == pytest.approx(clearances.min(), rel=0, abs=1e-9)


def test_the_station_sees_the_post_and_is_never_told_of_it(box_run):
    """Perceived (the shipped scenario's setting): the planner has no obstacle schedule, the check
    one stage (the scene as taught), and both learn of the post from the cameras alone."""
    from fml_drake.systems.perception.occupancy import compare_occupancy

    workcell, run = box_run
    station = run.station
    assert workcell.perceives and station.perceives
    assert workcell.obstacle_schedule() == () and station.check.stages == (workcell.taught,)
    perceived = run.perceived
    # nothing seen before the post is placed; the post whole, at the first frame at or after 1.0 s
    first_seen = perceived.changes[0][0]
    assert 1.0 - 1e-9 <= first_seen < 1.0 + 1.0 / 15
    errors = compare_occupancy(perceived.seen, workcell.late_occupancy["late_post"], workcell.grid)
    assert errors.missed == 0 and errors.invented_away == 0, errors
    # the check found the rest of the motion colliding with the perceived cells, and the arm was
    # stopped, within 100 ms (simulated) of the post becoming visible
    remaining = next(c for c in run.checks if c.code is CheckCode.REMAINING_COLLIDES)
    assert "perceived" in remaining.text and remaining.stage >= 1
    stop = next(m for m in run.report.released if m.kind is MotionKind.STOP)
    assert stop.released_at - 1.0 <= 0.1
    # the replan was checked against the perceived cells only
    assert "perceived" in run.verdict(run.final_plan.id).text


def test_announced_late_obstacles_are_handed_to_the_planner_and_the_check():
    """For comparison, ``perception.late_obstacles: announced``: the scenario tells the station of
    the post at its time (its model in the check's second stage, its cells in the planner's map)."""
    import dataclasses

    from _systems_support import brisk
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.scenario.schema import PerceptionConfig
    from fml_drake.systems.teaching.kinesthetic import teach_task

    scenario = brisk("box_appears_mid_motion")
    scenario = dataclasses.replace(scenario, perception=PerceptionConfig(late_obstacles="announced"))
    workcell = mut.make_workcell(scenario, resolution=0.02)
    assert not workcell.perceives and len(workcell.obstacle_schedule()) == 1
    run = plan_checked_motion(workcell, learn(workcell, teach_task(workcell).demonstrations))
    assert not run.station.perceives and run.perceived is None and len(run.station.check.stages) == 2
    assert run.reached and run.execution.collision_free, run.text
    remaining = [c for c in run.checks if c.code is CheckCode.REMAINING_COLLIDES]
    assert remaining and "late_post" in remaining[0].text


def test_a_late_obstacle_is_parked_out_of_view_then_placed_and_stays_put():
    """The perceiving station's late post: 10 m below the table until 1 s, then where the
    scenario welds it, and still there (the table's contact does not move it) half a second on."""
    from pydrake.systems.analysis import Simulator

    workcell = mut.make_workcell("box_appears_mid_motion", resolution=0.02)
    station = mut.MakeStation(workcell, learner=hand_drawn_learner(workcell))
    diagram, _ = simulation_diagram(station, workcell.scenario.task.goal)
    simulator = Simulator(diagram)
    simulator.Initialize()
    plant = station.scene.plant
    [placement] = workcell.placements
    post = plant.GetBodyByName(placement.body, plant.GetModelInstanceByName("late_post"))

    def pose():
        return plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(simulator.get_context()), post).translation()

    simulator.AdvanceTo(1.0)
    assert pose()[2] < -9.0 and station.perceived(simulator.get_context()).version == 0
    station.place_late_obstacles(simulator.get_mutable_context(), 0.5, 1.0)
    simulator.AdvanceTo(1.5)
    np.testing.assert_allclose(pose(), placement.X_WB.translation(), atol=1e-4)
    seen = station.perceived(simulator.get_context())
    assert seen.version >= 1 and seen.changes[0][0] == pytest.approx(1.0)


@pytest.mark.slow
def test_what_the_arm_hides_from_one_camera_is_seen_as_it_moves_and_checked_again():
    """box_added_later from home with the front camera alone: at first the wrist hides a fifth of
    the box from it; the cells come into view as the arm moves away, each growth is checked
    against the rest of the motion, and the run is collision-free (with both cameras nothing is
    missed from the first frame: test_perception's test_two_cameras_see_an_object_hidden_from_one)."""
    import dataclasses

    from fml_drake.systems.perception.occupancy import compare_occupancy
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.teaching.kinesthetic import teach_task

    scenario = load_scenario("box_added_later")
    scenario = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, start=None))
    one = dataclasses.replace(scenario, cameras=[c for c in scenario.cameras if c.name == "camera_front_left"])
    workcell = mut.make_workcell(one)
    run = plan_checked_motion(workcell, learn(workcell, teach_task(workcell).demonstrations))
    truth, grid = workcell.late_occupancy["late_box"], workcell.grid

    def missed_by(time):
        mask = np.zeros(grid.shape, dtype=bool)
        mask.reshape(-1)[run.perceived.seen_at(time)] = True
        return compare_occupancy(mask, truth, grid).missed

    assert missed_by(0.0) > 0.1 * truth.sum()  # hidden by the arm at home
    assert missed_by(run.perceived.time) == 0 and run.perceived.version > 2
    # the running motion was checked again against the grown map, every verdict on a map that existed
    assert any(c.stage >= 2 for c in run.checks), "the growing map was never checked against"
    assert all(c.stage <= run.perceived.version for c in run.checks)
    assert run.reached and run.execution.collision_free, run.text
