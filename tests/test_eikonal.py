"""Tests of the arrival-time march (fml_drake.eikonal): exactness, resumability, the seed, Selling stencils."""

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fml_drake import eikonal as mut
from fml_drake._cells import segment_clear


def _random_speed(rng, shape, blocked_fraction):
    speed = rng.uniform(0.2, 1.0, shape)
    speed[rng.random(shape) < blocked_fraction] = 0.0
    return speed


def _clear_block(speed, point):
    """Free the 2^d cells round a point."""
    base = np.clip(np.floor(point).astype(int), 0, np.asarray(speed.shape) - 2)
    for corner in np.ndindex(*(2,) * speed.ndim):
        cell = tuple(base + np.asarray(corner))
        speed[cell] = max(speed[cell], 0.5)


def _wave(speed, h, seed, **kwargs):
    return mut.Wave(mut.cell_map(speed, h, **kwargs), seed)


def _reference_march(speed, h, seed):
    """A plain Dijkstra-ordered fast march written from Eq. 2 (pure Python, small grids):
    the seed block's cells that see the seed start from their straight-line time."""
    shape = speed.shape
    d = speed.ndim
    blocked = (speed <= 0).reshape(-1)
    shape3 = mut.shape3_of(shape)
    time = np.full(shape, np.inf)
    known = np.zeros(shape, bool)
    base = np.clip(np.floor(seed).astype(int), 0, np.asarray(shape) - 2)
    frac = np.clip(seed - base, 0.0, 1.0)
    # the block's corners with axis 0 varying fastest, the order the kernel sums them in
    corners = [[(corner >> a) & 1 for a in range(d)] for corner in range(2 ** d)]
    block = [tuple(base + np.asarray(c)) for c in corners]
    weights = []
    for c in corners:
        w = 1.0
        for f, o in zip(frac, c):
            w *= f if o else 1.0 - f
        weights.append(w)
    seed_speed = weight_sum = 0.0
    for w, cell in zip(weights, block):
        if speed[cell] > 0:
            seed_speed += w * speed[cell]
            weight_sum += w
    seed_speed /= weight_sum
    seed3 = np.zeros(3)
    seed3[:d] = seed
    heap = []
    for cell in block:
        centre = np.zeros(3)
        centre[:d] = cell
        if speed[cell] > 0 and segment_clear(seed3, centre, blocked, shape3, 0.5):
            dist2 = 0.0
            for c, s in zip(cell, seed):
                dist2 += ((c - s) * h) * ((c - s) * h)  # x * x: Python's x ** 2 can round otherwise
            time[cell] = math.sqrt(dist2) / (0.5 * (speed[cell] + seed_speed))
            known[cell] = True

    def update(cell):
        values = []
        for axis in range(d):
            best = np.inf
            for step in (-1, 1):
                nb = list(cell)
                nb[axis] += step
                if 0 <= nb[axis] < shape[axis] and known[tuple(nb)]:
                    best = min(best, time[tuple(nb)])
            values.append(best)
        a = sorted(values) + [np.inf] * (3 - d)
        rhs = h / speed[cell]
        if a[0] + rhs <= a[1]:
            return a[0] + rhs
        if a[0] > 1e6 * rhs:
            raise AssertionError("the reference covers the classic form only")
        s1, s2 = a[0] + a[1], a[0] * a[0] + a[1] * a[1]
        t = 0.5 * (s1 + math.sqrt(s1 * s1 - 2.0 * (s2 - rhs * rhs)))
        if t <= a[2]:
            return t
        s1, s2 = s1 + a[2], s2 + a[2] * a[2]
        return (s1 + math.sqrt(s1 * s1 - 3.0 * (s2 - rhs * rhs))) / 3.0

    def relax_around(cell):
        for axis in range(d):
            for step in (-1, 1):
                nb = list(cell)
                nb[axis] += step
                nb = tuple(nb)
                if 0 <= nb[axis] < shape[axis] and not known[nb] and speed[nb] > 0:
                    t = update(nb)
                    if t < time[nb]:
                        time[nb] = t
                        heapq.heappush(heap, (t, int(np.ravel_multi_index(nb, shape))))

    for cell in block:
        if known[cell]:
            relax_around(cell)
    while heap:
        t, flat = heapq.heappop(heap)
        cell = np.unravel_index(flat, shape)
        if known[cell] or t > time[cell]:
            continue
        known[cell] = True
        relax_around(cell)
    return time


