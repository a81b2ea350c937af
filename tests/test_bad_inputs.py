"""Every public entry point refuses bad input with the right exception, a message that
names the problem, and no change to the learner."""

import numpy as np
import pytest

from fml_drake import FastMarchingLearner, Grid, metrics
from fml_drake.metrics import TimedPath
from planning_properties import learner_state, same_state

GRID = Grid((0.0, 0.0), (1.0, 1.0), 0.05)
DEMO = np.array([[0.1, 0.2], [0.5, 0.3], [0.9, 0.2]])


def _learner(**options):
    obstacles = np.zeros(GRID.shape, dtype=bool)
    obstacles[9:11, 9:11] = True
    dut = FastMarchingLearner(GRID, obstacles=obstacles, **{"sat": 0.1, "aoi": 2, **options})
    dut.learn([DEMO], times=[np.linspace(0.0, 2.0, 3)])
    return dut


# -- the constructor and the configuration -----------------------------------------------
@pytest.mark.parametrize(
    "options, error, match",
    [
        (dict(sat="0.1"), TypeError, "sat must be a real number, got str"),
        (dict(sat=0.0), ValueError, r"sat must lie in \[1e-09, 1\)"),
        (dict(sat=1e-12), ValueError, r"sat must lie in \[1e-09, 1\)"),
        (dict(sat=1.0), ValueError, r"sat must lie in \[1e-09, 1\)"),
        (dict(sat=np.nan), ValueError, "sat must be finite"),
        (dict(aoi=1e19), ValueError, r"aoi must lie in \[0, 1e\+06\] cells"),
        (dict(aoi=-1), ValueError, "aoi must lie in"),
        (dict(obstacle_aoi=0.0), ValueError, "obstacle_aoi must lie in"),
        (dict(step=1e-12), ValueError, r"step must lie in \[0.01, 1\] cells"),
        (dict(step=2.0), ValueError, r"step must lie in \[0.01, 1\] cells"),
        (dict(anisotropy=1e300), ValueError, "anisotropy must be at most 30 with stencil_radius 1"),
        (dict(anisotropy=80, stencil_radius=2), ValueError, "anisotropy must be at most 75 with stencil_radius 2"),
        (dict(anisotropy=0.5), ValueError, "anisotropy must be a number >= 1"),
        (dict(stencil_radius=4), ValueError, "stencil_radius must be 1, 2 or 3"),
        (dict(stencil_radius=2.5), ValueError, "stencil_radius must be a whole number"),
        (dict(stencil_radius="2"), TypeError, "stencil_radius must be a whole number"),
        (dict(tangent_neighbours=0), ValueError, r"tangent_neighbours must lie in \[1, 256\]"),
        (dict(tangent_neighbours=10**9), ValueError, r"tangent_neighbours must lie in \[1, 256\]"),
        (dict(depth_scale="deep"), ValueError, "depth_scale must be 'tube' or 'max'"),
        (dict(exact_budget=-1), ValueError, r"exact_budget must lie in \[0, 1e\+08\] cells"),
        (dict(exact_budget=10**12), ValueError, r"exact_budget must lie in \[0, 1e\+08\] cells"),
        (dict(exact_budget=2.5), ValueError, "exact_budget must be a whole number"),
        (dict(coarsening=0), ValueError, r"coarsening must lie in \[1, 64\] cells"),
        (dict(coarsening="4"), TypeError, "coarsening must be a whole number"),
        (dict(auto_learning="no"), TypeError, "auto_learning must be True or False"),
        (dict(kappa_threshold=np.inf), ValueError, "kappa_threshold must be finite"),
        (dict(sats=0.1), TypeError, "unknown learner option.*'sats'"),
        (dict(obstacles=np.zeros((3, 3), bool)), ValueError, "grid's shape"),
        (dict(obstacles="walls"), TypeError, "must be a bool array"),
    ],
)
def test_the_constructor_refuses_what_it_cannot_serve(options, error, match):
    with pytest.raises(error, match=match):
        FastMarchingLearner(GRID, **options)


def test_the_3d_stencil_and_the_configuration_object_are_checked_at_construction():
    from fml_drake import FmlConfig

    grid = Grid((0, 0, 0), (1, 1, 1), 0.1)
    with pytest.raises(ValueError, match="in 3-D the stencil is the 26 neighbours"):
        FastMarchingLearner(grid, anisotropy=4, stencil_radius=2)
    with pytest.raises(TypeError, match="config must be an FmlConfig"):
        FastMarchingLearner(grid, 0.25)
    with pytest.raises(TypeError, match="grid must be a fml_drake.Grid"):
        FastMarchingLearner((0, 1), sat=0.2)
    config = FmlConfig(sat=0.2, aoi=3)
    assert FastMarchingLearner(grid, config, aoi=4).config == FmlConfig(sat=0.2, aoi=4)
    with pytest.raises(ValueError, match="sat must lie in"):
        config.replace(sat=2.0)


