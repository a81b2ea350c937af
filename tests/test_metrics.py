"""Metrics on synthetic cases with known answers."""

import numpy as np
import pytest

from fml_drake import metrics as mut


def _line(n, y=0.0, length=10.0):
    x = np.linspace(0.0, length, n)
    return np.column_stack([x, np.full(n, y)])


# -- SEA -------------------------------------------------------------------------------------
def test_sea_of_parallel_lines_is_gap_times_length():
    demo = _line(101)
    # The reproduction has another sample count; SEA resamples it to 101 points.
    reproduction = _line(37, y=2.5)
    assert mut.sea(demo, reproduction) == pytest.approx(2.5 * 10.0, rel=1e-12)


def test_sea_of_demonstration_against_itself_is_zero():
    t = np.linspace(0, 2 * np.pi, 500)
    demo = np.column_stack([np.cos(t) * (1 + t), np.sin(3 * t)])
    assert mut.sea(demo, demo) == pytest.approx(0.0, abs=1e-9)


def test_sea_recorded_pairs_the_recorded_samples():
    # On a curve sampled unevenly (slow start, fast end) the recorded pairing
    # leaves area between a demonstration and itself; the even pairing does not.
    u = np.linspace(0.0, 1.0, 400) ** 3
    demo = np.column_stack([np.cos(np.pi * u), np.sin(np.pi * u)])
    assert mut.sea(demo, demo) == pytest.approx(0.0, abs=1e-9)
    assert mut.sea_recorded(demo, demo) > 0.05
    # Straight parallel lines: trapezoids add up to gap x length whatever the sampling.
    x = np.linspace(0.0, 1.0, 80) ** 2 * 10.0
    uneven = np.column_stack([x, np.zeros_like(x)])
    assert mut.sea_recorded(uneven, _line(33, y=2.0)) == pytest.approx(20.0)


def test_sea_is_symmetric_about_which_side_the_error_is():
    demo = _line(50)
    assert mut.sea(demo, _line(50, y=1.0)) == pytest.approx(mut.sea(demo, _line(50, y=-1.0)))


def test_crossed_quadrilateral_counts_both_lobes():
    # demo (0,0)->(2,0), reproduction (0,1)->(2,-1): they cross at (1,0), two triangles of area 1/2.
    demo = np.array([[0.0, 0.0], [2.0, 0.0]])
    reproduction = np.array([[0.0, 1.0], [2.0, -1.0]])
    assert mut.swept_error_area(demo, reproduction) == pytest.approx(1.0)
    # the shoelace formula alone would give 0 here
    a, b, c, d = demo[:1], demo[1:], reproduction[1:], reproduction[:1]
    def cross(p, q):
        return p[0] * q[1] - p[1] * q[0]

    shoelace = 0.5 * abs(cross(a[0], b[0]) + cross(b[0], c[0]) + cross(c[0], d[0]) + cross(d[0], a[0]))
    assert shoelace == pytest.approx(0.0)


def test_quadrilateral_crossed_at_its_rungs():
    # a -> b -> c -> d with edges b-c and d-a crossing: a=(0,0) b=(2,0) c=(0,1) d=(2,1)
    area = mut.quadrilateral_areas(*(np.array([p], dtype=float) for p in ((0, 0), (2, 0), (0, 1), (2, 1))))
    # crossing point (1, 0.5): triangles (a, b, X) and (X, c, d), each of area 1/2
    assert area[0] == pytest.approx(1.0)


def test_simple_nonconvex_quadrilateral_uses_shoelace():
    # dart: (0,0), (4,0), (1,1), (0,4): area = 0.5*|4*1 + 4*4 ... | computed by hand = 4
    area = mut.quadrilateral_areas(*(np.array([p], dtype=float) for p in ((0, 0), (4, 0), (1, 1), (0, 4))))
    assert area[0] == pytest.approx(4.0)


def test_sea_rejects_mismatched_pairs():
    with pytest.raises(ValueError, match="one shape"):
        mut.swept_error_area(_line(5), _line(6))
    with pytest.raises(ValueError, match="NaN"):
        mut.sea(_line(5), np.array([[0.0, np.nan], [1.0, 1.0]]))


def test_resample_evenly_is_even_in_arc_length_and_keeps_ends():
    polyline = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 4.0]])  # length 7, one repeated vertex
    points = mut.resample_evenly(polyline, 8)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    np.testing.assert_allclose(steps, 1.0, atol=1e-12)
    np.testing.assert_array_equal(points[0], polyline[0])
    np.testing.assert_array_equal(points[-1], polyline[-1])