# -- the march ------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(14, 11), (7, 8, 6)])
@pytest.mark.parametrize("seed", range(3))
def test_the_march_equals_a_reference_march_written_from_eq_2_bit_for_bit(shape, seed):
    rng = np.random.default_rng(seed)
    speed = _random_speed(rng, shape, 0.2)
    goal = rng.uniform(0, np.asarray(shape) - 1)
    _clear_block(speed, goal)
    dut = _wave(speed, 0.05, goal)
    assert dut.march() == ("empty", -np.inf)
    np.testing.assert_array_equal(dut.known_time().reshape(shape), _reference_march(speed, 0.05, goal))


@pytest.mark.parametrize("shape", [(40, 40), (16, 16, 16)])
def test_a_budgeted_march_resumed_in_steps_gives_the_full_march_values(shape):
    rng = np.random.default_rng(3)
    speed = _random_speed(rng, shape, 0.1)
    goal = np.asarray(shape) / 3.0
    _clear_block(speed, goal)
    full = _wave(speed, 1.0, goal)
    full.march()
    dut = _wave(speed, 1.0, goal)
    for budget in (10, 100, 1000, None):
        reason, _ = dut.march(budget=budget)
        known = dut.state == mut.KNOWN
        np.testing.assert_array_equal(dut.time[known], full.time[known])
        if budget is not None:
            assert reason == "budget" and dut.accepted == budget
    np.testing.assert_array_equal(dut.known_time(), full.known_time())


def test_march_until_wanted_cells_knows_every_cell_up_to_their_largest_time():
    rng = np.random.default_rng(4)
    speed = _random_speed(rng, (30, 30, 30), 0.1)
    goal = np.array([10.2, 12.7, 9.1])
    _clear_block(speed, goal)
    full = _wave(speed, 1.0, goal)
    full.march()
    dut = _wave(speed, 1.0, goal)
    wanted = np.flatnonzero((speed > 0).reshape(-1))[[500, 9000]]
    reason, theta = dut.march(wanted)
    assert reason == "done"
    assert theta == full.time[wanted].max()
    np.testing.assert_array_equal(dut.state == mut.KNOWN, full.known_time() <= theta)
    # resuming for another target continues the same march
    dut.march(np.flatnonzero((speed > 0).reshape(-1))[[-1]])
    known = dut.state == mut.KNOWN
    assert known.sum() > (full.known_time() <= theta).sum()
    np.testing.assert_array_equal(dut.time[known], full.time[known])


def _start_and_goal(rng, shape, blocked_fraction):
    """A random map (the blocks round a random start and goal cleared), the start and the goal."""
    speed = _random_speed(rng, shape, blocked_fraction)
    start, goal = (rng.uniform(0, np.asarray(shape) - 1) for _ in range(2))
    _clear_block(speed, start)
    _clear_block(speed, goal)
    return mut.cell_map(speed, 1.0), start, goal


def _start_and_goal_times(rng, shape, blocked_fraction):
    """:func:`_start_and_goal`, the goal's times (inf where its wave does not reach) in its place."""
    cells, start, goal = _start_and_goal(rng, shape, blocked_fraction)
    goal_wave = mut.Wave(cells, goal)
    goal_wave.march()
    return cells, start, goal_wave.known_time()


def _whole_and_pruned(cells, start, bound, other):
    """The start wave marched below ``bound``, then the same pruned by ``other``."""
    full = mut.Wave(cells, start)
    full.march_below(bound)
    pruned = mut.Wave(cells, start)
    pruned.march_below(bound, other)
    return full, pruned


