"""The station on ``box_slides_across``: a post pushed across the taught moves while the arm moves.

One run of the whole pipeline (taught, learned at 1 cm, planned, checked, executed while the
cameras watch the post move); minutes on the 2-core machine, hence slow.
"""

import numpy as np
import pytest

from fml_drake.systems.check.whole_arm import CheckCode
from fml_drake.systems.planner.system import MotionKind, MotionStatus

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def slide():
    from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.teaching.kinesthetic import teach_task

    workcell = make_workcell("box_slides_across")
    learner = learn(workcell, teach_task(workcell).demonstrations)
    return workcell, learner, plan_checked_motion(workcell, learner)


@pytest.fixture(scope="module")
def slide_run(slide):
    workcell, _, run = slide
    return workcell, run


def test_no_executed_step_collides_while_the_arm_moves(slide_run):
    workcell, run = slide_run
    execution = run.execution
    assert execution.moving is not None and len(execution.moving.colliding) == len(execution.times)
    assert execution.moving_collisions_while_moving == 0
    # every colliding step (with the static scene or the post) is the post moving into the arm at rest
    assert execution.colliding_steps == execution.moving_collisions_while_stopped


def test_every_released_plan_was_checked_free_first(slide_run):
    workcell, run = slide_run
    plans = [m for m in run.report.released if m.kind is MotionKind.PLAN]
    assert plans
    for motion in plans:
        verdicts = [c for c in run.checks if c.plan_id == motion.id and c.code is CheckCode.FREE]
        assert verdicts and verdicts[0].time <= motion.released_at + 1e-9, motion.id


def test_the_status_says_what_happened(slide_run):
    workcell, run = slide_run
    assert run.status in (MotionStatus.REACHED, MotionStatus.BLOCKED), (run.status, run.text)
    assert run.text
    if run.status is MotionStatus.REACHED:
        assert run.execution.goal_error <= 1e-3
    else:
        assert run.text.startswith("no safe plan for")


def test_the_post_moved_as_the_scenario_says_and_the_map_forgot_its_trail(slide_run):
    workcell, run = slide_run
    (timeline,) = workcell.timelines
    station = run.station
    perceived = run.perceived
    assert perceived.forgotten, "a forgetting map drops the cells the post left"
    # where the post appeared: none of its cells is remembered once it has gone (both cameras see
    # the table there again)
    start = workcell.late_occupancy["late_post"]
    if perceived.time > timeline.appears_at + 0.2 / 0.04:  # 20 cm travelled: clear of where it was
        assert not (perceived.seen & start).any()
    assert station.obstacle_event_times == (timeline.appears_at, timeline.ends_at)


def test_the_moving_station_plans_each_start_by_its_corridor_and_leaves_the_learner(slide):
    """Among moving bodies too the station plans on a copy of the learner set for a changing map
    (``replanning_options``: the experience region off, coarse blocks of 3 cells at 150³, an exact
    budget of 50 k cells), and repairs; the learner given keeps its parameters."""
    from fml_drake import FmlConfig

    workcell, learner, run = slide
    planner = run.station.planner
    assert planner.repairs and planner.learner is not learner
    config = planner.learner.config
    assert (config.region_budget, config.coarsening, config.exact_budget) == (0, 3, 50_000)
    assert learner.config.region_budget == FmlConfig().region_budget > 0
    np.testing.assert_array_equal(planner.learner.velocity_map, learner.velocity_map)
