"""Completeness and stability of planning: paths exist exactly when they should,
never enter obstacles, advance in even steps and always end on the goal."""

import numpy as np
import pytest
from scipy import ndimage

from fml_drake import FastMarchingLearner, Grid, NoPathError
from fml_drake.paths import time_parametrize
from _path_checks import assert_segments_clear


def _maze(rng, shape, door_probability):
    """Walls every 4th cell along each axis, each wall panel pierced by a one-cell
    door with the given probability."""
    obstacles = np.zeros(shape, dtype=bool)
    ndim = len(shape)
    for axis in range(ndim):
        for wall in range(4, shape[axis] - 1, 4):
            index = [slice(None)] * ndim
            index[axis] = wall
            obstacles[tuple(index)] = True
    # open doors: one cell in each wall panel between crossings
    for axis in range(ndim):
        for wall in range(4, shape[axis] - 1, 4):
            panels = [range(0, n, 4) for n in shape]
            panels[axis] = [wall]
            for corner in np.stack(np.meshgrid(*panels, indexing="ij"), -1).reshape(-1, ndim):
                if rng.random() > door_probability:
                    continue
                door = corner.copy()
                for other in range(ndim):
                    if other != axis:
                        door[other] = min(corner[other] + 1 + rng.integers(0, 3), shape[other] - 1)
                obstacles[tuple(door)] = False
    return obstacles


def _face_connected(free, a, b):
    labels, _ = ndimage.label(free)  # default structure: face neighbours only
    return labels[tuple(a)] == labels[tuple(b)] and labels[tuple(a)] > 0


@pytest.mark.parametrize("ndim, shape, trials, doors", [(2, (33, 29), 30, 0.55), (3, (17, 17, 13), 16, 0.2)])
def test_mazes_a_path_exists_exactly_when_the_cells_are_face_connected(ndim, shape, trials, doors):
    rng = np.random.default_rng(20240 + ndim)
    grid = Grid(np.zeros(ndim), np.asarray(shape, float), 1.0)
    found = missing = 0
    for _ in range(trials):
        obstacles = _maze(rng, shape, door_probability=doors)
        free_cells = np.argwhere(~obstacles)
        a, b = free_cells[rng.choice(len(free_cells), 2, replace=False)]
        start = grid.to_world(a + rng.uniform(-0.4, 0.4, ndim))[0]
        goal = grid.to_world(b + rng.uniform(-0.4, 0.4, ndim))[0]
        dut = FastMarchingLearner(grid, sat=0.25, aoi=3, obstacles=obstacles, auto_learning=False)
        if _face_connected(~obstacles, grid.cell_of(start)[0], grid.cell_of(goal)[0]):
            result = dut.plan(start, goal)
            found += 1
            assert_segments_clear(result.path, grid, obstacles)
            steps = np.linalg.norm(np.diff(result.path, axis=0), axis=1)
            assert steps.max() <= dut.config.step * grid.resolution * (1 + 1e-9), "a path jumps"
            np.testing.assert_array_equal(result.path[-1], goal)
            np.testing.assert_array_equal(result.path[0], start)
        else:
            with pytest.raises(NoPathError, match="cannot be reached"):
                dut.plan(start, goal)
            missing += 1
    assert found > 0 and missing > 0, "the seeded mazes must exercise both outcomes"


def test_two_hundred_random_starts_all_converge_to_the_goal():
    rng = np.random.default_rng(5)
    grid = Grid((0, 0), (1, 1), 0.01)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[30:45, 20:80] = True
    obstacles[60:70, 0:50] = True
    t = np.linspace(0, 1, 120)[:, None]
    demo = (1 - t) * np.array([0.1, 0.9]) + t * np.array([0.9, 0.1]) + 0.15 * np.sin(np.pi * t) * np.array([1, 1])
    demo = demo[~obstacles[tuple(grid.cell_of(demo).T)]]
    dut = FastMarchingLearner(grid, sat=0.2, aoi=4, obstacles=obstacles, auto_learning=False)
    dut.learn([demo])
    goal = np.array([0.9, 0.1])
    free = np.argwhere(~obstacles)
    starts = grid.to_world(free[rng.choice(len(free), 200, replace=False)] + rng.uniform(-0.45, 0.45, (200, 2)))
    for start in starts:
        result = dut.plan(start, goal)
        assert np.linalg.norm(result.path[-1] - goal) < 1e-12
        # the last step is no longer than a step: no jump onto the goal
        assert np.linalg.norm(result.path[-2] - goal) <= dut.config.step * grid.resolution * (1 + 1e-9)
        assert_segments_clear(result.path, grid, obstacles, f"the path from {start.tolist()}")


@pytest.mark.parametrize("ndim, options", [(2, {}), (3, {}), (2, {"anisotropy": 6.0})],
                         ids=["2d", "3d", "2d-direction-aware"])