@pytest.mark.parametrize(
    "lower, upper, resolution, error, match",
    [
        ((0, 0), (1, 1), 1e-300, ValueError, "would have inf cells; at most 100,000,000"),
        ((0, 0), (1, 1), 1e-9, ValueError, "would have 1e\\+18 cells; at most 100,000,000"),
        ((0, 0), (1, 1), "fine", ValueError, "resolution must be a positive number"),
        ((0, 0), (1, 1), -0.1, ValueError, "resolution must be a positive number"),
        (("a", 0), (1, 1), 0.1, ValueError, "grid bounds must be vectors of numbers"),
        ((0, 0), (1, np.inf), 0.1, ValueError, "NaN or infinite"),
    ],
)
def test_a_grid_is_refused_when_it_cannot_be_built(lower, upper, resolution, error, match):
    with pytest.raises(error, match=match):
        Grid(lower, upper, resolution)


# -- the learner's calls ----------------------------------------------------------------------
INSIDE_OBSTACLE = [0.5, 0.5]


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda d: d.learn([]), ValueError, "learn needs at least one demonstration"),
        (lambda d: d.learn(5), TypeError, "demonstrations must be a sequence"),
        (lambda d: d.learn([np.array([[0.2, 0.2], [0.2, 0.2], [0.2, 0.2]])]), ValueError, "demonstration 0 does not move"),
        (lambda d: d.learn([[["a", "b"], ["c", "d"]]]), ValueError, "demonstration 0 must be an array of numbers"),
        (lambda d: d.learn([np.array([[0.1, np.nan], [0.2, 0.2]])]), ValueError, "NaN"),
        (lambda d: d.learn([np.array([[0.1, 0.1], [1.2, 0.2]])]), ValueError, "outside the grid"),
        (lambda d: d.learn([np.zeros((0, 2))]), ValueError, "empty"),
        (lambda d: d.learn([np.array([[0.1, 0.1]])]), ValueError, "single point"),
        (lambda d: d.learn([DEMO], times=[["a", "b", "c"]]), ValueError, "times 0 must be an array of numbers"),
        (lambda d: d.learn([DEMO], times=[np.linspace(0, 1, 5)]), ValueError, "times 0 has 5 values for 3 points"),
        (lambda d: d.learn([DEMO], times=[np.array([0.0, 2.0, 1.0])]), ValueError, "non-decreasing"),
        (lambda d: d.add_path(np.array([[0.3, 0.3], [0.3, 0.3]])), ValueError, "path 0 does not move"),
        (lambda d: d.add_path(DEMO, auto_learned="yes"), TypeError, "auto_learned must be True or False"),
        (lambda d: d.add_obstacles("box"), TypeError, "obstacle mask must be a bool array"),
        (lambda d: d.add_obstacles(np.full(GRID.shape, 0.5)), ValueError, "obstacle mask must be boolean"),
        (lambda d: d.add_obstacles(np.zeros((4, 4), bool)), ValueError, "grid's shape"),
        (lambda d: d.plan("ab"), ValueError, "start must be a point of 2 real numbers"),
        (lambda d: d.plan([object(), 0.1]), ValueError, "start must be a point of 2 real numbers"),
        (lambda d: d.plan([0.1, 0.1], auto_learn="no"), TypeError, "auto_learn must be True or False"),
        (lambda d: d.plan(INSIDE_OBSTACLE), ValueError, "start .* inside an obstacle"),
        (lambda d: d.plan([0.1, 0.1], goal=[1.5, 0.5]), ValueError, "goal row 0 .* outside the grid"),
        (lambda d: d.kappa(np.zeros((0, 2))), ValueError, "path is empty"),
        (lambda d: d.kappa([]), ValueError, "path is empty"),
        (lambda d: d.trajectory(DEMO, "fast"), TypeError, "max_speed must be a positive number"),
        (lambda d: d.trajectory(DEMO, -1.0), ValueError, "max_speed must be positive"),
        (lambda d: d.trajectory(DEMO, 1.0, follow="x"), ValueError, "follow must be"),
        (lambda d: d.arrival_time_field(INSIDE_OBSTACLE), ValueError, "goal .* inside an obstacle"),
        (lambda d: setattr(d, "auto_learning", "yes"), TypeError, "auto_learning must be True or False"),
        (lambda d: setattr(d, "kappa_threshold", np.nan), ValueError, "kappa_threshold must be finite"),
        (lambda d: d.save(3), TypeError, "file must be a path"),
        (lambda d: d.save("/nonexistent-directory/e.npz"), FileNotFoundError, "the directory /nonexistent-directory does not exist"),
    ],
)
def test_a_refused_call_names_the_problem_and_changes_nothing(call, error, match):
    dut = _learner()
    before = learner_state(dut)
    with pytest.raises(error, match=match) as raised:
        call(dut)
    assert same_state(before, learner_state(dut))
    # numbers read as plain numbers, never as numpy reprs such as np.int64(35)
    assert "np." not in str(raised.value) and "float64" not in str(raised.value), str(raised.value)


