"""Fast Marching Learning: Algorithm 1, auto-learning, obstacles, determinism, bad input."""

import numpy as np
import pytest

from fml_drake import FastMarchingLearner, Grid, NoPathError
from fml_drake.fm2 import fm2_velocity_map
from _path_checks import assert_segments_clear

GRID = Grid((0.0, 0.0), (1.0, 1.0), 0.01)


def _arc(start, end, bulge, n=150):
    t = np.linspace(0.0, 1.0, n)[:, None]
    start, end = np.asarray(start, float), np.asarray(end, float)
    normal = np.array([-(end - start)[1], (end - start)[0]])
    return (1 - t) * start + t * end + bulge * np.sin(np.pi * t) * normal


def _distance_to_polyline(points, polyline):
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", points[:, None] - a, ab) / np.einsum("kd,kd->k", ab, ab), 0, 1)
    nearest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


def test_velocity_map_follows_algorithm_1():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.3)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5).learn([demo])
    speed = dut.velocity_map
    assert speed.min() == pytest.approx(0.1) and speed.max() == pytest.approx(1.0)
    painted = GRID.rasterize(demo)
    # the tube is the painted cells dilated by a disc of radius aoi
    centres = GRID.cell_centers().reshape(-1, 2)
    distance = np.linalg.norm(
        (GRID.cell_of(centres)[:, None] - np.argwhere(painted)[None]).astype(float), axis=2).min(axis=1)
    np.testing.assert_array_equal(dut.tube.reshape(-1), distance <= 5)
    assert np.all(speed[~dut.tube] == pytest.approx(0.1))
    assert np.all(speed[dut.tube] > 0.1)


def test_one_demonstration_is_reproduced_inside_its_tube():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.3)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, auto_learning=False).learn([demo])
    result = dut.plan(demo[0])
    assert dut.tube[tuple(GRID.cell_of(result.path).T)].all()
    np.testing.assert_allclose(result.goal, demo[-1])
    assert result.kappa > 0.6


def test_several_demonstrations_merge_into_one_tube():
    from scipy import ndimage

    demos = [_arc((0.1, 0.5), (0.9, 0.5), b) for b in (0.28, 0.3, 0.32)]
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, auto_learning=False).learn(demos)
    _, components = ndimage.label(dut.tube)
    assert components == 1
    for demo in demos:
        result = dut.plan(demo[0])
        assert dut.tube[tuple(GRID.cell_of(result.path).T)].all()


def test_no_experience_gives_the_straight_line_in_free_space():
    dut = FastMarchingLearner(GRID, sat=0.25, aoi=5)
    start, goal = np.array([0.12, 0.2]), np.array([0.83, 0.71])
    result = dut.plan(start, goal)
    deviation = _distance_to_polyline(result.path, np.stack([start, goal]))
    # first-order arrival times bend the descent by less than a cell
    assert deviation.max() < GRID.resolution
    assert result.length == pytest.approx(np.linalg.norm(goal - start), rel=0.01)


def test_bigger_sat_gives_shorter_paths():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.4)
    lengths = []
    for sat in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9):
        dut = FastMarchingLearner(GRID, sat=sat, aoi=4, auto_learning=False).learn([demo])
        lengths.append(dut.plan(demo[0]).length)
    lengths = np.asarray(lengths)
    # While the path stays in the tube its length changes only by the descent's
    # discretisation (measured within 2e-4 of it); never longer by more than 1e-3.
    assert np.all(lengths[1:] <= lengths[:-1] * (1 + 1e-3)), lengths
    # once sat is high the path leaves the demonstration for the short cut
    assert lengths[-1] < 0.8 * lengths[0], lengths


def test_auto_learning_adds_a_path_and_the_update_equals_a_full_relearn():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.3)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, kappa_threshold=0.6).learn([demo])
    start = np.array([0.5, 0.08])
    first = dut.auto_learn(dut.plan(start))
    assert first.kappa < 0.6 and first.auto_learned
    assert dut.experience.auto_learned == [False, True]
    again = dut.auto_learn(dut.plan(start))
    assert again.kappa >= 0.6 and not again.auto_learned
    full = FastMarchingLearner(GRID, sat=0.1, aoi=5).learn(dut.experience.paths)
    np.testing.assert_array_equal(full.velocity_map, dut.velocity_map)
    np.testing.assert_array_equal(full.tube, dut.tube)