def test_no_step_of_a_path_cuts_the_corner_of_a_scattered_obstacle(ndim, options):
    """Single obstacle cells scattered at random leave diagonal gaps that paths pass at a slant,
    where one step between two free points can cut an obstacle's corner (the points alone stay
    free; a descent that checked only where a step lands crossed obstacles on 4 of the 119 paths
    in 2-D, 9 of 120 in 3-D, 5 of 119 direction-aware). No segment of any path meets an obstacle
    cell, by the planner's exact test."""
    rng = np.random.default_rng(31)
    shape = (30, 30) if ndim == 2 else (12, 12, 12)
    grid = Grid(np.zeros(ndim), np.asarray(shape, float), 1.0)
    planned = 0
    for trial in range(12):
        obstacles = rng.random(shape) < 0.2
        labels, _ = ndimage.label(~obstacles)  # face connectivity, as the waves use
        free = np.argwhere(~obstacles)
        demo = grid.to_world(free[rng.choice(len(free), 2, replace=False)])
        dut = FastMarchingLearner(grid, sat=0.25, aoi=(0.0, 3.0)[trial % 2], obstacles=obstacles,
                                  auto_learning=False, **options).learn([demo])
        for _ in range(10):
            a, b = free[rng.choice(len(free), 2, replace=False)]
            if labels[tuple(a)] != labels[tuple(b)]:
                continue
            start = grid.to_world(a + rng.uniform(-0.45, 0.45, ndim))[0]
            goal = grid.to_world(b + rng.uniform(-0.45, 0.45, ndim))[0]
            result = dut.plan(start, goal)
            assert_segments_clear(result.path, grid, obstacles, f"the path {start.tolist()} -> {goal.tolist()}")
            planned += 1
    assert planned >= 100


def test_time_parametrisation_integrates_the_speed():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    times = time_parametrize(path, np.array([1.0, 1.0, 3.0]))
    # 1 m at 1 m/s, then 2 m at a mean of 2 m/s
    np.testing.assert_allclose(times, [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="positive"):
        time_parametrize(path, np.array([1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="one value per path point"):
        time_parametrize(path, np.array([1.0, 1.0]))


def _direction_at(cells, wave, theta, p, held):
    """The descent's interpolated direction at p (3,) with the corner directions ``held``."""
    from fml_drake.paths import _direction

    out, g, frac = np.empty(3), np.empty(3), np.empty(3)
    base, idx = np.empty(3, dtype=np.int64), np.empty(3, dtype=np.int64)
    found = _direction(wave.time, wave.state, theta, cells.speed, cells.shape3, cells.h, cells.has_stencils,
                       cells.kind, cells.aniso_of, cells.weights, cells.neighbours, cells.m, np.asarray(p, float),
                       out, g, base, frac, idx, held)
    return found, out


@pytest.mark.parametrize("anisotropy", [1.0, 4.0])
def test_directions_held_through_a_block_are_the_ones_computed_afresh(anisotropy):
    """The descent keeps a block's corner directions while it stays in the block: each
    direction it then gives equals, bit for bit, the one from nothing held, on walks that
    stay in a block, cross into the next and come back (3-D tube scene with a box, a wave
    stopped part way so some corners are not usable)."""
    from fml_drake.eikonal import Wave
    from fml_drake.paths import _held_directions

    rng = np.random.default_rng(77)
    grid = Grid((0, 0, 0), (0.3, 0.3, 0.2), 0.01)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[12:16, 10:20, :9] = True
    t = np.linspace(0, 1, 60)[:, None]
    demo = (1 - t) * np.array([0.03, 0.05, 0.05]) + t * np.array([0.27, 0.25, 0.12]) + \
        np.sin(np.pi * t) * np.array([0.0, 0.0, 0.06])
    learner = FastMarchingLearner(grid, sat=0.25, aoi=3, anisotropy=anisotropy, obstacles=obstacles,
                                  auto_learning=False).learn([demo])
    cells = learner._current_planner()._planning_map().cells
    wave = Wave(cells, grid.to_index(demo[-1])[0])
    wave.march(budget=int(0.6 * grid.size))  # a part-marched wave: some corners unusable
    theta = float(np.max(wave.known_time()[np.isfinite(wave.known_time())]))
    upper = np.asarray(grid.shape, float) - 1.0
    compared = found = 0
    for _ in range(300):
        held = _held_directions()
        p = rng.uniform(0, upper)
        for _ in range(12):  # a walk of small steps through the block and out of it
            p = np.clip(p + rng.normal(0, 0.3, 3), 0, upper)
            expected = _direction_at(cells, wave, theta, p, _held_directions())
            got = _direction_at(cells, wave, theta, p, held)
            assert got[0] == expected[0]
            np.testing.assert_array_equal(got[1], expected[1])
            compared += 1
            found += bool(got[0])
    assert 0.2 * compared < found < compared  # both kinds of point were met