def test_an_obstacle_cell_in_a_message_is_a_list_of_plain_ints():
    with pytest.raises(ValueError, match=r"lies inside an obstacle \(cell \[10, 10\]\)"):
        _learner().plan(INSIDE_OBSTACLE)


def test_a_failed_auto_learning_update_leaves_the_experience_as_it_was(monkeypatch):
    import fml_drake.speed_map as speed_map

    dut = _learner(kappa_threshold=1.01)  # every path is auto-learned
    before = learner_state(dut)
    real = speed_map._capped_distance

    def out_of_memory(*args, **kwargs):
        raise MemoryError("no room for the tube update")

    monkeypatch.setattr(speed_map, "_capped_distance", out_of_memory)
    result = dut.plan([0.1, 0.9], goal=[0.9, 0.2])
    with pytest.raises(MemoryError):
        dut.auto_learn(result)
    assert same_state(before, learner_state(dut))
    monkeypatch.setattr(speed_map, "_capped_distance", real)
    assert dut.auto_learn(dut.plan([0.1, 0.9], goal=[0.9, 0.2])).auto_learned  # and the learner still works


def test_extreme_but_valid_parameters_plan_with_bounded_work():
    # sat 1e-9 made the descent pre-allocate terabytes; aoi at its largest overflowed
    # inside the auto-learning update
    for options in (dict(sat=1e-9), dict(aoi=1e6), dict(sat=1e-9, anisotropy=30.0)):
        dut = _learner(kappa_threshold=1.01, **options)
        result = dut.auto_learn(dut.plan([0.1, 0.9], goal=[0.9, 0.2]))
        np.testing.assert_array_equal(result.path[-1], [0.9, 0.2])
        assert result.auto_learned and len(dut.experience) == 2


def test_planning_from_the_goal_returns_the_goal_and_learns_nothing():
    dut = _learner(kappa_threshold=1.01)
    result = dut.auto_learn(dut.plan([0.2, 0.8], goal=[0.2, 0.8]))
    np.testing.assert_array_equal(result.path, [[0.2, 0.8], [0.2, 0.8]])
    assert not result.auto_learned and len(dut.experience) == 1


# -- metrics ---------------------------------------------------------------------------------
_T = np.linspace(0.0, 1.0, 40)
_DEMO = np.stack([_T, np.sin(3 * _T)], axis=1)
_REPRO = _DEMO + np.stack([np.zeros_like(_T), 0.1 * _T], axis=1)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: metrics.quadrilateral_areas(*[np.zeros((3, 1))] * 4), r"four \(k, 2\) arrays"),
        (lambda: metrics.quadrilateral_areas(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2))),
         r"four \(k, 2\) arrays of one shape"),
        (lambda: metrics.vrmse_field(TimedPath([0.0], [[0.0, 0.0]]), np.zeros((1, 2))), "at least two samples"),
        (lambda: metrics.vrmse_time_aligned(TimedPath(_T, _DEMO), TimedPath([0.0, 1e12], _DEMO[:2])),
         "at most 10,000,000 are allowed"),
        (lambda: metrics.resample_evenly(_DEMO, 5.5e16), r"n_points must lie in \[2, 10,000,000\]"),
        (lambda: metrics.resample_evenly(_DEMO, 5.5), "n_points must be a whole number"),
        (lambda: metrics.sea(_DEMO * 1e200, _REPRO * 1e200), "too large for float64"),
    ],
)
def test_metrics_refuse_what_they_cannot_compute(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_metrics_of_huge_or_offset_coordinates_are_not_nan():
    area = metrics.sea(_DEMO, _REPRO)
    # 2**500 is exact to scale by: the area scales by its square
    np.testing.assert_allclose(metrics.sea(_DEMO * 2.0**500, _REPRO * 2.0**500), area * 2.0**1000, rtol=1e-12)
    assert metrics.sea(_DEMO * 1e150, _REPRO * 1e150) == pytest.approx(area * 1e300, rel=1e-9)
    assert np.isfinite(metrics.sea(_DEMO + 1e200, _REPRO + 1e200))
    assert metrics.dtw_distance(_DEMO * 1e200, _REPRO * 1e200) == pytest.approx(
        metrics.dtw_distance(_DEMO, _REPRO) * 1e200, rel=1e-9)
