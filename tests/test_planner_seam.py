"""The planner seam: ``plan`` is a query, auto-learning is the caller's step, the planner is chosen
by the configuration, and several threads on one learner get what one thread gets."""

import sys
import threading
import warnings

import numpy as np
import pytest

from fml_drake import FastMarchingLearner, FmlConfig, Grid
from fml_drake import config as config_module
from fml_drake import planners
from planning_properties import learner_state, same_state
from test_learning import _arc

GRID = Grid((0.0, 0.0), (1.0, 1.0), 0.01)


DEMOS = [_arc((0.1, 0.5), (0.9, 0.5), 0.3, n=120), _arc((0.1, 0.4), (0.9, 0.5), 0.2, n=120)]
# starts off the demonstrations (κ below 0.6: the rule takes their paths) and near them
STARTS = [np.array(p) for p in ([0.5, 0.08], [0.2, 0.9], [0.85, 0.15], [0.12, 0.45], [0.6, 0.95], [0.3, 0.2])]


def _learner(**options):
    return FastMarchingLearner(GRID, sat=0.1, aoi=5, **options).learn(DEMOS)


def test_plan_changes_nothing_and_auto_learn_applies_the_rule_once():
    dut = _learner()
    before = learner_state(dut)
    result = dut.plan(STARTS[0])
    assert result.kappa < dut.kappa_threshold and not result.auto_learned
    assert same_state(learner_state(dut), before)  # a query: same experience, same maps, bit for bit
    learned = dut.auto_learn(result)
    assert learned.auto_learned and len(dut.experience) == 3 and dut.experience.auto_learned[-1]
    np.testing.assert_array_equal(dut.experience.paths[-1], result.path)
    # the same result again: the path is known now (κ on today's map is high), nothing is added
    assert not dut.auto_learn(result).auto_learned and len(dut.experience) == 3


def test_auto_learn_follows_the_configuration():
    dut = _learner(auto_learning=False)
    assert not dut.auto_learn(dut.plan(STARTS[0])).auto_learned and len(dut.experience) == 2
    dut.auto_learning = True
    dut.kappa_threshold = 0.0  # nothing is slower than 0
    assert not dut.auto_learn(dut.plan(STARTS[0])).auto_learned
    with pytest.raises(TypeError, match="PlanResult"):
        dut.auto_learn(STARTS[0])
    with pytest.raises(ValueError, match="orientations must be"):
        _learner(kappa_threshold=1.01).auto_learn(dut.plan(STARTS[0]), orientations="held")


def test_plan_with_auto_learn_still_works_and_warns():
    dut, reference = _learner(), _learner()
    with pytest.warns(DeprecationWarning, match=r"plan\(\.\.\., auto_learn=\) is deprecated.*auto_learn"):
        result = dut.plan(STARTS[0], auto_learn=True)
    expected = reference.auto_learn(reference.plan(STARTS[0]))
    assert result.auto_learned and expected.auto_learned
    np.testing.assert_array_equal(result.path, expected.path)
    assert same_state(learner_state(dut), learner_state(reference))


def test_the_parameters_read_on_the_learner_warn_and_name_the_config():
    dut = _learner()
    with pytest.warns(DeprecationWarning, match=r"FastMarchingLearner\.aoi .*config\.aoi"):
        assert dut.aoi == 5.0
    with pytest.warns(DeprecationWarning, match=r"direction_aware_scheme\(\).*planner_for"):
        assert dut.direction_aware_scheme() is None
    with pytest.raises(AttributeError, match="no attribute 'sa'"):
        dut.sa  # noqa: B018