@settings(max_examples=60, derandomize=True, deadline=None)
@given(shape=st.sampled_from([(9, 12), (16, 16), (6, 7, 8)]), data=st.data(),
       blocked=st.floats(0.0, 0.4), scale=st.floats(0.0, 2.0), slack=st.floats(0.0, 10.0))
def test_a_pruned_march_never_lowers_a_value_nor_knows_a_cell_the_whole_march_does_not(
        shape, data, blocked, scale, slack):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    cells, start, other = _start_and_goal_times(rng, shape, blocked)
    finite = other[np.isfinite(other)]
    full, dut = _whole_and_pruned(cells, start, scale * float(finite.max()) + slack, other)
    known = dut.state == mut.KNOWN
    assert np.all(full.state[known] == mut.KNOWN)
    assert np.all(dut.time[known] >= full.time[known])
    assert dut.accepted <= full.accepted


def test_a_pruned_march_only_raises_values_and_does_less_work():
    """march_below with another wave's times: a cell with T + other > bound updates no
    neighbour. Values can then only rise (fewer upwind values), zero times prune nothing,
    and the wave accepts fewer cells."""
    rng = np.random.default_rng(6)
    accepted_full = accepted_pruned = 0
    for trial in range(20):
        shape = [(30, 30), (12, 12, 12)][trial % 2]
        cells, start, other = _start_and_goal_times(rng, shape, 0.2)
        reach = other[np.ravel_multi_index(tuple(np.floor(start + 0.5).astype(int)), shape)]
        assert np.isfinite(reach)  # the cleared blocks are connected on these seeds
        bound = 1.1 * reach + 2.0
        full, dut = _whole_and_pruned(cells, start, bound, other)
        known = dut.state == mut.KNOWN
        assert np.all(dut.time[known] >= full.known_time()[known])
        assert np.all(full.known_time()[known] < np.inf)
        zero = mut.Wave(cells, start)
        zero.march_below(bound, np.zeros(cells.speed.size))
        np.testing.assert_array_equal(zero.known_time(), full.known_time())
        accepted_full += full.accepted
        accepted_pruned += dut.accepted
    assert accepted_pruned < 0.5 * accepted_full, (accepted_pruned, accepted_full)


@settings(max_examples=60, derandomize=True, deadline=None)
@given(shape=st.sampled_from([(9, 12), (16, 16), (6, 7, 8), (12, 12, 12)]), data=st.data(),
       blocked=st.floats(0.0, 0.4), scale=st.floats(0.0, 1.5), slack=st.floats(0.0, 6.0))