# -- velocities ------------------------------------------------------------------------------
def _timed_line(n, speed, duration, offset=0.0):
    t = np.linspace(0.0, duration, n)
    return mut.TimedPath(t, np.column_stack([speed * t, np.full(n, offset)]))


def test_vrmse_of_identical_and_of_shifted_copies_is_zero():
    demo = _timed_line(200, 3.0, 2.0)
    assert mut.vrmse_time_aligned(demo, demo) == pytest.approx(0.0, abs=1e-12)
    assert mut.vrmse_time_aligned(demo, _timed_line(57, 3.0, 2.0, offset=5.0)) == pytest.approx(0.0, abs=1e-9)


def test_vrmse_of_twice_the_speed_is_the_speed_difference():
    assert mut.vrmse_time_aligned(_timed_line(101, 1.0, 1.0), _timed_line(101, 2.0, 1.0)) == pytest.approx(1.0)


def test_vrmse_counts_the_rest_after_the_shorter_trajectory_ends():
    # demo moves at 1 for 1 s then rests; the reproduction moves at 0.5 for 2 s: 0.5 apart all along.
    assert mut.vrmse_time_aligned(_timed_line(101, 1.0, 1.0), _timed_line(201, 0.5, 2.0)) == pytest.approx(0.5)


def test_field_vrmse_is_zero_for_the_exact_field_and_the_speed_gap_otherwise():
    demo = _timed_line(100, 2.0, 1.0)
    exact = np.tile([2.0, 0.0], (100, 1))
    assert mut.vrmse_field(demo, exact) == pytest.approx(0.0, abs=1e-9)
    assert mut.vrmse_field(demo, exact + [0.0, 3.0]) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="shape"):
        mut.vrmse_field(demo, exact[:10])


def test_timed_path_rejects_time_going_backwards():
    with pytest.raises(ValueError, match="non-decreasing"):
        mut.TimedPath([0.0, 1.0, 0.5], np.zeros((3, 2)))


# -- alignment distances ---------------------------------------------------------------------
def test_dtw_and_frechet_of_parallel_lines():
    a, b = _line(40), _line(40, y=1.5)
    assert mut.dtw_distance(a, b) == pytest.approx(40 * 1.5)
    assert mut.frechet_distance(a, b) == pytest.approx(1.5)
    assert mut.dtw_distance(a, a) == 0.0
    assert mut.frechet_distance(a, a) == 0.0


def test_dtw_and_frechet_match_similaritymeasures():
    similaritymeasures = pytest.importorskip("similaritymeasures")
    rng = np.random.default_rng(7)
    for n, m in ((5, 9), (23, 17), (1, 4)):
        a, b = rng.random((n, 2)), rng.random((m, 2))
        assert mut.dtw_distance(a, b) == pytest.approx(similaritymeasures.dtw(a, b)[0], rel=1e-12)
        assert mut.frechet_distance(a, b) == pytest.approx(similaritymeasures.frechet_dist(a, b), rel=1e-12)


def test_alignment_distances_need_one_dimension():
    with pytest.raises(ValueError, match="2-D but"):
        mut.dtw_distance(np.zeros((3, 2)), np.zeros((3, 3)))


# -- simple ones and the row -------------------------------------------------------------------
def test_path_length_and_final_distance():
    polyline = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    assert mut.path_length(polyline) == pytest.approx(6.0)
    assert mut.final_distance(polyline, [0.0, 5.0]) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="coordinates"):
        mut.final_distance(polyline, [0.0, 0.0, 0.0])


def test_reproduction_metrics_row():
    demo = _timed_line(101, 1.0, 10.0)
    reproduction = _timed_line(60, 1.0, 10.0, offset=1.0)
    row = mut.reproduction_metrics(demo, reproduction, goal=[10.0, 0.0], kappa=0.7)
    assert tuple(row) == mut.METRIC_NAMES
    assert row["sea"] == pytest.approx(10.0)
    assert row["sea_recorded"] == pytest.approx(10.0)
    assert row["vrmse"] == pytest.approx(0.0, abs=1e-9)
    assert np.isnan(row["vrmse_field"])
    assert row["dtw"] == pytest.approx(101.0)
    assert row["frechet"] == pytest.approx(1.0)
    assert row["final_distance"] == pytest.approx(1.0)
    assert row["path_length"] == pytest.approx(10.0)
    assert row["duration"] == pytest.approx(10.0)
    assert row["kappa"] == 0.7