@pytest.mark.parametrize("depth_scale", ["tube", "max"])
@pytest.mark.parametrize("seed", range(4))
def test_incremental_update_equals_full_relearn_for_random_paths(seed, depth_scale):
    rng = np.random.default_rng(seed)
    grid = Grid((0, 0, 0), (0.4, 0.4, 0.3), 0.01)
    paths = [rng.uniform(0.02, 0.28, size=(rng.integers(2, 6), 3)) for _ in range(4)]
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[30:33, 5:35, 0:12] = True
    dut = FastMarchingLearner(grid, sat=0.25, aoi=rng.integers(1, 7), depth_scale=depth_scale,
                              obstacles=obstacles).learn(paths[:1])
    held = dut.velocity_map
    before = held.copy()
    for path in paths[1:]:
        dut.add_path(path, auto_learned=True)
    full = FastMarchingLearner(grid, sat=0.25, aoi=dut.config.aoi, depth_scale=depth_scale,
                               obstacles=obstacles).learn(paths)
    np.testing.assert_array_equal(full.velocity_map, dut.velocity_map)
    np.testing.assert_array_equal(held, before)  # a map handed out earlier is not changed under the caller


def _whole_grid_map(grid, paths, obstacles, sat, aoi, depth_scale="tube"):
    """F from Algorithm 1 and Eq. 7 with every distance transform over the whole grid."""
    from fml_drake.waves import distance_from

    painted = np.zeros(grid.shape, dtype=bool)
    for path in paths:
        grid.rasterize(path, out=painted)
    tube = distance_from(painted) <= aoi
    depth = distance_from(~tube).astype(np.float32)  # to the nearest cell outside
    scale = float(depth.max()) if depth_scale == "max" else aoi + 1.0
    speed = sat + (1 - sat) * np.minimum(depth.astype(np.float64) / scale, 1.0)
    if obstacles.any():
        field = np.minimum(distance_from(obstacles) / aoi, 1.0)
        speed = np.where(sat * field < sat, np.minimum(sat * field, speed), speed)
    return tube, speed


@pytest.mark.parametrize("depth_scale", ["tube", "max"])
@pytest.mark.parametrize("ndim", [2, 3])
def test_the_map_from_cropped_transforms_equals_the_whole_grid_one(ndim, depth_scale):
    rng = np.random.default_rng(ndim)
    grid = Grid(np.zeros(ndim), np.full(ndim, 0.6 if ndim == 2 else 0.3), 0.01)
    paths = [rng.uniform(0.05, 0.25, size=(4, ndim)) for _ in range(3)]
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[(slice(2, 5),) + (slice(None),) * (ndim - 1)] = True  # a wall at one side
    obstacles[(slice(20, 24),) * ndim] = True
    dut = FastMarchingLearner(grid, sat=0.2, aoi=4, depth_scale=depth_scale, obstacles=obstacles).learn(paths)
    tube, speed = _whole_grid_map(grid, paths, obstacles, 0.2, 4, depth_scale)
    np.testing.assert_array_equal(dut.tube, tube)
    np.testing.assert_array_equal(dut.velocity_map, speed)


@pytest.mark.parametrize("ndim", [2, 3])
def test_obstacles_added_one_by_one_give_the_map_of_all_of_them_at_once(ndim):
    rng = np.random.default_rng(10 + ndim)
    grid = Grid(np.zeros(ndim), np.full(ndim, 0.5 if ndim == 2 else 0.3), 0.01)
    paths = [rng.uniform(0.05, 0.25, size=(4, ndim)) for _ in range(2)]
    masks = []
    for _ in range(4):
        mask = np.zeros(grid.shape, dtype=bool)
        lo = rng.integers(0, np.asarray(grid.shape) - 4)
        mask[tuple(slice(a, a + int(rng.integers(1, 4))) for a in lo)] = True
        masks.append(mask)
    dut = FastMarchingLearner(grid, sat=0.25, aoi=3, obstacles=masks[0]).learn(paths)
    held = dut.velocity_map
    before = held.copy()
    for mask in masks[1:]:
        dut.add_obstacles(mask)
    dut.add_obstacles(masks[2])  # nothing new
    every = np.logical_or.reduce(masks)
    full = FastMarchingLearner(grid, sat=0.25, aoi=3, obstacles=every).learn(paths)
    np.testing.assert_array_equal(dut.obstacles, every)
    np.testing.assert_array_equal(dut.velocity_map, full.velocity_map)
    np.testing.assert_array_equal(held, before)  # a map handed out earlier is not changed under the caller


def test_obstacles_known_at_teaching_are_avoided_and_slow_the_map():
    obstacles = np.zeros(GRID.shape, dtype=bool)
    obstacles[45:55, 30:70] = True
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.35)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, obstacles=obstacles).learn([demo])
    assert np.all(dut.velocity_map[obstacles] == 0)
    expected_near = fm2_velocity_map(obstacles, aoi=5)
    near = (expected_near < 1) & ~obstacles  # within aoi cells: F rises from 0 to sat
    np.testing.assert_allclose(dut.velocity_map[near], 0.1 * expected_near[near])
    assert np.all(dut.velocity_map[near] < 0.1)
    result = dut.plan([0.2, 0.45])
    assert_segments_clear(result.path, GRID, obstacles)


