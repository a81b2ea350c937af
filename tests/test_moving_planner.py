"""The planner without a safe plan: it holds the arm, tries again when the perceived map changes,
resumes when a plan passes, ends ``blocked`` after its wait; with repair, the same paths."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from _systems_support import HAND_DRAWN, densify
from fml_drake import FastMarchingLearner
from fml_drake.systems.check.whole_arm import CheckCode, CheckStatus
from fml_drake.systems.perception.occupancy import PerceivedMap
from fml_drake.systems.planner import system as mut
from fml_drake.systems.scenario.scene import workspace_grid
from fml_drake.systems.values import NO_VERDICT

START, GOAL = np.array([0.25, 0.94, 1.07]), np.array([0.24, 1.30, 0.90])


@pytest.fixture(scope="module")
def learner():
    learner = FastMarchingLearner(workspace_grid(0.02), sat=0.25, aoi=3, kappa_threshold=0.6, auto_learning=False)
    return learner.learn([densify(d) for d in HAND_DRAWN])


def _mask(grid, blocks):
    mask = np.zeros(grid.shape, dtype=bool)
    for block in blocks:
        mask[block] = True
    return mask


class Bench:
    """An FmlPlanner whose check verdicts and perceived map the test sets by hand."""

    def __init__(self, learner, **options):
        builder = DiagramBuilder()
        self.dut = builder.AddSystem(mut.FmlPlanner(learner=learner, initial_pose=RigidTransform(START), max_speed=0.1,
                                                    max_acceleration=0.3, perceives=True, **options))
        for port, value in (("goal_position", GOAL), ("tool_position", START)):
            source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
            builder.Connect(source.get_output_port(), self.dut.GetInputPort(port))
        self.simulator = Simulator(builder.Build())
        self.grid = learner.grid
        self.map = PerceivedMap(mask=np.zeros(self.grid.shape, dtype=bool), time=0.0,
                                seen=np.zeros(self.grid.shape, dtype=bool))
        self.see([(slice(60, 62), slice(10, 12), slice(10, 12))], 0.0)  # a block far from the moves
        self.verdict(None)
        self.simulator.Initialize()

    @property
    def context(self):
        return self.dut.GetMyMutableContextFromRoot(self.simulator.get_mutable_context())

    def see(self, blocks, time):
        """The perceived map now holds exactly ``blocks`` (index slices): what is new is added, what
        is gone forgotten, as a forgetting perception does (its version grows)."""
        now = _mask(self.grid, blocks)
        self.map = self.map.followed_by(PerceivedMap(mask=now, time=time))
        self.map = self.map.forgetting(self.map.seen & ~now)
        self.dut.GetInputPort("perceived_occupancy").FixValue(self.context, AbstractValue.Make(self.map))

    def verdict(self, code, plan_id=0):
        value = NO_VERDICT if code is None else CheckStatus(plan_id=plan_id, code=code, text=f"{code.value} (by hand)",
                                                            time=self.context.get_time(), stage=1)
        self.dut.GetInputPort("check_status").FixValue(self.context, AbstractValue.Make(value))

    def state(self):
        return self.dut.state(self.context)


POLICY = mut.ReplanPolicy(blocked_wait=1.0, blocked_retry_period=0.2)
BLOCK = (slice(60, 62), slice(10, 12), slice(10, 12))
OTHER = (slice(60, 62), slice(14, 16), slice(10, 12))


def test_without_a_wait_a_colliding_goal_configuration_ends_the_run_at_once(learner):
    bench = Bench(learner)
    bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=0)
    bench.simulator.AdvanceTo(0.02)
    s = bench.state()
    assert s.phase is mut.PlannerPhase.FAILED and s.status is mut.MotionStatus.GOAL_CONFIGURATION_COLLIDES


def test_the_arm_holds_tries_again_on_a_map_change_and_resumes_when_a_plan_passes(learner):
    bench = Bench(learner, policy=POLICY)
    assert bench.state().phase is mut.PlannerPhase.CHECKING
    bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=0)
    bench.simulator.AdvanceTo(0.02)
    s = bench.state()
    assert s.phase is mut.PlannerPhase.BLOCKED and s.status is None and s.blocked_since <= 0.01
    held = bench.dut.GetOutputPort("X_WE_desired").Eval(bench.context).translation()
    np.testing.assert_array_equal(held, START)  # the arm holds still
    bench.simulator.AdvanceTo(0.5)
    assert len(bench.state().plans) == 1  # the map has not changed: no new try
    bench.see([BLOCK, OTHER], 0.5)  # a new growth: the version changes
    bench.simulator.AdvanceTo(0.52)
    s = bench.state()
    assert s.phase is mut.PlannerPhase.CHECKING and len(s.plans) == 2
    assert s.plans[-1].reason is mut.ReplanReason.MAP_CHANGED and s.replans[-1].reason is mut.ReplanReason.MAP_CHANGED
    bench.verdict(CheckCode.FREE, plan_id=1)
    bench.simulator.AdvanceTo(0.54)
    s = bench.state()
    assert s.phase is mut.PlannerPhase.MOVING and s.plans[-1].released_at is not None and s.blocked_since is None


def test_tries_come_at_most_once_per_retry_period_and_the_wait_ends_blocked(learner):
    bench = Bench(learner, policy=POLICY)
    bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=0)
    bench.simulator.AdvanceTo(0.02)
    tries = []
    for k in range(1, 8):  # the map changes every 0.1 s (the block moves), the verdicts keep refusing
        bench.see([BLOCK, (slice(60, 62), slice(14 + 2 * k, 16 + 2 * k), slice(10, 12))], 0.1 * k)
        bench.simulator.AdvanceTo(0.1 * k + 0.02)
        s = bench.state()
        if s.phase is mut.PlannerPhase.CHECKING:
            tries.append(round(bench.context.get_time(), 2))
            bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=s.motion.id)
            bench.simulator.AdvanceTo(0.1 * k + 0.04)
    assert len(tries) >= 2 and np.all(np.diff(tries) >= POLICY.blocked_retry_period - 1e-9)
    bench.simulator.AdvanceTo(1.2)
    s = bench.state()
    assert s.phase is mut.PlannerPhase.FAILED and s.status is mut.MotionStatus.BLOCKED
    assert s.status_text.startswith("no safe plan for 1.") and "goal_configuration_collides (by hand)" in s.status_text


def test_the_kept_learners_repaired_plans_are_the_copies_plans(learner):
    """repairs=True plans on one kept learner per goal with the cells as dynamic obstacles; the
    paths equal those of a copy of the learner with the cells added, bit for bit."""
    paths = {}
    for repairs in (False, True):
        bench = Bench(learner, policy=POLICY, repairs=repairs)
        bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=0)
        bench.simulator.AdvanceTo(0.02)
        # a block across the hand-drawn moves, then moved
        for k, block in enumerate([(slice(12, 15), slice(55, 58), slice(50, 54)),
                                   (slice(12, 15), slice(58, 61), slice(50, 54))], start=1):
            bench.see([BLOCK, block], 0.3 * k)
            bench.simulator.AdvanceTo(0.3 * k + 0.02)
            s = bench.state()
            assert s.phase is mut.PlannerPhase.CHECKING
            bench.verdict(CheckCode.GOAL_CONFIGURATION_COLLIDES, plan_id=s.motion.id)
            bench.simulator.AdvanceTo(0.3 * k + 0.04)
        paths[repairs] = [m.waypoints for m in bench.state().plans]
    assert len(paths[True]) == len(paths[False]) == 3
    for a, b in zip(paths[False], paths[True]):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(paths[True][1], paths[True][2])  # the block moved, the path with it