def test_a_march_guided_by_a_part_marched_wave_is_the_march_pruned_by_the_whole_one(shape, data, blocked, scale,
                                                                                   slack):
    """march_below_guided(bound, guide, slack) accepts the cells, with the values and states, of
    march_below(bound, guide's whole times - slack), and marches the guide only as far as it reads it."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    cells, start, goal = _start_and_goal(rng, shape, blocked)
    whole = mut.Wave(cells, goal)
    whole.march()
    finite = whole.known_time()[np.isfinite(whole.known_time())]
    bound = scale * float(finite.max()) + 1.0
    reference = mut.Wave(cells, start)
    reference.march_below(bound, whole.known_time() - slack)
    guide = mut.Wave(cells, goal)
    premarched = bool(rng.random() < 0.5)
    if premarched:  # part-marched already (by an earlier query), else not at all
        guide.march(budget=int(rng.integers(1, 4)) * cells.speed.size // 8)
    dut = mut.Wave(cells, start)
    dut.march_below_guided(bound, guide, slack)
    np.testing.assert_array_equal(dut.state, reference.state)
    np.testing.assert_array_equal(dut.known_time(), reference.known_time())
    assert dut.accepted == reference.accepted
    # the guide's known values are its whole march's; it went no farther than the tests read
    known = guide.state == mut.KNOWN
    np.testing.assert_array_equal(guide.time[known], whole.time[known])
    if not premarched:
        # no farther than the largest value a test compares with (T(y) <= bound + slack - T_start(y))
        needed = np.max(bound + slack - dut.time[dut.state == mut.KNOWN], initial=-np.inf)
        beyond = known & (guide.time > needed + 1e-9 * (1.0 + abs(needed)))
        beyond[guide.seeds()] = False
        assert not beyond.any()


def test_a_wave_never_enters_closed_cells():
    rng = np.random.default_rng(5)
    speed = _random_speed(rng, (30, 30), 0.0)
    cells = mut.cell_map(speed, 1.0)
    state = np.full(speed.size, mut.FAR, dtype=np.int8)
    state.reshape(speed.shape)[:, 20:] = mut.CLOSED
    dut = mut.Wave(cells, np.array([5.0, 5.0]), state)
    dut.march()
    known = (dut.state == mut.KNOWN).reshape(speed.shape)
    assert known[:, :20].all() and not known[:, 20:].any()


def test_seed_block_cells_hidden_from_the_seed_by_an_obstacle_are_marched_not_seeded():
    speed = np.ones((8, 8))
    speed[5, 4] = 0.0
    seed = np.array([5.0, 4.55])  # the block is cells 5..6 x 4..5; (5, 4) is blocked
    dut = _wave(speed, 1.0, seed)
    seeded = {tuple(np.unravel_index(s, speed.shape)) for s in dut.seeds()}
    # (6, 4) sees the seed only past the blocked cell's corner: not seeded
    assert seeded == {(5, 5), (6, 5)}
    dut.march()
    straight = np.hypot(6 - 5.0, 4 - 4.55)
    assert dut.known_time().reshape(speed.shape)[6, 4] > straight + 0.1  # it goes round, through (6, 5)


def test_huge_arrival_times_keep_every_cell_above_the_neighbour_it_came_from():
    # speed 1e-9 outside a fast corridor: T reaches ~1e10 cell steps, where the classic
    # quadratic loses the step to cancellation
    speed = np.full((20, 20), 1e-9)
    speed[3:17, 10] = 1.0
    speed[16, 3:17] = 1.0
    dut = _wave(speed, 1.0, [3.2, 10.1])
    dut.march()
    time = dut.known_time().reshape(speed.shape)
    padded = np.pad(time, 1, constant_values=np.inf)
    lowest_neighbour = np.minimum.reduce([padded[:-2, 1:-1], padded[2:, 1:-1], padded[1:-1, :-2], padded[1:-1, 2:]])
    marched = np.ones(speed.shape, bool)
    marched.reshape(-1)[dut.seeds()] = False
    assert np.all(time[marched] > lowest_neighbour[marched])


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
    iso = _wave(speed, 1.0, goal)
    iso.march()
    dut = _wave(speed, 1.0, goal, aniso_cells=cells, aniso_dual=dual)
    dut.march()
    # the same equation solved by two formulas: equal to rounding
    np.testing.assert_allclose(dut.known_time(), iso.known_time(), rtol=1e-12)


@pytest.mark.parametrize("a", [3.0, 10.0])
def test_constant_anisotropic_metric_matches_the_exact_distance(a):
    n = 61
    speed = np.ones((n, n))
    t = np.array([np.cos(0.5), np.sin(0.5)])
    M = np.eye(2) + (1.0 / a**2 - 1.0) * np.outer(t, t)
    cells = np.arange(speed.size)
    dual = mut.direction_metric_dual(np.ones(len(cells)), np.tile(t, (len(cells), 1)), a)
    seed = np.array([30.3, 29.6])
    dut = _wave(speed, 1.0, seed, aniso_cells=cells, aniso_dual=dual)
    dut.march()
    x = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1) - seed
    exact = np.sqrt(np.einsum("...i,ij,...j->...", x, M, x))
    error = np.abs(dut.known_time().reshape(speed.shape) - exact)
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
    dut = _wave(speed, 1.0, np.array([10.0, 30.0]), aniso_cells=cells, aniso_dual=dual)
    dut.march()
    # behind the wall the wave arrives only through the gap at j = 0: 60 cells of travel
    # across the fast direction (cost ~1 per cell); a jump over the wall would cost ~1
    assert dut.known_time().reshape(speed.shape)[25, 30] > 50.0