def test_a_dynamic_obstacle_across_a_demonstration_is_avoided_and_learned_around():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.0)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, kappa_threshold=0.6).learn([demo])
    before = dut.plan(demo[0])
    box = np.zeros(GRID.shape, dtype=bool)
    box[30:70, 40:60] = True
    assert box[tuple(GRID.cell_of(before.path).T)].any(), "the demonstration must cross the box"
    dut.add_obstacles(box)
    after = dut.auto_learn(dut.plan(demo[0]))
    assert not box[tuple(GRID.cell_of(after.path).T)].any()
    assert after.auto_learned and after.kappa < 0.6
    assert dut.plan(demo[0]).kappa >= 0.6


def test_same_inputs_give_bit_identical_paths():
    demos = [_arc((0.1, 0.5), (0.9, 0.5), 0.3), _arc((0.15, 0.6), (0.9, 0.5), 0.2)]
    paths = []
    for _ in range(2):
        dut = FastMarchingLearner(GRID, sat=0.1, aoi=5).learn(demos)
        paths.append([dut.plan(s).path for s in ([0.3, 0.1], [0.05, 0.9], [0.5, 0.5])])
    for a, b in zip(*paths):
        np.testing.assert_array_equal(a, b)


def test_reversing_start_and_goal_reverses_the_path():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.3)
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, auto_learning=False).learn([demo])
    a, b = np.array([0.12, 0.45]), np.array([0.85, 0.55])
    forward = dut.plan(a, b).path
    backward = dut.plan(b, a).path[::-1]
    # discrete waves from opposite ends differ by first-order errors: within two cells
    assert _distance_to_polyline(forward, backward).max() < 2 * GRID.resolution
    assert _distance_to_polyline(backward, forward).max() < 2 * GRID.resolution


def _state(learner):
    return (learner.velocity_map.copy(), len(learner.experience), learner.obstacles.copy())


def _assert_unchanged(learner, state):
    np.testing.assert_array_equal(learner.velocity_map, state[0])
    assert len(learner.experience) == state[1]
    np.testing.assert_array_equal(learner.obstacles, state[2])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda d: d.learn([np.array([[0.1, np.nan], [0.2, 0.2]])]), "NaN"),
        (lambda d: d.learn([np.array([[0.1, 0.1], [1.2, 0.2]])]), "outside the grid"),
        (lambda d: d.learn([np.zeros((0, 2))]), "empty"),
        (lambda d: d.learn([np.array([[0.1, 0.1]])]), "single point"),
        (lambda d: d.learn([np.array([[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]])]), r"shape \(n, 2\)"),
        (lambda d: d.plan([0.5, np.inf]), "NaN or infinite"),
        (lambda d: d.plan([1.5, 0.5]), "outside the grid"),
        (lambda d: d.plan([0.5, 0.5]), "inside an obstacle"),
        (lambda d: d.plan([0.1, 0.1], goal=[0.5, 0.5]), "goal .* inside an obstacle"),
        (lambda d: d.plan([0.1, 0.1, 0.1]), r"shape \(2,\)"),
        (lambda d: d.add_obstacles(np.zeros((10, 10), bool)), "grid's shape"),
        (lambda d: d.add_path(np.array([[0.1, 0.1]])), "single point"),
    ],
)
def test_bad_input_raises_a_named_error_and_changes_nothing(call, match):
    obstacles = np.zeros(GRID.shape, dtype=bool)
    obstacles[48:52, 48:52] = True
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, obstacles=obstacles)
    dut.learn([_arc((0.1, 0.2), (0.9, 0.2), 0.1)])
    state = _state(dut)
    with pytest.raises(ValueError, match=match):
        call(dut)
    _assert_unchanged(dut, state)


def test_an_unreachable_goal_raises_no_path_error_and_changes_nothing():
    obstacles = np.zeros(GRID.shape, dtype=bool)
    obstacles[40:60, 40] = obstacles[40:60, 60] = obstacles[40, 40:61] = obstacles[60, 40:61] = True
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5, obstacles=obstacles).learn([_arc((0.1, 0.2), (0.9, 0.2), 0.1)])
    state = _state(dut)
    with pytest.raises(NoPathError, match="cannot be reached"):
        dut.plan([0.5, 0.5])
    _assert_unchanged(dut, state)


def test_follow_the_demonstrations_speed():
    demo = _arc((0.1, 0.5), (0.9, 0.5), 0.0, n=101)
    times = np.linspace(0, 4.0, 101) ** 1.0  # 0.8 m in 4 s: 0.2 m/s
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=5).learn([demo], times=[times])
    result = dut.plan(demo[0])
    duration = dut.trajectory(result.path, max_speed=1.0, follow="demonstrations")[-1]
    assert duration == pytest.approx(result.length / 0.2, rel=0.01)
    fast = dut.trajectory(result.path, max_speed=0.5)
    assert fast[-1] == pytest.approx(result.length / 0.5, rel=0.05)  # F ~ 1 along the tube