def test_the_configuration_names_the_planner():
    assert set(config_module.PLANNERS) - {"auto"} == set(planners.PLANNERS)
    assert FmlConfig().planner_for(2) == "bounded"
    assert FmlConfig(anisotropy=4).planner_for(2) == "semi-lagrangian"
    assert FmlConfig(anisotropy=4, aoi=2).planner_for(3) == "bounded"
    assert FmlConfig(anisotropy=4, aoi=1).planner_for(3) == "semi-lagrangian"
    with pytest.raises(ValueError, match="planner must be one of 'auto', 'bounded', 'semi-lagrangian'"):
        FmlConfig(planner="rrt")
    with pytest.raises(ValueError, match="bounded planner serves direction-aware FML in 3-D only"):
        FastMarchingLearner(GRID, anisotropy=4, planner="bounded")
    isotropic = _learner()
    isotropic.plan(STARTS[0])
    assert isinstance(isotropic._planner, planners.BoundedPlanner)
    aware = _learner(anisotropy=4)
    aware.plan(STARTS[0])
    assert isinstance(aware._planner, planners.SemiLagrangianPlanner)


def test_an_explicit_planner_gives_what_auto_chose():
    for options in ({}, {"anisotropy": 4}):
        auto, chosen = _learner(**options), _learner(**options, planner=FmlConfig(**options).planner_for(2))
        np.testing.assert_array_equal(auto.plan(STARTS[1]).path, chosen.plan(STARTS[1]).path)
    # and a semi-Lagrangian isotropic learner plans (a different solver, a close path)
    semi = _learner(planner="semi-lagrangian")
    bounded = _learner()
    a, b = semi.plan(STARTS[1]), bounded.plan(STARTS[1])
    assert abs(a.length - b.length) < 0.05 * b.length


def _plans_from_threads(dut, starts, threads: int, learn: bool):
    results = [None] * len(starts)
    barrier = threading.Barrier(threads)

    def work(k):
        barrier.wait()
        for i in range(k, len(starts), threads):
            result = dut.plan(starts[i])
            results[i] = dut.auto_learn(result) if learn else result

    workers = [threading.Thread(target=work, args=(k,)) for k in range(threads)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can: races show
    try:
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    finally:
        sys.setswitchinterval(interval)
    return results


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_two_threads_planning_get_what_one_thread_gets(anisotropy):
    rng = np.random.default_rng(7)
    starts = [*STARTS, *rng.uniform(0.05, 0.95, size=(6, 2))]
    shared = _learner(anisotropy=anisotropy)
    concurrent = _plans_from_threads(shared, starts, threads=2, learn=False)
    alone = _learner(anisotropy=anisotropy)
    for start, result in zip(starts, concurrent):
        expected = alone.plan(start)
        np.testing.assert_array_equal(result.path, expected.path)
        assert result.kappa == expected.kappa and result.arrival_time == expected.arrival_time
    assert same_state(learner_state(shared), learner_state(_learner(anisotropy=anisotropy)))


def test_threads_auto_learning_at_once_end_with_the_map_of_a_relearn():
    shared = _learner(kappa_threshold=0.6)
    # the plans first (queries), then their updates at once: the updates' computations overlap
    # starts side by side: their paths' updates overlap on the map
    planned = [shared.plan(np.array([0.4 + 0.03 * i, 0.06 + 0.01 * (i % 2)])) for i in range(6)]
    learned = [None] * len(planned)
    barrier = threading.Barrier(len(planned))

    def work(i):
        barrier.wait()
        learned[i] = shared.auto_learn(planned[i])

    workers = [threading.Thread(target=work, args=(i,)) for i in range(len(planned))]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    taken = [r for r in learned if r.auto_learned]
    assert taken and len(shared.experience) == 2 + len(taken)
    relearned = FastMarchingLearner(GRID, shared.config)
    relearned.learn(shared.experience.paths)
    np.testing.assert_array_equal(shared.velocity_map, relearned.velocity_map)
    np.testing.assert_array_equal(shared.tube, relearned.tube)
    # each path taken was slow on the map it joined and is known now
    for result in taken:
        assert shared.kappa(result.path) > result.kappa


def test_a_copy_and_a_pickle_plan_as_the_learner_does():
    import copy
    import pickle

    dut = _learner()
    dut.plan(STARTS[2])  # something cached
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for other in (copy.deepcopy(dut), pickle.loads(pickle.dumps(dut))):
            np.testing.assert_array_equal(other.plan(STARTS[3]).path, dut.plan(STARTS[3]).path)
            other.auto_learn(other.plan(STARTS[0]))
    assert len(dut.experience) == 2
