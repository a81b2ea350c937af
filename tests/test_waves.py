import numpy as np
import pytest

from fml_drake.waves import distance_from, travel_time


def _radius(shape, seed):
    grids = np.meshgrid(*[np.arange(n, dtype=float) for n in shape], indexing="ij")
    return np.sqrt(sum((g - s) ** 2 for g, s in zip(grids, seed)))


@pytest.mark.parametrize("shape", [(61, 47), (31, 29, 33)])
def test_exact_distance_transform_is_euclidean(shape):
    cells = np.zeros(shape, dtype=bool)
    centre = tuple(n // 2 for n in shape)
    cells[centre] = True
    expected = _radius(shape, centre) * 0.1
    np.testing.assert_allclose(distance_from(cells, 0.1), expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(distance_from(cells, 0.1, method="scipy"), expected, rtol=1e-12)


@pytest.mark.parametrize("order, tolerance", [(1, 1.4), (2, 0.4)])
def test_fast_marching_distance_from_a_point_matches_the_norm(order, tolerance):
    # Fast marching errs by O(h log r) (first order) and less (second order);
    # tolerances are in cells over radii <= 57, measured 1.24 / 0.33 at 81x81.
    shape = (81, 81)
    cells = np.zeros(shape, dtype=bool)
    cells[40, 40] = True
    expected = _radius(shape, (40, 40))
    error = np.abs(distance_from(cells, 1.0, method="fmm", order=order) - expected)
    assert error.max() < tolerance


@pytest.mark.parametrize("method, order", [("fmm", 1), ("skfmm", 1), ("skfmm", 2)])
@pytest.mark.parametrize("ndim", [2, 3])
def test_travel_time_from_a_sub_cell_point_matches_the_norm(method, order, ndim):
    # max abs error in cells at radii <= 35; the first-order schemes err like
    # h log(r/h) along the diagonals. Measured: 2-D 1.04 / 0.99 / 0.27, 3-D 1.80 / 1.83 / 0.55.
    tolerance = {(2, 1): 1.2, (2, 2): 0.35, (3, 1): 2.0, (3, 2): 0.65}[(ndim, order)]
    shape = (41,) * ndim
    seed = np.array([20.3, 19.6, 20.45][:ndim])
    expected = _radius(shape, seed)
    time = travel_time(np.ones(shape), 1.0, seed, method=method, order=order)
    assert np.abs(time - expected).max() < tolerance
    if method == "fmm":
        # the 2^d cells around the seed start from their exact distance
        block = tuple(slice(int(np.floor(s)), int(np.floor(s)) + 2) for s in seed)
        np.testing.assert_allclose(time[block], expected[block], rtol=1e-12)


def test_compiled_solver_matches_scikit_fmm_first_order_on_a_rough_speed_map():
    rng = np.random.default_rng(3)
    speed = rng.uniform(0.2, 1.0, size=(60, 50))
    seed = np.array([30.0, 25.0])
    ours = travel_time(speed, 0.5, seed, method="fmm")
    reference = travel_time(speed, 0.5, seed, method="skfmm", order=1)
    # The two first-order schemes share the upwind update and differ in how the
    # seed is initialised (a cell block here, a small sphere there); beyond ten
    # cells from the seed they agree to a measured median 0.6 %, max 3.6 %.
    grids = np.meshgrid(np.arange(60), np.arange(50), indexing="ij")
    far = np.hypot(grids[0] - 30, grids[1] - 25) > 10
    relative = np.abs(ours - reference)[far] / reference[far]
    assert np.median(relative) < 0.015
    assert relative.max() < 0.06


def test_blocked_cells_are_never_reached():
    speed = np.ones((30, 30))
    speed[:, 15] = 0.0  # a wall across the grid
    time = travel_time(speed, 1.0, [5.0, 5.0])
    assert np.isinf(time[:, 15:]).all()
    assert np.isfinite(time[:, :15]).all()


def test_a_walled_in_seed_reaches_nothing_outside_its_cell():
    speed = np.ones((7, 7))
    speed[2, 3] = speed[4, 3] = speed[3, 2] = speed[3, 4] = 0.0  # diagonals stay free
    time = travel_time(speed, 1.0, [3.0, 3.0])
    reached = np.isfinite(time)
    assert reached.sum() == 1 and reached[3, 3]
