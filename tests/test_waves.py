import numpy as np
import pytest

from fml_drake.waves import ArrivalTimeSolver, distance_from, travel_time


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


def test_an_early_stopped_march_equals_the_full_march_where_known():
    rng = np.random.default_rng(11)
    speed = rng.uniform(0.1, 1.0, size=(25, 22, 20))
    seed = np.array([12.2, 10.7, 9.9])
    full = ArrivalTimeSolver(speed, 0.02, seed)
    full.march()
    dut = ArrivalTimeSolver(speed, 0.02, seed)
    assert dut.march(until_cells=np.array([[2, 3, 4]]))
    assert dut.known.sum() < speed.size
    known = dut.known
    np.testing.assert_array_equal(dut.arrival_time[known], full.arrival_time[known])
    # resuming for a second target continues the same march
    assert dut.march(until_cells=np.array([[24, 21, 19]]))
    known = dut.known
    np.testing.assert_array_equal(dut.arrival_time[known], full.arrival_time[known])


def test_seed_block_cells_hidden_from_the_seed_by_an_obstacle_are_marched_not_seeded():
    speed = np.ones((8, 8))
    speed[5, 4] = 0.0
    seed = np.array([5.0, 4.55])  # the block is cells 5..6 x 4..5; (5, 4) is blocked
    dut = ArrivalTimeSolver(speed, 1.0, seed)
    # (6, 4) sees the seed only through the blocked cell's corner region: not seeded
    assert dut.seeded[5, 5] and dut.seeded[6, 5] and not dut.seeded[5, 4]
    assert not dut.seeded[6, 4]
    dut.march()
    straight = np.hypot(6 - 5.0, 4 - 4.55)
    assert dut.arrival_time[6, 4] > straight + 0.1  # it goes round, through (6, 5)


def test_a_walled_in_seed_reaches_nothing_outside_its_cell():
    speed = np.ones((7, 7))
    speed[2, 3] = speed[4, 3] = speed[3, 2] = speed[3, 4] = 0.0  # diagonals stay free
    time = travel_time(speed, 1.0, [3.0, 3.0])
    reached = np.isfinite(time)
    assert reached.sum() == 1 and reached[3, 3]


def test_final_values_read_on_demand_equal_a_full_march_whatever_ran_before():
    rng = np.random.default_rng(21)
    speed = rng.uniform(0.05, 1.0, size=(30, 26))
    speed[rng.random(speed.shape) < 0.15] = 0.0
    seed = np.array([15.3, 12.8])
    speed[15:17, 12:14] = 0.7
    full = ArrivalTimeSolver(speed, 0.1, seed)
    full.march()
    cells = np.argwhere(np.ones(speed.shape, bool))[rng.choice(speed.size, 60, replace=False)]
    for earlier in ([], [[1, 1]], [[1, 1], [29, 25]], [[20, 3], [15, 13]]):
        dut = ArrivalTimeSolver(speed, 0.1, seed)
        for cell in earlier:  # earlier queries pushed the wave this far
            dut.march(until_cells=np.array([cell]))
        np.testing.assert_array_equal(dut.final_time(cells), full.arrival_time[tuple(cells.T)])


def test_huge_arrival_times_keep_every_cell_above_the_neighbour_it_came_from():
    # speed 1e-9 outside a fast corridor: T reaches ~1e10 cell steps, where the classic
    # quadratic lost the step to cancellation
    speed = np.full((20, 20), 1e-9)
    speed[3:17, 10] = 1.0
    speed[16, 3:17] = 1.0
    dut = ArrivalTimeSolver(speed, 1.0, [3.2, 10.1])
    dut.march()
    time = dut.arrival_time
    padded = np.pad(time, 1, constant_values=np.inf)
    lowest_neighbour = np.minimum.reduce([padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]])
    marched = ~dut.seeded
    assert np.all(time[marched] > lowest_neighbour[marched])
    # and where T is small the classic form is used, bit for bit as before
    small = ArrivalTimeSolver(np.ones((12, 12)), 1.0, [5.5, 5.5])
    small.march()
    reference = travel_time(np.ones((12, 12)), 1.0, [5.5, 5.5])
    np.testing.assert_array_equal(small.arrival_time, reference)
