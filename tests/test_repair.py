"""Repairing a goal's wave after obstacles change (fml_drake.repair): the repaired march is the
fresh march on the changed map, bit for bit, and a learner whose dynamic obstacles are added,
moved and removed plans what a new learner with the same obstacles plans."""

import numpy as np
import pytest
from scipy.spatial.distance import directed_hausdorff

from fml_drake import FastMarchingLearner, Grid, eikonal
from fml_drake import repair as mut
from fml_drake.eikonal import CLOSED, FAR, Wave, direction_metric_dual
from fml_drake.paths import NoPathError
from fml_drake.planners import BoundedPlanner
from fml_drake.planners import replanning_options


def _template(cells):
    return np.where(cells.blocked, np.int8(CLOSED), np.int8(FAR))


def _cell_map(speed, anisotropy, rng_tangents):
    """The map of ``speed`` (h = 0.1), direction-aware on the free cells of a slab when a > 1."""
    if anisotropy <= 1.0:
        return eikonal.cell_map(speed, 0.1)
    band = np.zeros(speed.shape, dtype=bool)
    band[tuple(slice(n // 4, 3 * n // 4) for n in speed.shape)] = True
    cells = np.flatnonzero((band & (speed > 0)).reshape(-1))
    tangents = rng_tangents[cells]
    dual = direction_metric_dual(speed.reshape(-1)[cells], tangents, anisotropy)
    return eikonal.cell_map(speed, 0.1, cells, dual)


def _random_block(rng, shape):
    lo = np.array([rng.integers(2, n - 6) for n in shape])
    size = np.array([rng.integers(2, 5) for _ in shape])
    return tuple(slice(a, a + s) for a, s in zip(lo, size))


CASES = [(2, 1.0), (2, 4.0), (3, 1.0), (3, 4.0)]


@pytest.mark.parametrize("ndim,anisotropy", CASES)
def test_a_repaired_wave_resumes_as_the_fresh_march_bit_for_bit(ndim, anisotropy):
    rng = np.random.default_rng(26 + ndim + int(anisotropy))
    shape = (40, 36) if ndim == 2 else (18, 16, 17)
    base = rng.uniform(0.3, 1.0, shape)
    tangents = rng.normal(size=(base.size, ndim))
    seed = np.array([n * 0.15 + 0.37 for n in shape])
    speed = base.copy()
    cells = _cell_map(speed, anisotropy, tangents)
    wave = Wave(cells, seed)
    wave.march(budget=base.size // 3)  # stopped part of the way, as a budgeted exact wave is
    blocks = []
    repaired = 0
    for step in range(8):
        # add a block, move one, remove one, or slow a patch (Eq. 7 round a block)
        action = rng.integers(4) if blocks else 0
        if action == 0:
            blocks.append(_random_block(rng, shape))
        elif action == 1:
            blocks[-1] = tuple(slice(s.start + 1, s.stop + 1) if s.stop + 1 < n else s
                               for s, n in zip(blocks[-1], shape))
        elif action == 2:
            blocks.pop(int(rng.integers(len(blocks))))
        speed = base.copy()
        if action == 3:
            patch = _random_block(rng, shape)
            speed[patch] *= 0.5
        for block in blocks:
            speed[block] = 0.0
        new = _cell_map(speed, anisotropy, tangents)
        fresh = Wave(new, seed)
        if fresh.n_seeded != wave.n_seeded or not np.array_equal(fresh.seeds(), wave.seeds()):
            # the seeding changed: the repair must refuse, and leave the wave as it was
            before = wave.known_time()
            assert mut.repair_wave(wave, new, _template(new), mut.changed_cells(wave.cells, new)) is None
            assert np.array_equal(wave.known_time(), before)
            wave = fresh
            continue
        stats = mut.repair_wave(wave, new, _template(new), mut.changed_cells(wave.cells, new))
        if stats is None:
            wave = fresh
            continue
        repaired += 1
        # the repaired wave is the fresh march part of the way: on from there, both stop alike
        assert wave.accepted == stats.kept - wave.n_seeded
        budget = wave.accepted + int(rng.integers(1, base.size // 2))
        assert wave.march(budget=budget)[0] == fresh.march(budget=budget)[0]
        assert wave.accepted == fresh.accepted
        assert np.array_equal(wave.known_time(), fresh.known_time())
        fresh.march()
        wave.march()
        assert np.array_equal(wave.known_time(), fresh.known_time())
        assert np.array_equal(wave.state, fresh.state)
        wave.march(budget=int(rng.integers(1, base.size)))  # the next change finds it wherever it is
    assert repaired >= 4


def test_a_change_beside_the_goal_is_refused_and_leaves_the_wave():
    speed = np.ones((20, 20))
    cells = eikonal.cell_map(speed, 0.1)
    wave = Wave(cells, np.array([10.3, 10.6]))
    wave.march()
    before = wave.known_time().copy()
    changed = speed.copy()
    changed[11, 11] = 0.0
    new = eikonal.cell_map(changed, 0.1)
    assert mut.repair_wave(wave, new, _template(new), mut.changed_cells(cells, new)) is None
    assert np.array_equal(wave.known_time(), before) and wave.cells is cells


def test_nothing_changed_keeps_every_accepted_cell():
    speed = np.random.default_rng(3).uniform(0.2, 1.0, (25, 25))
    cells = eikonal.cell_map(speed, 0.1)
    wave = Wave(cells, np.array([4.2, 5.5]))
    wave.march()
    before = wave.known_time().copy()
    stats = mut.repair_wave(wave, cells, _template(cells), mut.changed_cells(cells, cells))
    assert stats.cut == np.inf and stats.kept == np.isfinite(before).sum() and stats.front == 0
    assert np.array_equal(wave.known_time(), before)


def test_changed_cells_and_repair_refuse_other_grids():
    a = eikonal.cell_map(np.ones((10, 10)), 0.1)
    b = eikonal.cell_map(np.ones((10, 11)), 0.1)
    with pytest.raises(ValueError, match="same grid"):
        mut.changed_cells(a, b)
    wave = Wave(a, np.array([2.0, 2.0]))
    with pytest.raises(ValueError, match="template must be a flat state of 100 cells"):
        mut.repair_wave(wave, a, np.zeros(7, np.int8), np.zeros(0, np.int64))


# -- the learner ---------------------------------------------------------------------------------------
def _demos(ndim, rng):
    t = np.linspace(0.0, 1.0, 60)[:, None]
    if ndim == 2:
        s, g, m = np.array([0.1, 0.12]), np.array([0.85, 0.8]), np.array([0.45, 0.55])
    else:
        s, g, m = np.array([0.1, 0.1, 0.15]), np.array([0.5, 0.48, 0.2]), np.array([0.3, 0.32, 0.4])
    return [(1 - t) ** 2 * (s + rng.normal(0, 0.01, ndim)) + 2 * t * (1 - t) * (m + rng.normal(0, 0.01, ndim))
            + t ** 2 * g for _ in range(3)]


def _scene(ndim):
    if ndim == 2:
        grid = Grid((0.0, 0.0), (1.0, 1.0), 0.01)  # 100²
        static = np.zeros(grid.shape, dtype=bool)
        static[70:74, 10:40] = True
    else:
        grid = Grid((0.0, 0.0, 0.0), (0.6, 0.6, 0.6), 0.015)  # 40³
        static = np.zeros(grid.shape, dtype=bool)
        static[:, :, :2] = True  # a table top
    return grid, static


def _learner(grid, demos, anisotropy, obstacles):
    return FastMarchingLearner(grid, obstacles=obstacles, sat=0.25, aoi=3.0, anisotropy=anisotropy,
                               auto_learning=False).learn(demos)


def _block_cells(grid, centre, size):
    mask = np.zeros(grid.shape, dtype=bool)
    lo = np.maximum(np.floor((np.asarray(centre) - np.asarray(size) / 2 - grid.lower) / grid.resolution), 0)
    hi = np.ceil((np.asarray(centre) + np.asarray(size) / 2 - grid.lower) / grid.resolution)
    mask[tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))] = True
    return mask


# 2-D direction-aware FML plans by the semi-Lagrangian solver, made anew after a change (and slow
# here); the repair's 2-D direction-aware march is the wave test's
@pytest.mark.parametrize("ndim,anisotropy,planning", [(2, 1.0, "default"), (3, 1.0, "default"), (3, 4.0, "default"),
                                                      (3, 1.0, "region off"), (3, 4.0, "region off"),
                                                      (3, 1.0, "replanning"), (3, 4.0, "replanning")])
def test_moving_blocks_replan_as_a_new_learner_bit_for_bit(ndim, anisotropy, planning):
    """Region off (``set_planning(region_budget=0)``): the goal's exact wave is the one repaired;
    "replanning": ``replanning_options``, as the station plans (region off, finer coarse blocks,
    a smaller exact budget)."""
    rng = np.random.default_rng(260 + 10 * ndim + int(anisotropy))
    grid, static = _scene(ndim)
    demos = _demos(ndim, rng)

    def make(obstacles):
        made = _learner(grid, demos, anisotropy, obstacles)
        if planning == "region off":
            made.set_planning(region_budget=0)
        elif planning == "replanning":
            made.set_planning(**replanning_options(grid.shape))
        return made

    dut = make(static)
    goal = dut.default_goal
    starts = [demos[0][0], demos[1][len(demos[1]) // 4]]
    dut.plan(starts[0])
    path = demos[0]
    blocks = []  # (centre, size) of each dynamic block
    repaired = 0
    for step in range(7):
        action = rng.integers(3) if blocks else 0
        if action == 0 or len(blocks) == 0:  # a block across the demonstrations
            centre = path[int(rng.integers(15, 40))] + rng.normal(0, 0.02, ndim)
            blocks.append((centre, rng.uniform(0.04, 0.10, ndim)))
        elif action == 1:  # moved by 1-2 cells
            centre, size = blocks[-1]
            blocks[-1] = (centre + rng.choice([-2, -1, 1, 2], ndim) * grid.resolution, size)
        else:
            blocks.pop(int(rng.integers(len(blocks))))
        mask = np.zeros(grid.shape, dtype=bool)
        for centre, size in blocks:
            mask |= _block_cells(grid, centre, size)
        mask &= ~static
        for point in [goal] + starts:
            mask[tuple(grid.cell_of(point)[0])] = False
        dut.set_dynamic_obstacles(mask)
        fresh = make(static | mask)
        assert np.array_equal(dut.velocity_map, fresh.velocity_map)
        assert np.array_equal(dut.obstacles, fresh.obstacles)
        start = starts[step % 2]
        if not (dut.velocity_map[tuple(grid.cell_of(start)[0])] > 0):
            continue
        mine, theirs = dut.plan(start), fresh.plan(start)
        assert np.array_equal(mine.path, theirs.path), f"step {step}"
        assert mine.arrival_time == theirs.arrival_time
        planner = dut._current_planner()
        assert isinstance(planner, BoundedPlanner)
        repaired += bool(planner._goal_planner(goal).last_repair)
    assert repaired >= 3
    dut.set_dynamic_obstacles(np.zeros(grid.shape, dtype=bool))  # every block removed
    fresh = make(static)
    assert np.array_equal(dut.velocity_map, fresh.velocity_map)
    assert np.array_equal(dut.plan(starts[0]).path, fresh.plan(starts[0]).path)


def test_taught_and_added_obstacles_and_the_experience_stay():
    rng = np.random.default_rng(7)
    grid, static = _scene(2)
    demos = _demos(2, rng)
    dut = _learner(grid, demos, 1.0, static)
    added = np.zeros(grid.shape, dtype=bool)
    added[20:24, 60:80] = True
    dut.add_obstacles(added)
    block = _block_cells(grid, demos[0][30], (0.06, 0.06))
    dut.set_dynamic_obstacles(block)
    assert np.array_equal(dut.dynamic_obstacles, block)
    assert np.array_equal(dut.obstacles, static | added | block)
    dut.learn(demos)  # relearning keeps the dynamic set, and the others
    assert np.array_equal(dut.dynamic_obstacles, block)
    dut.set_dynamic_obstacles(np.zeros(grid.shape, dtype=bool))
    assert np.array_equal(dut.obstacles, static | added) and not dut.dynamic_obstacles.any()
    fresh = _learner(grid, demos, 1.0, static | added)
    assert np.array_equal(dut.velocity_map, fresh.velocity_map)
    assert len(dut.experience) == len(demos)


def test_a_static_obstacle_over_a_dynamic_cell_stays_when_the_dynamic_set_moves():
    grid, static = _scene(2)
    dut = _learner(grid, _demos(2, np.random.default_rng(8)), 1.0, static)
    block = np.zeros(grid.shape, dtype=bool)
    block[40:45, 40:45] = True
    dut.set_dynamic_obstacles(block)
    dut.add_obstacles(block)
    dut.set_dynamic_obstacles(np.zeros(grid.shape, dtype=bool))
    assert dut.obstacles[40:45, 40:45].all()


def test_bad_dynamic_masks_are_refused_and_change_nothing():
    grid, static = _scene(2)
    demos = _demos(2, np.random.default_rng(9))
    dut = _learner(grid, demos, 1.0, static)
    dut.plan(demos[0][0])
    speed = np.array(dut.velocity_map)
    with pytest.raises(ValueError, match=r"dynamic obstacle mask must have shape|shape"):
        dut.set_dynamic_obstacles(np.zeros((10, 10), dtype=bool))
    with pytest.raises(ValueError, match="boolean"):
        dut.set_dynamic_obstacles(np.full(grid.shape, 0.5))
    with pytest.raises(TypeError, match="bool array"):
        dut.set_dynamic_obstacles(None)
    over_goal = _block_cells(grid, dut.default_goal, (0.05, 0.05))
    with pytest.raises(ValueError, match="covers the default goal"):
        dut.set_dynamic_obstacles(over_goal)
    other_goal = np.array([0.5, 0.9])
    dut.plan(demos[0][0], goal=other_goal)
    with pytest.raises(ValueError, match="covers the goal planned for"):
        dut.set_dynamic_obstacles(_block_cells(grid, other_goal, (0.03, 0.03)))
    assert np.array_equal(dut.velocity_map, speed) and not dut.dynamic_obstacles.any()


@pytest.mark.parametrize("ndim", [2, 3])
def test_a_map_made_from_the_previous_one_equals_a_new_one(ndim):
    rng = np.random.default_rng(40 + ndim)
    shape = (40, 36) if ndim == 2 else (18, 16, 17)
    speed = rng.uniform(0.3, 1.0, shape)
    tangents = rng.normal(size=(speed.size, ndim))
    old = _cell_map(speed, 4.0, tangents)
    changed = speed.copy()
    changed[_random_block(rng, shape)] = 0.0
    changed[_random_block(rng, shape)] *= 0.7
    band = np.zeros(shape, dtype=bool)
    band[tuple(slice(n // 4, 3 * n // 4) for n in shape)] = True
    cells = np.flatnonzero((band & (changed > 0)).reshape(-1))
    dual = direction_metric_dual(changed.reshape(-1)[cells], tangents[cells], 4.0)
    reused = eikonal.cell_map(changed, 0.1, cells, dual, previous=old)
    new = eikonal.cell_map(changed, 0.1, cells, dual)
    for name in new._fields:
        assert np.array_equal(getattr(reused, name), getattr(new, name)), name
    rebuilt = eikonal._rows_to_build(old, cells, changed.reshape(-1), changed.reshape(-1) <= 0, old.shape3)
    assert 0 < rebuilt.size < cells.size


def test_a_planning_map_made_from_the_previous_one_equals_a_new_one_over_a_chain_of_changes():
    """Fine cells, coarse guide and fastest speed equal a new map's bit for bit after each of a
    chain of changes (each map made from the one before), and the stencil reach it carries
    bounds the map's own."""
    from fml_drake.planning import PlanningMap, coarse_speed_map

    rng = np.random.default_rng(47)
    shape = (21, 19, 20)
    speed = rng.uniform(0.3, 1.0, shape)
    tangents = rng.normal(size=(speed.size, 3))
    band = np.zeros(shape, dtype=bool)
    band[4:17, 3:16, 4:17] = True

    def planning_map(values, previous=None):
        cells = np.flatnonzero((band & (values > 0)).reshape(-1))
        dual = direction_metric_dual(values.reshape(-1)[cells], tangents[cells], 4.0)
        return PlanningMap(values, 0.1, aniso_cells=cells, aniso_dual=dual, coarsening=3, experience=band,
                           previous=previous)

    previous = planning_map(speed)
    for step in range(4):
        changed = speed.copy()
        changed[_random_block(rng, shape)] = 0.0
        changed[_random_block(rng, shape)] *= 0.8
        reused, new = planning_map(changed, previous), planning_map(changed)
        for name in new.cells._fields:
            assert np.array_equal(getattr(reused.cells, name), getattr(new.cells, name)), (step, name)
        assert np.array_equal(reused.coarse.speed, new.coarse.speed), step
        # the guide: each block at the largest speed of its cells, a direction-aware cell at its
        # largest speed (along its direction)
        cells = np.flatnonzero((band & (changed > 0)).reshape(-1))
        dual = direction_metric_dual(changed.reshape(-1)[cells], tangents[cells], 4.0)
        guide = changed.copy().reshape(-1)
        guide[cells] = np.maximum(guide[cells], np.sqrt(np.linalg.eigvalsh(dual)[:, -1]))
        assert np.array_equal(new.coarse.speed, coarse_speed_map(guide.reshape(shape), 3).reshape(-1))
        assert reused.fastest == new.fastest and np.array_equal(reused.region, new.region)
        assert reused.stencil_reach >= eikonal.stencil_reach(new.cells) == new.stencil_reach > 0
        previous = reused


def test_a_2d_planning_map_made_from_the_previous_one_has_a_new_ones_coarse_guide():
    """The guide's blocks holding a changed cell are made again, the others kept: in 2-D, with
    blocks cut short at the grid's edges, the guide equals a new map's after each change."""
    from fml_drake.planning import PlanningMap

    rng = np.random.default_rng(48)
    shape = (41, 38)
    speed = rng.uniform(0.3, 1.0, shape)
    previous = PlanningMap(speed, 0.1, coarsening=4)
    for step in range(5):
        changed = speed.copy()
        changed[_random_block(rng, shape)] = 0.0
        changed[_random_block(rng, shape)] *= 0.7
        reused, new = PlanningMap(changed, 0.1, coarsening=4, previous=previous), PlanningMap(changed, 0.1, coarsening=4)
        assert np.array_equal(reused.coarse.speed, new.coarse.speed), step
        assert np.array_equal(reused.coarse.blocked, new.coarse.blocked), step
        previous = reused


def test_the_coarse_goal_wave_is_repaired_and_marches_on_as_a_new_one():
    """After a change the goal's coarse wave is repaired, not marched anew: marched on to its end
    it equals a new planner's, state and values, and the plans are a new learner's."""
    rng = np.random.default_rng(53)
    grid, static = _scene(3)
    demos = _demos(3, rng)
    dut = _learner(grid, demos, 1.0, static)
    dut.set_planning(**{**replanning_options(grid.shape), "coarsening": 2, "exact_budget": 0})
    start = demos[0][0]
    dut.plan(start)
    mask = _block_cells(grid, demos[0][30], (0.06, 0.06, 0.09)) & ~static
    dut.set_dynamic_obstacles(mask)
    fresh = _learner(grid, demos, 1.0, static | mask)
    fresh.set_planning(**{**replanning_options(grid.shape), "coarsening": 2, "exact_budget": 0})
    assert np.array_equal(dut.plan(start).path, fresh.plan(start).path)
    mine = dut._current_planner()._goal_planner(dut.default_goal)
    theirs = fresh._current_planner()._goal_planner(fresh.default_goal)
    assert mine.last_repair["coarse"].kept > 0
    for wave in (mine._coarse_wave, theirs._coarse_wave):
        wave.march()
    assert np.array_equal(mine._coarse_wave.known_time(), theirs._coarse_wave.known_time())
    assert np.array_equal(mine._coarse_wave.state, theirs._coarse_wave.state)


def test_several_changes_between_two_plans_are_repaired_at_once():
    rng = np.random.default_rng(11)
    grid, static = _scene(3)
    demos = _demos(3, rng)
    dut = _learner(grid, demos, 4.0, static)
    start = demos[0][0]
    dut.plan(start)
    masks = [_block_cells(grid, demos[0][25 + 2 * i], (0.06, 0.06, 0.09)) & ~static for i in range(3)]
    for mask in masks:  # the map changes three times before the next plan
        dut.set_dynamic_obstacles(mask)
    fresh = _learner(grid, demos, 4.0, static | masks[-1])
    assert np.array_equal(dut.plan(start).path, fresh.plan(start).path)
    assert dut._current_planner()._goal_planner(dut.default_goal).last_repair


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_a_repaired_region_wave_is_marched_only_as_far_as_the_plans_need(anisotropy):
    """After a change between the arm and the goal, the repaired experience-region wave is marched
    on only until the arm's place is known; later plans from farther starts, off the experience
    (a continuation, which needs the whole region) and back near the goal still give the new
    learner's paths bit for bit."""
    rng = np.random.default_rng(27 + int(anisotropy))
    grid, static = _scene(3)
    demos = _demos(3, rng)

    def learner(obstacles):  # no exact wave: a start off the experience continues the region wave
        return FastMarchingLearner(grid, obstacles=obstacles, sat=0.25, aoi=3.0, anisotropy=anisotropy,
                                   auto_learning=False, exact_budget=0).learn(demos)

    dut = learner(static)
    goal = dut.default_goal
    dut.plan(demos[0][0])
    arm = demos[0][30]  # half way: the change at 45 of 60 lies between it and the goal
    dut.plan(arm)
    mask = _block_cells(grid, demos[0][45], (0.05, 0.05, 0.08)) & ~static
    dut.set_dynamic_obstacles(mask)
    fresh = learner(static | mask)
    mine, theirs = dut.plan(arm), fresh.plan(arm)
    assert np.array_equal(mine.path, theirs.path) and mine.arrival_time == theirs.arrival_time
    planner, reference = (learner._current_planner()._goal_planner(goal) for learner in (dut, fresh))

    def mode(goal_planner, start):  # the branch that served the query (asked again: nothing more is marched)
        return goal_planner.plan(grid.to_index(start)[0]).mode

    assert mode(planner, arm) == mode(reference, arm) == "experience"
    repaired = planner._region_wave
    assert planner._region_partial and "region" in planner.last_repair
    assert planner.last_repair["region"].kept < repaired.accepted < reference._region_wave.accepted
    off = demos[0][5] + np.array([0.0, 0.2, 0.1])  # well off the tube: a continuation of the whole region
    modes = []
    for start in (demos[0][0], demos[1][10], off, demos[2][55]):
        mine, theirs = dut.plan(start), fresh.plan(start)
        modes.append(mode(planner, start))
        assert modes[-1] == mode(reference, start)
        assert np.array_equal(mine.path, theirs.path) and mine.arrival_time == theirs.arrival_time
    assert "extended" in modes, modes
    assert not planner._region_partial  # marched to its end by then, as the new learner's is
    assert np.array_equal(repaired.known_time(), reference._region_wave.known_time())
    assert np.array_equal(repaired.state, reference._region_wave.state)


def test_set_planning_turns_the_region_off_keeps_the_map_and_refuses_what_shapes_it():
    """``set_planning(region_budget=0)``: starts far from the goal take their corridor instead of
    the experience region's wave, within a cell of the region's path; the map stays. An option
    that shapes the map, or a value out of range, is refused and nothing changes."""
    rng = np.random.default_rng(271)
    grid, static = _scene(3)
    demos = _demos(3, rng)
    dut = _learner(grid, demos, 1.0, static)
    dut.set_planning(exact_budget=0)  # (every start is past it: the region or the corridor serves)
    goal, start = dut.default_goal, demos[1][5]
    before = dut.velocity_map.copy()

    def mode():
        return dut._current_planner()._goal_planner(goal).plan(grid.to_index(start)[0]).mode

    region = dut.plan(start)
    assert mode() == "experience"
    dut.set_planning(region_budget=0)
    assert dut.config.region_budget == 0 and dut.config.exact_budget == 0
    corridor = dut.plan(start)
    assert mode() == "corridor"
    np.testing.assert_array_equal(dut.velocity_map, before)
    assert max(directed_hausdorff(region.path, corridor.path)[0],
               directed_hausdorff(corridor.path, region.path)[0]) <= grid.resolution
    with pytest.raises(TypeError, match="set_planning takes exact_budget.*got sat.*make a new learner"):
        dut.set_planning(sat=0.3)
    with pytest.raises(ValueError, match="region_budget"):
        dut.set_planning(region_budget=-1)
    assert dut.config.region_budget == 0 and dut.config.sat == 0.25
    np.testing.assert_array_equal(dut.plan(start).path, corridor.path)


def test_the_exact_wave_is_repaired_only_by_a_query_that_takes_the_exact_branch():
    """A kept exact wave is repaired on first use after the changes, from the map it was marched
    on: a query the corridor serves leaves it as it was, and a later query near the goal repairs
    it across both changes and plans as a new learner does, bit for bit."""
    rng = np.random.default_rng(281)
    grid, static = _scene(3)
    demos = _demos(3, rng)

    def make(obstacles):
        made = _learner(grid, demos, 1.0, obstacles)
        made.set_planning(region_budget=0, exact_budget=5_000)
        return made

    dut = make(static)
    goal = dut.default_goal
    near, far = demos[0][-10], demos[0][0]

    def planner():
        return dut._current_planner()._goal_planner(goal)

    def mode(point):
        return planner().plan(grid.to_index(point)[0]).mode

    dut.plan(near)
    assert mode(near) == "exact" and mode(far) == "corridor"
    masks = [_block_cells(grid, demos[0][20 + 6 * i], (0.05, 0.05, 0.08)) & ~static for i in range(2)]
    for mask in masks:  # twice before the next plan
        dut.set_dynamic_obstacles(mask)
    fresh = make(static | masks[-1])
    np.testing.assert_array_equal(dut.plan(far).path, fresh.plan(far).path)
    kept = planner()
    assert kept._exact_stale and "exact" not in kept.last_repair
    np.testing.assert_array_equal(dut.plan(near).path, fresh.plan(near).path)
    assert not kept._exact_stale and kept.last_repair["exact"].kept > 0


# -- copies whose planner starts from the learner's planning map (FastMarchingLearner.derived) -----
@pytest.mark.parametrize("ndim,anisotropy,planning", [(2, 1.0, "corridor"), (3, 1.0, "corridor"),
                                                      (3, 4.0, "corridor"), (3, 4.0, "replanning")])
def test_a_derived_copy_plans_as_a_deep_copy_given_the_same_obstacles_bit_for_bit(ndim, anisotropy, planning):
    """A chain of copies (each derived from the last, most before it plans), each with a block
    more, the learner changed after lending its map: every copy's map and plans are those of
    ``copy.deepcopy`` with the same planning options and obstacles, and the learner's own plans
    are those of a learner never lent from. "corridor": no exact wave, so the coarse guide made
    from the lent map's blocks shapes every path."""
    import copy

    options = {"corridor": {"region_budget": 0, "exact_budget": 0},
               "replanning": replanning_options(_scene(ndim)[0].shape)}[planning]
    rng = np.random.default_rng(290 + 10 * ndim + int(anisotropy))
    grid, static = _scene(ndim)
    demos = _demos(ndim, rng)
    base = _learner(grid, demos, anisotropy, static)
    untouched = copy.deepcopy(base)
    goal = base.default_goal
    starts = [demos[0][0], demos[1][len(demos[1]) // 4], demos[2][len(demos[2]) // 2]]
    parent, mask, copies = base, np.zeros(grid.shape, dtype=bool), []
    later = _block_cells(grid, demos[1][30], (0.06,) * ndim) & ~static
    for point in [goal] + starts:
        later[tuple(grid.cell_of(point)[0])] = False
    for step in range(4):
        block = _block_cells(grid, demos[step % 3][20 + 5 * step] + rng.normal(0, 0.02, ndim),
                             rng.uniform(0.04, 0.08, ndim)) & ~static
        for point in [goal] + starts:
            block[tuple(grid.cell_of(point)[0])] = False
        mask = mask | block
        dut = parent.derived(obstacles=block, **(options if step == 0 else {}))
        reference = copy.deepcopy(untouched)
        reference.set_planning(**options)
        reference.add_obstacles(mask)
        copies.append((dut, reference))
        if step == 1:  # the learner lent from changes after lending: its lent map keeps its values
            base.add_obstacles(later)
        if step == 2:
            dut.plan(starts[0])  # planned before it lends (its own map is lent then)
        parent = dut
    planned = 0
    for step, (dut, reference) in enumerate(copies):
        assert dut.config == reference.config
        np.testing.assert_array_equal(dut.velocity_map, reference.velocity_map)
        for start in starts:
            if not reference.velocity_map[tuple(grid.cell_of(start)[0])] > 0:
                continue
            mine, theirs = _outcome(dut, start), _outcome(reference, start)
            assert type(mine) is type(theirs) and mine[0] == theirs[0], (step, start)
            if mine[0] == "path":
                assert np.array_equal(mine[1], theirs[1]) and mine[2] == theirs[2], (step, start)
                planned += 1
    assert planned >= 6
    # the first copy is told the cells the learner took on after lending it its map, as dynamic
    # obstacles: its planner repairs from that map, which must still be the map before them
    first, reference = copies[0]
    first.set_dynamic_obstacles(later)
    reference.set_dynamic_obstacles(later)
    for start in starts:
        mine, theirs = _outcome(first, start), _outcome(reference, start)
        assert mine[0] == theirs[0] and (mine[0] != "path" or np.array_equal(mine[1], theirs[1])), start
    untouched.add_obstacles(later)
    np.testing.assert_array_equal(base.plan(starts[1]).path, untouched.plan(starts[1]).path)


def _outcome(learner, start):
    """("path", path, T) of a plan from ``start``, or ("no path", message)."""
    try:
        result = learner.plan(start)
    except NoPathError as refused:
        return ("no path", str(refused))
    return ("path", result.path, result.arrival_time)


def test_a_derived_copy_takes_the_learners_directions_and_leaves_it_unchanged():
    """The copy's planner works from the learner's map: the experience's directions are the
    learner's (not worked out again), and the learner's F and planner are as they were."""
    rng = np.random.default_rng(301)
    grid, static = _scene(3)
    demos = _demos(3, rng)
    base = _learner(grid, demos, 4.0, static)
    before = base.velocity_map.copy()
    first = base.plan(demos[0][0]).path
    lender = base._current_planner()
    block = _block_cells(grid, demos[0][30], (0.06, 0.06, 0.06)) & ~static
    dut = base.derived(obstacles=block, region_budget=0)
    assert dut.config.region_budget == 0 and base.config.region_budget != 0
    planner = dut._current_planner()
    assert planner._previous_space is lender._space and planner._tube_tangents is lender._tube_tangents
    dut.plan(demos[0][0])
    assert base._current_planner() is lender
    np.testing.assert_array_equal(base.velocity_map, before)
    np.testing.assert_array_equal(base.plan(demos[0][0]).path, first)
    with pytest.raises(ValueError, match="obstacle mask"):
        base.derived(obstacles=np.zeros((3, 3), dtype=bool))
    with pytest.raises(TypeError, match="set_planning takes"):
        base.derived(sat=0.3)
