"""The planners keep their promises on random 2-D and 3-D mazes (hypothesis), and on the
cases that broke them: paths stay out of obstacle cells (exact cell traversal), a path
exists iff the start and the goal are face-connected, it ends exactly on the goal, and a
plan does not depend on what was planned before. The properties live in
``planning_properties`` and take the planner as a parameter."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fml_drake import FastMarchingLearner, Grid, NoPathError
from planning_properties import PLANNERS, Scene, check_scene, first_obstacle_crossing, planners_for

ISOTROPIC_AND_DIRECTIONAL = ["isotropic", "isotropic corridor", "direction-aware r1"]


def _assert_clean(path, start, goal, grid, obstacles):
    crossing = first_obstacle_crossing(path, grid, obstacles)
    assert crossing is None, f"segment {crossing[0]} crosses obstacle cell {crossing[1]}"
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)


# -- regressions: the seed block round the goal ------------------------------------------
@pytest.mark.parametrize("planner", ISOTROPIC_AND_DIRECTIONAL)
def test_a_path_near_the_goal_does_not_cut_through_an_obstacle_in_its_seed_block_2d(planner):
    grid = Grid((0, 0), (10, 10), 1.0)
    obstacles = np.zeros(grid.shape, bool)
    obstacles[5, 4] = True
    dut = FastMarchingLearner(grid, obstacles=obstacles, aoi=1, **PLANNERS[planner])
    dut.learn([np.array([[1.0, 1.0], [9.0, 9.0]])])
    start, goal = np.array([6.4, 4.8]), np.array([5.5, 5.05])
    path = dut.plan(start, goal=goal).path
    _assert_clean(path, start, goal, grid, obstacles)


@pytest.mark.parametrize("planner", ISOTROPIC_AND_DIRECTIONAL)
def test_a_path_near_the_goal_does_not_cut_through_an_obstacle_in_its_seed_block_3d(planner):
    grid = Grid((0, 0, 0), (8, 8, 8), 1.0)
    obstacles = np.zeros(grid.shape, bool)
    obstacles[5, 4, 4] = True
    dut = FastMarchingLearner(grid, obstacles=obstacles, aoi=1, **PLANNERS[planner])
    dut.learn([np.array([[1.0, 1.0, 1.0], [7.0, 7.0, 7.0]])])
    start, goal = np.array([6.4, 4.8, 4.6]), np.array([5.5, 5.05, 4.9])
    path = dut.plan(start, goal=goal).path
    _assert_clean(path, start, goal, grid, obstacles)


@pytest.mark.parametrize("planner", ISOTROPIC_AND_DIRECTIONAL)
@pytest.mark.parametrize("ndim", [2, 3])
def test_a_goal_walled_in_on_every_face_cannot_be_reached(planner, ndim):
    grid = Grid(np.zeros(ndim), np.full(ndim, 9.0), 1.0)
    obstacles = np.zeros(grid.shape, bool)
    centre = np.full(ndim, 5)
    for axis in range(ndim):
        for side in (-1, 1):
            wall = centre.copy()
            wall[axis] += side
            obstacles[tuple(wall)] = True  # the diagonal cells stay free
    dut = FastMarchingLearner(grid, obstacles=obstacles, aoi=1, **PLANNERS[planner])
    dut.learn([np.array([np.full(ndim, 1.0), np.full(ndim, 8.0)])])
    with pytest.raises(NoPathError, match="cannot be reached"):
        dut.plan(np.full(ndim, 1.5), goal=np.full(ndim, 5.5))
    with pytest.raises(NoPathError, match="cannot be reached"):
        dut.plan(np.full(ndim, 6.5), goal=np.full(ndim, 5.5))  # a diagonal neighbour


# -- regressions: direction-aware descent ---------------------------------------------------
def _scene(lower, upper, resolution, obstacle_cells, demonstrations, options):
    grid = Grid(lower, upper, resolution)
    obstacles = np.zeros(grid.shape, bool)
    obstacles[tuple(np.asarray(obstacle_cells).T)] = True
    return grid, obstacles, [np.asarray(d, float) for d in demonstrations], options


@pytest.mark.parametrize("radius", [1, 2])
def test_direction_aware_steps_do_not_clip_an_obstacle_between_samples(radius):
    grid, obstacles, demos, options = _scene(
        (0.2, 1.2), (5.2, 5.2), 1.0, [[2, 1], [2, 2], [3, 0], [3, 1], [3, 3], [4, 0]],
        [[[0.95, 1.6233414266336672], [0.45, 1.4148085215957664], [3.7, 3.2409451686388913], [4.45, 3.2]],
         [[1.45, 5.197310585170424], [0.9485204281060724, 3.860382515798473], [1.4752050193532895, 3.053942630405798]]],
        dict(sat=0.5, aoi=0.0))
    dut = FastMarchingLearner(grid, obstacles=obstacles, anisotropy=6.0, stencil_radius=radius, **options)
    dut.learn(demos)
    # the path passes the corner of obstacle (2, 1); its samples every h/8 all missed the cell
    start, goal = np.array([1.5764849694589331, 4.2]), np.array([2.248732891520543, 2.1278293331270373])
    _assert_clean(dut.plan(start, goal).path, start, goal, grid, obstacles)


@pytest.mark.parametrize("radius", [1, 2])
def test_direction_aware_descent_does_not_get_stuck_beside_obstacles(radius):
    grid, obstacles, demos, options = _scene(
        (0.89, -1.82), (1.01, -1.64), 0.03, [[0, 4], [1, 2], [1, 4], [2, 0], [2, 1], [2, 4], [3, 4]],
        [[[0.9875, -1.7525], [0.987891070464717, -1.7658839621040736], [0.9247768259402367, -1.7239403624276535],
          [0.9789461989258852, -1.7526029476872744]],
         [[0.9005561036499806, -1.6446633468317464], [0.983401008730635, -1.6655610078842358]]],
        dict(sat=0.5, aoi=2.0))
    dut = FastMarchingLearner(grid, obstacles=obstacles, anisotropy=6.0, stencil_radius=radius, **options)
    dut.learn(demos)
    start, goal = np.array([1.0039201641328506, -1.73]), np.array([0.9389147889024684, -1.728339425191184])
    _assert_clean(dut.plan(start, goal).path, start, goal, grid, obstacles)


def test_the_isotropic_descent_does_not_cycle_beside_an_obstacle_corner():
    # a gradient step into the corner beside obstacle (1, 4) lowered the interpolated T
    # (the blocked corner left out) but climbed to a higher cell; the fallback went back,
    # and the two alternated until the step cap (found by benchmarks/fuzz_core.py)
    grid, obstacles, demos, options = _scene(
        (-1.88, -1.83), (6.12, 7.17), 1.0,
        [[0, 0], [0, 8], [1, 4], [2, 0], [3, 0], [3, 2], [3, 7], [4, 6], [5, 0], [5, 1], [5, 2], [5, 3], [5, 4],
         [5, 5], [5, 6], [5, 7], [5, 8], [6, 1], [7, 3]],
        [[[-1.7733005185538424, 3.822535722089208], [5.458956057759615, 0.41999999999999993]]],
        dict(sat=0.1, aoi=1.0))
    dut = FastMarchingLearner(grid, obstacles=obstacles, **options).learn(demos)
    start, goal = np.array([2.750821966882496, 1.92]), np.array([-0.4748407445565819, 3.7447429287191776])
    _assert_clean(dut.plan(start, goal).path, start, goal, grid, obstacles)


# -- regressions: history independence ------------------------------------------------------
def test_a_plan_does_not_depend_on_the_queries_before_it_nor_on_save_and_load(tmp_path):
    grid = Grid((0, 0), (5, 5), 1.0)

    def learner():
        return FastMarchingLearner(grid, sat=0.25, aoi=1).learn([np.array([[2.0, 4.0], [0.7, 1.7]])])

    goal, a, b = (4.1, 4.5), (2.0, 4.2), (0.3, 3.8)
    alone = learner().plan(b, goal).path
    dut = learner()
    dut.plan(a, goal)
    after = dut.plan(b, goal).path
    np.testing.assert_array_equal(after, alone)
    dut.save(tmp_path / "e.npz")
    np.testing.assert_array_equal(FastMarchingLearner.load(tmp_path / "e.npz").plan(b, goal).path,
                                  alone)
    # and the path is the one the fully marched wave gives
    full = learner()
    full.arrival_time_field(goal)
    np.testing.assert_array_equal(full.plan(b, goal).path, alone)


# -- properties on random mazes (hypothesis) ------------------------------------------------
@st.composite
def scenes(draw, ndim: int):
    shape = tuple(draw(st.integers(3, 10 if ndim == 2 else 6)) for _ in range(ndim))
    size = int(np.prod(shape))
    obstacles = np.array(draw(st.lists(st.booleans(), min_size=size, max_size=size)), bool).reshape(shape)
    if obstacles.all():
        obstacles[(0,) * ndim] = False
    resolution = draw(st.sampled_from([1.0, 0.1, 0.03]))
    lower = np.array([draw(st.sampled_from([0.0, -1.37, 2.5])) for _ in range(ndim)])
    grid = Grid(lower, lower + np.asarray(shape) * resolution, resolution)
    free = np.argwhere(~obstacles)
    offset = st.one_of(st.sampled_from([0.0, 0.25, 0.5, 0.75]), st.floats(0.0, 0.999))

    def point():
        for _ in range(5):
            cell = free[draw(st.integers(0, len(free) - 1))]
            p = grid.lower + (cell + np.array([draw(offset) for _ in range(ndim)])) * resolution
            if not obstacles[tuple(grid.cell_of(p)[0])]:
                return p
        return grid.lower + (free[0] + 0.5) * resolution

    demonstrations = []
    for _ in range(draw(st.integers(1, 2))):
        demo = np.array([point() for _ in range(draw(st.integers(2, 4)))])
        if np.all(demo == demo[0]):
            demo[-1] = np.minimum(demo[0] + 0.5 * resolution, grid.upper)
        demonstrations.append(demo)
    queries = [(point(), point()) for _ in range(2)]
    options = {"sat": draw(st.sampled_from([0.1, 0.25, 0.5])), "aoi": draw(st.sampled_from([0.0, 1.0, 2.0])),
               "auto_learning": False}
    return Scene(grid, obstacles, demonstrations, queries, options)


_SETTINGS = dict(derandomize=True, deadline=None, database=None, print_blob=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.mark.parametrize("planner", planners_for(2))
@settings(max_examples=20, **_SETTINGS)
@given(scene=scenes(2))
def test_planners_keep_their_promises_on_random_2d_mazes(planner, scene):
    assert check_scene(scene, planner) == []


@pytest.mark.parametrize("planner", planners_for(3))
@settings(max_examples=12, **_SETTINGS)
@given(scene=scenes(3))
def test_planners_keep_their_promises_on_random_3d_mazes(planner, scene):
    assert check_scene(scene, planner) == []


@pytest.mark.slow
@pytest.mark.parametrize("ndim", [2, 3])
@settings(max_examples=150, **_SETTINGS)
@given(data=st.data())
def test_planners_keep_their_promises_on_many_random_mazes(ndim, data):
    scene = data.draw(scenes(ndim))
    for planner in planners_for(ndim):
        assert check_scene(scene, planner) == []
