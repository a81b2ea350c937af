"""Tests of the bounded-cost planner (fml_drake.planning): exactness, the corridor's guarantee,
history independence, safety and completeness."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree
from scipy.spatial.distance import directed_hausdorff

from fml_drake import FmlConfig, eikonal
from fml_drake import planning as mut
from fml_drake._cells import segment_clear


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


def _tube_scene(shape, rng, anisotropy=1.0, experience=False):
    """A speed map with a fast tube along a curve, a box, (optionally) direction-aware tube cells,
    and (optionally) the tube as the map's experience."""
    d = len(shape)
    speed = np.full(shape, 0.25)
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    s = np.linspace(0, 1, 200)
    curve = np.stack([0.15 * shape[0] + 0.7 * shape[0] * s,
                      0.2 * shape[1] + 0.6 * shape[1] * np.sin(1.5 * s)] +
                     ([0.3 * shape[2] + 0.3 * shape[2] * s] if d == 3 else []), -1)
    distance, nearest = cKDTree(curve).query(grid.reshape(-1, d))
    distance = distance.reshape(shape)
    speed = np.maximum(speed, 1.0 - 0.75 * distance / 4.0)
    box = tuple(slice(int(0.45 * n), int(0.6 * n)) for n in shape)
    speed[box] = 0.0
    tube = (distance <= 4.0) & (speed > 0)
    options = {}
    if anisotropy > 1.0:
        tangent = np.gradient(curve, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        cells = np.flatnonzero(tube.reshape(-1))
        options = dict(aniso_cells=cells, aniso_dual=eikonal.direction_metric_dual(
            speed.reshape(-1)[cells], tangent[nearest[cells]], anisotropy))
    if experience:
        options["experience"] = tube
    goal = curve[-1] + rng.uniform(-0.3, 0.3, d)
    return speed, goal, options


def _tube_point(rng, speed, options):
    """A free point in a random cell of the experience tube, or a few cells from it."""
    cells = np.argwhere(options["experience"])
    while True:
        point = cells[rng.integers(len(cells))] + rng.uniform(-3.0, 3.0, speed.ndim)
        point = np.clip(point, 0, np.asarray(speed.shape) - 1)
        if speed[tuple(np.floor(point + 0.5).astype(int))] > 0:
            return point


def _planner(speed, goal, options, coarsening=None, h=0.01, **kwargs):
    return mut.BoundedPlanner(mut.PlanningMap(speed, h, coarsening=coarsening, **options), goal, **kwargs)


def _against_the_full_march(speed, goal, options, coarsening, starts):
    """Plan each start with the bounded planner (exact branch off) and with a full march:
    the worst Hausdorff distance (cells) and κ difference between the two paths, and the modes."""
    reference = _planner(speed, goal, options, coarsening=coarsening, budget=10**9)
    reference.arrival_time()
    dut = _planner(speed, goal, options, coarsening=coarsening, budget=0)
    worst_h = worst_k = 0.0
    modes = []
    for start in starts:
        plan = dut.plan(start)
        modes.append(plan.mode)
        full = reference.plan(start)
        worst_h = max(worst_h, _hausdorff(plan.path, full.path))
        worst_k = max(worst_k, abs(_kappa(speed, plan.path) - _kappa(speed, full.path)))
    return worst_h, worst_k, modes


def _plans_alone_in_order_and_reversed(make_planner, starts):
    """Each start planned on a fresh planner, then all on one planner in order and in reverse:
    asserts the three give the same mode and path; returns the plans alone and in order."""
    alone = [make_planner().plan(s) for s in starts]
    dut = make_planner()
    in_order = [dut.plan(s) for s in starts]
    again = [dut.plan(s) for s in reversed(starts)][::-1]
    for a, b, c in zip(alone, in_order, again):
        assert a.mode == b.mode == c.mode
        np.testing.assert_array_equal(a.path, b.path)
        np.testing.assert_array_equal(a.path, c.path)
    return alone, in_order


def test_the_default_coarsening_follows_the_grid_size():
    assert mut.default_coarsening((150, 150, 150)) == 5
    assert mut.default_coarsening((1000, 1000)) == 6
    assert mut.default_coarsening((100, 100)) == 1
    for shape in [(150, 150, 150), (1000, 1000), (333, 77), (40, 50, 60)]:
        c = mut.default_coarsening(shape)
        coarse = np.prod([-(-n // c) for n in shape])
        assert coarse <= mut.COARSE_CELLS or c == 1
        finer = np.prod([-(-n // (c - 1)) for n in shape]) if c > 1 else np.inf
        assert finer > mut.COARSE_CELLS


def test_the_replanning_options_turn_the_region_off_with_finer_blocks_and_a_smaller_exact_budget():
    """As the station plans: about 125 k coarse cells (3 at 150³, 2 at 75³), exact budget 50 k."""
    assert mut.default_coarsening((150, 150, 150), mut.REPLANNING_COARSE_CELLS) == 3
    assert mut.replanning_options((150, 150, 150)) == {"region_budget": 0, "coarsening": 3, "exact_budget": 50_000}
    assert mut.replanning_options((75, 75, 75))["coarsening"] == 2
    assert mut.replanning_options((40, 40, 40))["coarsening"] == 1
    for shape in [(150, 150, 150), (1000, 1000), (75, 75, 75)]:
        c = mut.replanning_options(shape)["coarsening"]
        assert np.prod([-(-n // c) for n in shape]) <= mut.REPLANNING_COARSE_CELLS
        assert np.prod([-(-n // (c - 1)) for n in shape]) > mut.REPLANNING_COARSE_CELLS
    FmlConfig(**mut.replanning_options((150, 150, 150))).check_for(3)  # options the learner accepts


def test_the_coarse_map_takes_each_blocks_largest_speed_and_blocks_only_fully_blocked_blocks():
    speed = np.zeros((7, 5))
    speed[0, 0] = 0.3
    speed[1, 1] = 0.9
    speed[6, 4] = 0.5
    dut = mut.coarse_speed_map(speed, 3)
    assert dut.shape == (3, 2)
    assert dut[0, 0] == 0.9 and dut[2, 1] == 0.5 and dut[1, 0] == 0.0


@settings(max_examples=150, derandomize=True, deadline=None)
@given(ndim=st.integers(1, 3), seed=st.integers(0, 2**31 - 1), factor=st.integers(1, 7))
def test_the_coarse_map_is_the_largest_speed_of_each_zero_padded_block(ndim, seed, factor):
    rng = np.random.default_rng(seed)
    speed = rng.random(tuple(int(n) for n in rng.integers(1, 20, ndim)))
    speed[rng.random(speed.shape) < 0.4] = 0.0  # blocked cells
    padded = np.pad(speed, [(0, (-n) % factor) for n in speed.shape])
    blocks = padded.reshape(sum(([n // factor, factor] for n in padded.shape), []))
    expected = blocks.max(axis=tuple(range(1, 2 * ndim, 2)))
    np.testing.assert_array_equal(mut.coarse_speed_map(speed, factor), expected)


@settings(max_examples=150, derandomize=True, deadline=None)
@given(blocks=st.integers(2, 3).flatmap(lambda d: arrays(bool, st.tuples(*[st.integers(1, 9)] * d))),
       margin=st.integers(0, 3))
def test_the_block_dilation_is_scipys_over_the_whole_array(blocks, margin):
    expected = blocks if margin == 0 else ndimage.binary_dilation(
        blocks, iterations=margin, structure=np.ones((3,) * blocks.ndim, dtype=bool))
    np.testing.assert_array_equal(mut._dilated(blocks, margin), expected)


def _maze_and_tube_scenes(rng, shapes, anisotropy):
    """(speed, goal, planner options, coarsening): three random mazes of each shape (direction-aware
    everywhere when ``anisotropy`` > 1, random directions), then a 48 x 48 x 40 tube scene."""
    scenes = []
    for shape in shapes * 3:
        speed = rng.uniform(0.05, 1.0, shape)
        speed[rng.random(shape) < 0.3] = 0.0
        speed = ndimage.uniform_filter(speed, 2) * (speed > 0)
        options = {}
        if anisotropy > 1.0:
            cells = np.flatnonzero(speed.reshape(-1) > 0)
            options = dict(aniso_cells=cells, aniso_dual=eikonal.direction_metric_dual(
                speed.reshape(-1)[cells], rng.normal(size=(len(cells), len(shape))), anisotropy))
        scenes.append((speed, _free_point(rng, speed), options, 3))
    speed, goal, options = _tube_scene((48, 48, 40), rng, anisotropy)
    scenes.append((speed, goal, options, 4))
    return scenes


@pytest.mark.parametrize("anisotropy", [1.0, 5.0])
def test_the_pruned_coarse_start_wave_gives_the_whole_waves_corridor(anisotropy):
    """The coarse start wave goes on only from cells with T_goal + T_start near the band's
    bound: on random mazes (2-D and 3-D) and a tube scene its band is the band of a start wave
    over the whole coarse grid."""
    rng = np.random.default_rng(53 + int(anisotropy))
    scenes = _maze_and_tube_scenes(rng, [(40, 40), (20, 20, 20)], anisotropy)
    compared = 0
    for speed, goal, options, coarsening in scenes:
        dut = _planner(speed, goal, options, coarsening=coarsening, h=1.0, budget=0)
        assert dut._prune_slack == 4.0
        for _ in range(8):
            start = _free_point(rng, speed)
            dut._prune_slack = None
            whole = dut._band(start)
            dut._prune_slack = 4.0
            np.testing.assert_array_equal(dut._band(start), whole)
            compared += 1
    assert compared == 56


@pytest.mark.parametrize("prune_slack", [4.0, None])
@pytest.mark.parametrize("anisotropy", [1.0, 5.0])
def test_the_coarse_goal_wave_marched_only_as_far_as_read_gives_the_whole_waves_bands(anisotropy, prune_slack):
    """The coarse goal wave is marched until a query's start and band are known, not over the
    whole coarse grid: on random mazes (2-D and 3-D) and a tube scene, every start's band and
    exact estimate (asked in random order, on one planner) equal those of a planner whose
    coarse goal wave was marched to its end first, and the wave was left part-marched."""
    rng = np.random.default_rng(71 + int(anisotropy))
    scenes = _maze_and_tube_scenes(rng, [(120, 120), (36, 36, 36)], anisotropy)
    compared = partial = 0
    for speed, goal, options, coarsening in scenes:
        dut = _planner(speed, goal, options, coarsening=coarsening, h=1.0, budget=0)
        whole = _planner(speed, goal, options, coarsening=coarsening, h=1.0, budget=0)
        dut._prune_slack = whole._prune_slack = prune_slack
        whole._coarse_goal_known([]).march()  # (no wanted cell: the wave made, not marched)
        reachable = np.count_nonzero(whole._coarse_wave.state == eikonal.KNOWN)
        for k in range(8):
            start = _free_point(rng, speed)
            if k < 4:  # near the goal first: the wave stops well short of the whole grid
                near = np.clip(goal + rng.uniform(-0.2, 0.2, speed.ndim) * speed.shape, 0, np.asarray(speed.shape) - 1)
                if speed[tuple(np.floor(near + 0.5).astype(int))] > 0:
                    start = near
            if rng.random() < 0.5:
                assert dut.exact_estimate(start) == whole.exact_estimate(start)
            np.testing.assert_array_equal(dut._band(start), whole._band(start))
            assert dut.exact_estimate(start) == whole.exact_estimate(start)
            partial += np.count_nonzero(dut._coarse_wave.state == eikonal.KNOWN) < reachable
            compared += 1
    assert compared == 56 and partial >= 5, (compared, partial)  # (measured: 7-11 isotropic)


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_a_plan_does_not_depend_on_earlier_queries_or_on_the_planner_instance(anisotropy):
    rng = np.random.default_rng(11)
    speed, goal, options = _tube_scene((36, 36, 30), rng, anisotropy)
    starts = [_free_point(rng, speed) for _ in range(6)]
    starts.insert(2, goal + np.array([2.0, -1.5, 0.5]))  # within the exact budget

    alone, _ = _plans_alone_in_order_and_reversed(
        lambda: _planner(speed, goal, options, coarsening=4, budget=3000), starts)
    assert {p.mode for p in alone} >= {"exact", "corridor"}


def _rough_maze(rng, shape):
    """Random speeds from 0.05 to 1 (so a cell's neighbours can arrive much later than it does),
    10-40 % of the cells blocked."""
    speed = rng.uniform(0.05, 1.0, shape)
    speed[rng.random(shape) < rng.uniform(0.1, 0.4)] = 0.0
    return speed


@pytest.mark.parametrize("ndim", [2, 3])
def test_a_plan_reads_no_cell_beyond_its_bound_that_earlier_queries_marched(ndim):
    """Earlier queries leave the goal's exact wave marched past a later query's bound theta: cells
    known with T > theta that a fresh planner has not marched. On rough random mazes the descent
    from many starts would read some of them (its central differences round the start's block);
    every plan after other queries (all of them in reverse order, or the whole grid marched)
    is the fresh planner's plan, bit for bit."""
    from fml_drake.paths import descend

    rng = np.random.default_rng(61 + ndim)
    compared = reads_beyond = 0
    for _ in range(20):
        shape = tuple(int(n) for n in (rng.integers(6, 14, 3) if ndim == 3 else rng.integers(12, 40, 2)))
        speed = _rough_maze(rng, shape)
        goal = _free_point(rng, speed)
        starts = [s for s in (_free_point(rng, speed) for _ in range(10)) if _connected(speed, s, goal)]

        def fresh():
            return _planner(speed, goal, {}, h=1.0, budget=10**9)

        alone = [fresh().plan(s) for s in starts]
        in_reverse = fresh()
        after_others = [in_reverse.plan(s) for s in reversed(starts)][::-1]
        marched = fresh()
        marched.arrival_time()  # the exact wave over the whole grid
        wave = marched._exact_wave
        for start, a, b in zip(starts, alone, after_others):
            c = marched.plan(start)
            assert a.mode == b.mode == c.mode == "exact"
            np.testing.assert_array_equal(b.path, a.path)
            np.testing.assert_array_equal(c.path, a.path)
            compared += 1
            # the scenes exercise the bound: a descent on the marched wave that may read every
            # known cell (theta = inf) leaves this start on another path (measured: 9 of 186
            # starts in 2-D, 6 of 199 in 3-D)
            unbounded, _ = descend(marched.space.cells, wave.time, wave.state, np.inf, wave.seeds(), start, goal,
                                   marched.step, marched.space.fastest)
            reads_beyond += not (unbounded.shape == a.path.shape and np.array_equal(unbounded, a.path))
    assert compared >= 100 and reads_beyond >= 5, (compared, reads_beyond)


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_within_the_budget_the_path_is_the_full_march_path(anisotropy):
    rng = np.random.default_rng(12)
    speed, goal, options = _tube_scene((36, 36, 30), rng, anisotropy)
    reference = _planner(speed, goal, options, coarsening=4, budget=10**9)
    reference.arrival_time()  # the exact wave over the whole grid
    dut = _planner(speed, goal, options, coarsening=4, budget=8000)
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
@pytest.mark.parametrize("coarsening", [3, 5])
def test_corridor_paths_stay_within_a_cell_of_the_full_march_path(anisotropy, coarsening):
    """The documented guarantee of the corridor branch, over many random queries."""
    rng = np.random.default_rng(13 + coarsening)
    speed, goal, options = _tube_scene((48, 48, 40), rng, anisotropy)
    worst_h, worst_k, modes = _against_the_full_march(speed, goal, options, coarsening,
                                                      [_free_point(rng, speed) for _ in range(30)])
    assert set(modes) <= {"corridor", "full"}, modes
    assert worst_h <= 1.0 and worst_k <= 0.01, (worst_h, worst_k)


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
@pytest.mark.parametrize("coarsening", [3, 5])
def test_experience_region_paths_stay_within_a_cell_of_the_full_march_path(anisotropy, coarsening):
    """The experience branch (the goal's wave over the tube's blocks, kept for every start whose
    corridor lies inside them) keeps the corridor's guarantee, over many random starts near the tube."""
    rng = np.random.default_rng(23 + coarsening + int(anisotropy))
    speed, goal, options = _tube_scene((48, 48, 40), rng, anisotropy, experience=True)
    starts = [_tube_point(rng, speed, options) if trial % 3 else _free_point(rng, speed) for trial in range(30)]
    worst_h, worst_k, modes = _against_the_full_march(speed, goal, options, coarsening, starts)
    assert worst_h <= 1.0 and worst_k <= 0.01, (worst_h, worst_k, modes)
    assert modes.count("experience") >= 10, modes


def _off_tube_point(rng, speed, options, near=4.0, far=20.0):
    """A free point between ``near`` and ``far`` cells from the experience tube."""
    distance = ndimage.distance_transform_edt(~options["experience"])
    while True:
        point = rng.uniform(0, np.asarray(speed.shape) - 1)
        cell = tuple(np.floor(point + 0.5).astype(int))
        if speed[cell] > 0 and near <= distance[cell] <= far:
            return point


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
@pytest.mark.parametrize("coarsening", [3, 5])
def test_paths_continued_from_the_region_stay_within_a_cell_of_the_full_march_path(anisotropy, coarsening):
    """A start whose corridor leaves the experience region is served by the kept region wave
    continued into the corridor's outside blocks (or, where that continuation would lower a
    region value, by the corridor): over random starts 4 to 20 cells off the tube, the
    corridor's guarantee holds."""
    rng = np.random.default_rng(41 + coarsening + int(anisotropy))
    speed, goal, options = _tube_scene((48, 48, 40), rng, anisotropy, experience=True)
    worst_h, worst_k, modes = _against_the_full_march(speed, goal, options, coarsening,
                                                      [_off_tube_point(rng, speed, options) for _ in range(30)])
    assert worst_h <= 1.0 and worst_k <= 0.01, (worst_h, worst_k, modes)
    assert modes.count("extended") >= 10, modes
    if anisotropy == 1.0 and coarsening == 3:
        # on this scene some continuations would lower region values: those go to the corridor
        assert "corridor" in modes, modes


def _u_tube_scene(shape=(48, 40, 10)):
    """A U-shaped fast tube (the experience) whose two arms end 28 cells apart: along the tube
    a start near one arm's end is 84 cells from the other's, straight across the slow gap
    (outside the experience region) it is 62 cells' travel time away."""
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    corners = np.array([[10.0, 34.0], [10.0, 6.0], [38.0, 6.0], [38.0, 34.0]])
    s = np.linspace(0.0, 1.0, 400)[:, None]
    curve = np.concatenate([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:])])
    distance, _ = cKDTree(curve).query(grid[..., :2].reshape(-1, 2))
    tube = (distance.reshape(shape) <= 2.5) & (np.abs(grid[..., 2] - 5.0) <= 2.5)
    return np.where(tube, 1.0, 0.45), tube


def test_a_continuation_that_would_lower_region_values_above_theta_is_not_served():
    """Starts a little down one arm: the route across the gap reaches the arm's end, whose
    region values (round the tube, beyond the start) lie above theta, and would carry lower
    values down the arm to the start. The continuation must not serve them (it did, with
    paths 25 cells from the full march's)."""
    speed, tube = _u_tube_scene()
    goal = np.array([38.0, 33.0, 5.0])
    starts = [np.array([10.0, y, 5.0]) for y in (24.0, 26.0, 28.0, 30.0)]
    worst_h, worst_k, modes = _against_the_full_march(speed, goal, dict(experience=tube), 3, starts)
    assert worst_h <= 1.0 and worst_k <= 0.01, (worst_h, worst_k, modes)


def test_a_start_whose_corridor_lies_in_the_region_is_served_by_it_within_the_exact_budget():
    """The region wave is marched by the goal's first query anyway: a start whose corridor lies
    in the region takes it, and the exact wave is not marched as well; its path is the full
    march's (within a cell, as every region path)."""
    rng = np.random.default_rng(53)
    speed, goal, options = _tube_scene((36, 36, 30), rng, 4.0, experience=True)
    reference = _planner(speed, goal, options, coarsening=4, budget=10**9, region_budget=0)
    served = 0
    for _ in range(12):
        start = _tube_point(rng, speed, options)
        dut = _planner(speed, goal, options, coarsening=4, budget=10**9)
        if (dut._band(start) & ~dut.space.region).any():
            continue
        plan = dut.plan(start)
        assert plan.mode == "experience" and dut._exact_wave is None, plan.mode
        full = reference.plan(start)
        assert full.mode == "exact"
        assert _hausdorff(plan.path, full.path) <= 1.0
        served += 1
    assert served >= 6, served


def _a_start_beside_the_goal_off_the_region(speed, goal, options, budget):
    """The nearest point to the goal, along the axes, whose corridor leaves the region and whose
    exact march is estimated within ``budget`` cells."""
    probe = _planner(speed, goal, options, coarsening=4)
    for r in np.arange(2.0, 15.0):
        for axis in range(speed.ndim):
            for sign in (1.0, -1.0):
                start = goal.copy()
                start[axis] += sign * r
                if not np.all((start >= 0) & (start <= np.asarray(speed.shape) - 1)) or probe.space.blocked_at(start):
                    continue
                if probe.exact_estimate(start) <= budget and (probe._band(start) & ~probe.space.region).any():
                    return start
    raise AssertionError("no start beside the goal leaves the region")


def test_the_goals_first_query_marches_the_region_whichever_branch_serves_it():
    rng = np.random.default_rng(47)
    speed, goal, options = _tube_scene((36, 36, 30), rng, 4.0, experience=True)
    options["region_margin"] = 0  # a region that leaves room beside the goal
    dut = _planner(speed, goal, options, coarsening=4, budget=3000)
    first = dut.plan(_a_start_beside_the_goal_off_the_region(speed, goal, options, 3000))
    assert first.mode == "exact" and dut._region_wave is not None
    region = dut._region_wave
    accepted = region.accepted
    assert first.cells >= accepted > 0
    later = [dut.plan(_off_tube_point(rng, speed, options)) for _ in range(3)]
    assert "extended" in {p.mode for p in later}, [p.mode for p in later]
    # the kept region wave was not marched again: the later queries counted only their own cells
    assert dut._region_wave is region and region.accepted == accepted


def test_a_continuation_leaves_the_kept_region_wave_as_it_was():
    rng = np.random.default_rng(43)
    speed, goal, options = _tube_scene((36, 36, 30), rng, 4.0, experience=True)
    dut = _planner(speed, goal, options, coarsening=4, budget=0)
    dut.plan(_tube_point(rng, speed, options))
    region = dut._region_wave
    state, accepted = region.state.copy(), region.accepted
    time = np.where(state == mut.KNOWN, region.time, np.nan)
    modes = [dut.plan(_off_tube_point(rng, speed, options)).mode for _ in range(8)]
    assert "extended" in modes, modes
    np.testing.assert_array_equal(region.state, state)
    np.testing.assert_array_equal(np.where(state == mut.KNOWN, region.time, np.nan), time)
    assert region.accepted == accepted and region._arrays.heap_size[0] == 0
    assert not dut._opened_mask.any()


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_the_experience_branch_does_not_depend_on_earlier_queries(anisotropy):
    rng = np.random.default_rng(29)
    speed, goal, options = _tube_scene((36, 36, 30), rng, anisotropy, experience=True)
    starts = [_tube_point(rng, speed, options) for _ in range(4)] + [_free_point(rng, speed) for _ in range(3)]
    starts += [_off_tube_point(rng, speed, options) for _ in range(3)]

    alone, in_order = _plans_alone_in_order_and_reversed(
        lambda: _planner(speed, goal, options, coarsening=4, budget=0), starts)
    assert {"experience", "extended"} <= {p.mode for p in alone}, [p.mode for p in alone]
    # the first query the region serves marches it; a later one is served by the kept wave
    # the goal's first query marches the region, whatever serves it; a later one inside the
    # region is served by the kept wave, a later one outside it marches only its continuation
    region_cells = in_order[0].cells
    assert region_cells > 0
    later = in_order[1:]
    assert all(p.cells == 0 for p in later if p.mode == "experience"), [p.cells for p in later]
    assert all(0 < p.cells < region_cells for p in later if p.mode == "extended")


def test_no_experience_region_beyond_its_budget_or_without_the_goal():
    rng = np.random.default_rng(31)
    speed, goal, options = _tube_scene((36, 36, 30), rng, experience=True)
    start = _tube_point(rng, speed, options)
    assert _planner(speed, goal, options, coarsening=4, budget=0).plan(start).mode == "experience"
    small = _planner(speed, goal, options, coarsening=4, budget=0, region_budget=100)
    assert small.plan(start).mode in ("corridor", "full")
    far_goal = _free_point(rng, np.where(ndimage.binary_dilation(options["experience"], iterations=16), 0, speed))
    assert _planner(speed, far_goal, options, coarsening=4, budget=0).plan(start).mode in ("corridor", "full")


def test_the_fallback_resumes_the_exact_wave_and_later_plans_stay_a_fresh_planners():
    """A thin wall with a gap at one end: coarse blocks bridge it, so the corridor of a start
    behind it does not connect and the plan falls back to the whole grid, by resuming the goal's
    exact wave past its budget (fewer cells than a new wave; the full march's path, bit for bit).
    Planned alone, in order or in reverse on one planner, every start keeps a fresh planner's
    branch and path: a start the kept wave now covers but a fresh wave could not reach within
    the budget is not served as exact."""
    speed = np.full((60, 60), 0.6)
    speed[31, 6:] = 0.0  # the wall, one cell thick inside a coarse block; the gap at y < 6
    goal = np.array([45.0, 40.0])
    # just behind the wall the coarse estimate (975 cells, through the bridged blocks) is within
    # the budget and the fine wave, going round by the gap, is not (2758 cells)
    behind, beside, near = np.array([29.0, 40.0]), np.array([50.0, 10.0]), np.array([42.0, 38.0])

    def make():
        return _planner(speed, goal, {}, coarsening=5, h=1.0, budget=1000)

    alone, _ = _plans_alone_in_order_and_reversed(make, [behind, beside, near])
    assert [p.mode for p in alone] == ["full", "corridor", "exact"], [p.mode for p in alone]
    full = _planner(speed, goal, {}, h=1.0, budget=10**9).plan(behind)
    np.testing.assert_array_equal(alone[0].path, full.path)
    dut = make()
    dut.plan(near)
    assert 0 < dut.plan(behind).cells < full.cells  # the exact wave's cells are not marched again
    # the kept wave now covers `behind`, which a fresh wave reaches only past the budget
    assert dut.exact_estimate(behind) <= dut.budget and dut._known(dut._exact_wave, behind)
    again = dut.plan(behind)
    assert again.mode == "full" and again.cells == 0
    np.testing.assert_array_equal(again.path, full.path)


def test_an_experience_mask_of_another_shape_is_refused():
    with pytest.raises(ValueError, match="experience must have the grid's shape"):
        mut.PlanningMap(np.ones((8, 8)), 1.0, experience=np.ones((8, 9), bool))


@pytest.mark.parametrize("shape", [(30, 30), (14, 14, 14)])
@pytest.mark.parametrize("anisotropy", [1.0, 5.0])
def test_a_path_exists_iff_connected_and_never_touches_a_blocked_cell(shape, anisotropy):
    rng = np.random.default_rng(len(shape) * 10 + int(anisotropy))
    n_paths = n_none = 0
    for trial in range(6):
        speed = rng.uniform(0.3, 1.0, shape)
        speed[rng.random(shape) < 0.3] = 0.0
        speed = ndimage.uniform_filter(speed, 2) * (speed > 0)
        if trial % 2:
            speed[shape[0] // 2] = 0.0  # a wall without a gap: half the grid is cut off
        goal = _free_point(rng, speed)
        options = {}
        if anisotropy > 1.0:
            cells = np.flatnonzero(speed.reshape(-1) > 0)
            options = dict(aniso_cells=cells, aniso_dual=eikonal.direction_metric_dual(
                speed.reshape(-1)[cells], rng.normal(size=(len(cells), len(shape))), anisotropy))
        dut = _planner(speed, goal, options, coarsening=3, h=1.0, budget=50)
        blocked = (speed <= 0).reshape(-1)
        shape3 = eikonal.shape3_of(shape)
        for _ in range(8):
            start = _free_point(rng, speed)
            if _connected(speed, start, goal):
                plan = dut.plan(start)
                n_paths += 1
                np.testing.assert_array_equal(plan.path[0], start)
                np.testing.assert_array_equal(plan.path[-1], goal)
                assert not _path_enters_blocked(plan.path, speed)
                padded = np.zeros((len(plan.path), 3))
                padded[:, : len(shape)] = plan.path
                assert all(segment_clear(p, q, blocked, shape3, 0.5) for p, q in zip(padded[:-1], padded[1:]))
            else:
                n_none += 1
                with pytest.raises(mut.NoPath, match="not connected"):
                    dut.plan(start)
    assert n_paths > 10 and n_none > 3


def test_a_start_with_no_path_is_refused_without_marching_the_goals_component():
    """Past its budget, an unconnected start used to march the goal's whole component (the
    exact wave over the whole grid) before it knew; the free cells' labels now tell at once."""
    speed = np.ones((40, 40, 40))
    speed[:, 19:21, :] = 0.0  # a wall across the grid: two components
    goal, far_side = np.array([5.0, 5.0, 5.0]), np.array([35.0, 35.0, 35.0])
    dut = _planner(speed, goal, {}, coarsening=4, h=1.0, budget=100)
    space = dut.space
    assert not space.connected(far_side, goal) and space.connected(np.array([5.0, 15.0, 35.0]), goal)
    with pytest.raises(mut.NoPath, match="not connected"):
        dut.plan(far_side)
    exact = dut._exact_wave
    assert exact is None or exact.accepted <= 100  # the budget's march at most, not the 30 k cells of the side
    assert dut.plan(np.array([5.0, 15.0, 35.0])).path.shape[1] == 3


def test_an_enclosed_goal_has_no_path():
    speed = np.ones((12, 12, 12))
    speed[4:9, 4:9, 4:9] = 0.0
    speed[5:8, 5:8, 5:8] = 1.0
    dut = _planner(speed, np.array([6.2, 6.0, 5.9]), {}, h=1.0, budget=10)
    with pytest.raises(mut.NoPath):
        dut.plan(np.array([1.0, 1.0, 1.0]))
    assert dut.plan(np.array([5.0, 7.0, 6.0])).path.shape[1] == 3
