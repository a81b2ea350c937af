"""Tests of the bounded-cost planner (fml_drake.eikonal): exactness, guarantees, safety, completeness."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.ndimage import map_coordinates
from scipy.spatial.distance import directed_hausdorff

from fml_drake import eikonal as mut
from fml_drake.waves import ArrivalTimeSolver


def _random_speed(rng, shape, blocked_fraction):
    speed = rng.uniform(0.2, 1.0, shape)
    speed[rng.random(shape) < blocked_fraction] = 0.0
    return speed


def _clear_block(speed, point):
    """Free the 2^d cells round a point (the seed block the isotropic solver seeds without a check)."""
    base = np.clip(np.floor(point).astype(int), 0, np.asarray(speed.shape) - 2)
    for corner in np.ndindex(*(2,) * speed.ndim):
        cell = tuple(base + np.asarray(corner))
        speed[cell] = max(speed[cell], 0.5)


def _free_point(rng, speed):
    while True:
        point = rng.uniform(0, np.asarray(speed.shape) - 1)
        if speed[tuple(np.floor(point + 0.5).astype(int))] > 0:
            return point


def _connected(speed, a, b):
    labels, _ = ndimage.label(speed > 0)  # face connectivity, as the waves use
    la = labels[tuple(np.floor(a + 0.5).astype(int))]
    return la > 0 and la == labels[tuple(np.floor(b + 0.5).astype(int))]


def _path_enters_blocked(path, speed, samples_per_cell=64):
    """Independent check by dense sampling: does any point of the polyline lie in a blocked cell?"""
    for p, q in zip(path[:-1], path[1:]):
        n = int(np.ceil(np.linalg.norm(q - p) * samples_per_cell)) + 1
        points = p + np.linspace(0.0, 1.0, n + 1)[:, None] * (q - p)
        cells = np.clip(np.floor(points + 0.5).astype(int), 0, np.asarray(speed.shape) - 1)
        if np.any(speed[tuple(cells.T)] <= 0):
            return True
    return False


def _hausdorff(a, b):
    return max(directed_hausdorff(a, b)[0], directed_hausdorff(b, a)[0])


def _kappa(speed, path):
    return float(np.mean(map_coordinates(speed, path.T, order=1, mode="nearest")))


# -- the march ------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(50, 40), (18, 20, 16)])
@pytest.mark.parametrize("seed", range(4))
def test_plain_march_equals_the_isotropic_solver_bit_for_bit(shape, seed):
    rng = np.random.default_rng(seed)
    speed = _random_speed(rng, shape, 0.2)
    goal = rng.uniform(0, np.asarray(shape) - 1)
    _clear_block(speed, goal)
    reference = ArrivalTimeSolver(speed, 0.05, goal)
    reference.march()
    dut = mut.Wave(speed, 0.05, goal)
    assert dut.march() == ("empty", -np.inf)
    np.testing.assert_array_equal(dut.arrival_time, reference.arrival_time)


@pytest.mark.parametrize("shape", [(40, 40), (16, 16, 16)])
def test_a_budgeted_march_resumed_in_steps_gives_the_full_march_values(shape):
    rng = np.random.default_rng(3)
    speed = _random_speed(rng, shape, 0.1)
    goal = np.asarray(shape) / 3.0
    _clear_block(speed, goal)
    full = mut.Wave(speed, 1.0, goal)
    full.march()
    dut = mut.Wave(speed, 1.0, goal)
    for budget in (10, 100, 1000, None):
        reason, _ = dut.march(budget=budget)
        known = dut.known
        np.testing.assert_array_equal(dut.arrival_time[known], full.arrival_time[known])
        if budget is not None:
            assert reason == "budget" and dut.accepted == budget
    np.testing.assert_array_equal(dut.arrival_time, full.arrival_time)


def test_march_until_wanted_cells_knows_every_cell_up_to_their_largest_time():
    rng = np.random.default_rng(4)
    speed = _random_speed(rng, (30, 30, 30), 0.1)
    goal = np.array([10.2, 12.7, 9.1])
    _clear_block(speed, goal)
    full = mut.Wave(speed, 1.0, goal)
    full.march()
    dut = mut.Wave(speed, 1.0, goal)
    wanted = np.flatnonzero((speed > 0).reshape(-1))[[500, 9000]]
    reason, theta = dut.march(wanted)
    assert reason == "done"
    assert theta == full.time[wanted].max()
    np.testing.assert_array_equal(dut.known.reshape(-1), full.time <= theta)


# -- Selling stencils -----------------------------------------------------------------------------
@pytest.mark.parametrize("d", [2, 3])
def test_selling_decomposition_rebuilds_the_tensor_with_nonnegative_weights(d):
    rng = np.random.default_rng(d)
    for _ in range(50):
        t = rng.normal(size=d)
        t /= np.linalg.norm(t)
        a = rng.uniform(1.0, 30.0)
        D = rng.uniform(0.2, 1.0) ** 2 * (np.eye(d) + (a * a - 1.0) * np.outer(t, t))
        offsets, weights = mut.selling_decomposition(D)
        assert offsets.shape == (d * (d + 1) // 2, d) and np.all(weights >= 0)
        rebuilt = np.einsum("k,ki,kj->ij", weights, offsets.astype(float), offsets.astype(float))
        np.testing.assert_allclose(rebuilt, D, rtol=1e-9, atol=1e-9 * np.trace(D))


def test_isotropic_tensors_on_direction_aware_cells_give_the_isotropic_march():
    rng = np.random.default_rng(7)
    speed = _random_speed(rng, (20, 20, 20), 0.1)
    goal = np.array([5.5, 6.2, 7.9])
    _clear_block(speed, goal)
    cells = np.flatnonzero((speed > 0).reshape(-1))
    tangents = rng.normal(size=(len(cells), 3))
    dual = mut.direction_metric_dual(speed.reshape(-1)[cells], tangents, 1.0)
    iso = mut.Wave(speed, 1.0, goal)
    iso.march()
    dut = mut.Wave(speed, 1.0, goal, mut._make_stencils(speed.shape, speed.reshape(-1), cells, dual))
    dut.march()
    # the same equation solved by two formulas: equal to rounding
    np.testing.assert_allclose(dut.arrival_time, iso.arrival_time, rtol=1e-12)


@pytest.mark.parametrize("a", [3.0, 10.0])
def test_constant_anisotropic_metric_matches_the_exact_distance(a):
    n = 61
    speed = np.ones((n, n))
    t = np.array([np.cos(0.5), np.sin(0.5)])
    M = np.eye(2) + (1.0 / a**2 - 1.0) * np.outer(t, t)
    cells = np.arange(speed.size)
    dual = mut.direction_metric_dual(np.ones(len(cells)), np.tile(t, (len(cells), 1)), a)
    seed = np.array([30.3, 29.6])
    dut = mut.Wave(speed, 1.0, seed, mut._make_stencils(speed.shape, speed.reshape(-1), cells, dual))
    dut.march()
    x = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1) - seed
    exact = np.sqrt(np.einsum("...i,ij,...j->...", x, M, x))
    error = np.abs(dut.arrival_time - exact)
    # first-order scheme: errors of a fraction of a cell, largest near the seed
    assert error.max() < 1.0 and error.mean() < 0.5


def test_stencil_offsets_never_jump_a_wall():
    n = 40
    speed = np.ones((n, n))
    speed[20, :] = 0.0
    speed[20, 0] = 1.0  # one gap at the edge
    cells = np.flatnonzero(speed.reshape(-1) > 0)
    t = np.tile([1.0, 0.05], (len(cells), 1))  # along x, across the wall
    dual = mut.direction_metric_dual(np.ones(len(cells)), t, 20.0)
    dut = mut.Wave(speed, 1.0, np.array([10.0, 30.0]),
                   mut._make_stencils(speed.shape, speed.reshape(-1), cells, dual))
    dut.march()
    # behind the wall the wave arrives only through the gap at j = 0: 60 cells of travel
    # across the fast direction (cost ~1 per cell); a jump over the wall would cost ~1
    assert dut.arrival_time[25, 30] > 50.0


# -- the planner: exactness, history independence, determinism ----------------------------------------
def _tube_scene(shape, rng, anisotropy=1.0):
    """A speed map with a fast tube along a curve, a box, and (optionally) direction-aware tube cells."""
    d = len(shape)
    speed = np.full(shape, 0.25)
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    s = np.linspace(0, 1, 200)
    curve = np.stack([0.15 * shape[0] + 0.7 * shape[0] * s,
                      0.2 * shape[1] + 0.6 * shape[1] * np.sin(1.5 * s)] +
                     ([0.3 * shape[2] + 0.3 * shape[2] * s] if d == 3 else []), -1)
    from scipy.spatial import cKDTree

    distance, nearest = cKDTree(curve).query(grid.reshape(-1, d))
    distance = distance.reshape(shape)
    speed = np.maximum(speed, 1.0 - 0.75 * distance / 4.0)
    box = tuple(slice(int(0.45 * n), int(0.6 * n)) for n in shape)
    speed[box] = 0.0
    tube = (distance <= 4.0) & (speed > 0)
    aniso_cells = aniso_dual = None
    if anisotropy > 1.0:
        tangent = np.gradient(curve, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        aniso_cells = np.flatnonzero(tube.reshape(-1))
        aniso_dual = mut.direction_metric_dual(speed.reshape(-1)[aniso_cells],
                                               tangent[nearest[aniso_cells]], anisotropy)
    goal = curve[-1] + rng.uniform(-0.3, 0.3, d)
    return speed, goal, aniso_cells, aniso_dual


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_a_plan_does_not_depend_on_earlier_queries_or_on_the_planner_instance(anisotropy):
    rng = np.random.default_rng(11)
    speed, goal, cells, dual = _tube_scene((36, 36, 30), rng, anisotropy)
    starts = [_free_point(rng, speed) for _ in range(6)]
    starts.insert(2, goal + np.array([2.0, -1.5, 0.5]))  # within the exact budget

    def planner():
        return mut.BoundedPlanner(speed, 0.01, goal, aniso_cells=cells, aniso_dual=dual, budget=3000)

    alone = [planner().plan(s) for s in starts]
    dut = planner()
    in_order = [dut.plan(s) for s in starts]
    again = [dut.plan(s) for s in reversed(starts)][::-1]
    for a, b, c in zip(alone, in_order, again):
        assert a.mode == b.mode == c.mode
        np.testing.assert_array_equal(a.path, b.path)
        np.testing.assert_array_equal(a.path, c.path)
    assert {p.mode for p in alone} >= {"exact", "corridor"}


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_within_the_budget_the_path_is_the_full_march_path(anisotropy):
    rng = np.random.default_rng(12)
    speed, goal, cells, dual = _tube_scene((36, 36, 30), rng, anisotropy)
    reference = mut.BoundedPlanner(speed, 0.01, goal, aniso_cells=cells, aniso_dual=dual, budget=10**9)
    reference._exact.march()
    dut = mut.BoundedPlanner(speed, 0.01, goal, aniso_cells=cells, aniso_dual=dual, budget=8000)
    served = 0
    for trial in range(15):
        start = _free_point(rng, speed)
        if trial % 2:
            near = np.clip(goal + rng.uniform(-5.0, 5.0, goal.shape), 0, np.asarray(speed.shape) - 1)
            if speed[tuple(np.floor(near + 0.5).astype(int))] > 0:
                start = near
        plan = dut.plan(start)
        if plan.mode == "exact":
            served += 1
            np.testing.assert_array_equal(plan.path, reference.plan(start).path)
    assert served >= 2


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_corridor_paths_stay_within_a_cell_of_the_full_march_path(anisotropy):
    """The documented guarantee of the corridor branch, over many random queries."""
    rng = np.random.default_rng(13)
    speed, goal, cells, dual = _tube_scene((48, 48, 40), rng, anisotropy)
    reference = mut.BoundedPlanner(speed, 0.01, goal, aniso_cells=cells, aniso_dual=dual, budget=10**9)
    reference._exact.march()
    dut = mut.BoundedPlanner(speed, 0.01, goal, aniso_cells=cells, aniso_dual=dual, budget=0)
    worst_h = worst_k = 0.0
    for _ in range(40):
        start = _free_point(rng, speed)
        plan = dut.plan(start)
        full = reference.plan(start)
        worst_h = max(worst_h, _hausdorff(plan.path, full.path))
        worst_k = max(worst_k, abs(_kappa(speed, plan.path) - _kappa(speed, full.path)))
    assert worst_h <= 1.0 and worst_k <= 0.01, (worst_h, worst_k)


# -- safety and completeness --------------------------------------------------------------------------
def _maze(rng, shape):
    speed = rng.uniform(0.3, 1.0, shape)
    speed[rng.random(shape) < 0.3] = 0.0
    return ndimage.uniform_filter(speed, 2) * (speed > 0)


@pytest.mark.parametrize("shape", [(30, 30), (14, 14, 14)])
@pytest.mark.parametrize("anisotropy", [1.0, 5.0])
def test_a_path_exists_iff_connected_and_never_touches_a_blocked_cell(shape, anisotropy):
    rng = np.random.default_rng(len(shape) * 10 + int(anisotropy))
    n_paths = n_none = 0
    for trial in range(6):
        speed = _maze(rng, shape)
        if trial % 2:
            speed[shape[0] // 2] = 0.0  # a wall without a gap: half the grid is cut off
        goal = _free_point(rng, speed)
        cells = dual = None
        if anisotropy > 1.0:
            cells = np.flatnonzero(speed.reshape(-1) > 0)
            dual = mut.direction_metric_dual(speed.reshape(-1)[cells], rng.normal(size=(len(cells), len(shape))),
                                             anisotropy)
        dut = mut.BoundedPlanner(speed, 1.0, goal, aniso_cells=cells, aniso_dual=dual, budget=50, coarsening=3)
        for _ in range(8):
            start = _free_point(rng, speed)
            if _connected(speed, start, goal):
                plan = dut.plan(start)
                n_paths += 1
                np.testing.assert_array_equal(plan.path[0], start)
                np.testing.assert_array_equal(plan.path[-1], goal)
                assert not _path_enters_blocked(plan.path, speed)
                for p, q in zip(plan.path[:-1], plan.path[1:]):
                    assert mut.segment_clear(np.r_[p, [0.0] * (3 - len(p))], np.r_[q, [0.0] * (3 - len(q))],
                                             mut._shape3(shape), speed.reshape(-1))
            else:
                n_none += 1
                with pytest.raises(mut.NoPath, match="not connected"):
                    dut.plan(start)
    assert n_paths > 10 and n_none > 3


def test_segment_clear_counts_a_touched_corner_as_blocked():
    speed = np.ones((4, 4))
    speed[1, 1] = 0.0
    flat = speed.reshape(-1)
    shape3 = mut._shape3(speed.shape)
    # through the shared corner of cells (1, 1), (1, 2), (2, 1), (2, 2)
    assert not mut.segment_clear(np.array([2.0, 2.0, 0.0]), np.array([1.5, 1.5, 0.0]), shape3, flat)
    assert not mut.segment_clear(np.array([0.0, 2.0, 0.0]), np.array([2.0, 0.0, 0.0]), shape3, flat)
    assert mut.segment_clear(np.array([0.0, 2.0, 0.0]), np.array([0.0, 3.0, 0.0]), shape3, flat)
    assert mut.segment_clear(np.array([2.0, 2.0, 0.0]), np.array([3.0, 3.0, 0.0]), shape3, flat)


def test_an_enclosed_goal_has_no_path():
    speed = np.ones((12, 12, 12))
    speed[4:9, 4:9, 4:9] = 0.0
    speed[5:8, 5:8, 5:8] = 1.0
    dut = mut.BoundedPlanner(speed, 1.0, np.array([6.2, 6.0, 5.9]), budget=10)
    with pytest.raises(mut.NoPath):
        dut.plan(np.array([1.0, 1.0, 1.0]))
    assert dut.plan(np.array([5.0, 7.0, 6.0])).path.shape[1] == 3
