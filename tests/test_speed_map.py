"""The speed map's windowed transforms, stamped tubes and obstacle pieces give the maps of
whole-grid Euclidean distance transforms bit for bit, on random 2-D and 3-D inputs
(hypothesis, derandomised), from scratch and through incremental updates."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fml_drake import speed_map as mut
from fml_drake.fm2 import apply_obstacles
from fml_drake.waves import distance_from

SETTINGS = settings(max_examples=60, derandomize=True, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def _boxes(draw):
    ndim = draw(st.sampled_from([1, 2, 3]))
    shape = tuple(draw(st.integers(1, 14 if ndim == 3 else 30)) for _ in range(ndim))
    density = draw(st.sampled_from([0.02, 0.2, 0.6, 0.95, 1.0]))
    seed = draw(st.integers(0, 2**31 - 1))
    inside = np.random.default_rng(seed).random(shape) < density
    lo = np.array([draw(st.integers(0, n - 1)) for n in shape])
    hi = np.array([draw(st.integers(int(a) + 1, n)) for a, n in zip(lo, shape)])
    window = draw(st.integers(1, 9))
    return inside, (lo, hi), window


@SETTINGS
@given(_boxes())
def test_the_capped_distance_is_the_exact_transform_up_to_its_window(case):
    inside, (lo, hi), window = case
    box = tuple(slice(a, b) for a, b in zip(lo, hi))
    got = mut._capped_distance(inside, (lo, hi), window)
    assert got.dtype == np.float32 and got.shape == tuple(hi - lo)
    if inside.all():
        exact = np.full(inside.shape, np.inf)
    else:
        exact = distance_from(~inside).astype(np.float32)
    exact = exact[box]
    held = exact > window
    np.testing.assert_array_equal(got[~held], exact[~held])
    np.testing.assert_array_equal(got[held], np.float32(window + 1))


def _random_mask(rng, ndim, largest, densities):
    """A random bool array of ``ndim`` axes shorter than ``largest``, one of ``densities`` full, never empty."""
    shape = tuple(int(n) for n in rng.integers(1, largest, ndim))
    mask = rng.random(shape) < rng.choice(densities)
    if not mask.any():
        mask[tuple(rng.integers(0, shape))] = True
    return mask


@SETTINGS
@given(st.integers(1, 3), st.floats(0.0, 6.5), st.integers(0, 2**31 - 1))
def test_a_stamped_tube_is_the_transform_of_the_painted_cells(ndim, aoi, seed):
    painted = _random_mask(np.random.default_rng(seed), ndim, 16 if ndim == 3 else 40, [0.005, 0.05, 0.5])
    shape = painted.shape
    dut = mut.SpeedMap(shape, sat=0.3, aoi=aoi, depth_scale="tube", obstacle_aoi=1.0)
    got = dut._stamped(np.argwhere(painted), shape)
    np.testing.assert_array_equal(got, distance_from(painted) <= aoi)


def _whole_grid_speed(painted, obstacles, sat, aoi, obstacle_aoi, depth_scale):
    """F by Algorithm 1 and Eq. 7 with every transform over the whole grid."""
    speed = np.full(painted.shape, sat)
    tube = np.zeros(painted.shape, bool)
    if painted.any():
        tube = distance_from(painted) <= aoi
        depth = np.ones(painted.shape, np.float32) if tube.all() else distance_from(~tube).astype(np.float32)
        scale = float(depth.max()) if depth_scale == "max" else aoi + 1.0
        if scale > 0:
            speed = sat + (1.0 - sat) * np.minimum(depth.astype(np.float64) / scale, 1.0)
    if obstacles.any():
        field = np.minimum(distance_from(obstacles) / obstacle_aoi, 1.0)
        speed = apply_obstacles(speed, field, sat)
    return tube, speed


@st.composite
def _scenes(draw):
    ndim = draw(st.sampled_from([2, 3]))
    shape = tuple(draw(st.integers(4, 18 if ndim == 3 else 60)) for _ in range(ndim))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(draw(st.integers(1, 4))):
        cells = rng.integers(0, shape, size=(int(rng.integers(1, 30)), ndim))
        paths.append(cells)
    obstacle_sets = []
    for _ in range(draw(st.integers(0, 4))):
        mask = np.zeros(shape, bool)
        for _ in range(int(rng.integers(1, 4))):  # clusters far apart or touching
            lo = rng.integers(0, shape)
            size = rng.integers(1, 5, ndim)
            mask[tuple(slice(a, a + s) for a, s in zip(lo, size))] = True
        obstacle_sets.append(mask)
    aoi = draw(st.sampled_from([0.0, 1.0, 1.5, 2.0, 3.7, 5.0, 9.0, 40.0]))
    obstacle_aoi = draw(st.sampled_from([0.5, 1.0, 2.5, 5.0, 12.0]))
    depth_scale = draw(st.sampled_from(["tube", "max"]))
    sat = draw(st.sampled_from([0.1, 0.25, 0.9]))
    return shape, paths, obstacle_sets, aoi, obstacle_aoi, depth_scale, sat


@SETTINGS
@given(_scenes())
def test_the_map_learned_at_once_and_by_updates_is_the_whole_grid_map(scene):
    shape, paths, obstacle_sets, aoi, obstacle_aoi, depth_scale, sat = scene
    painted = np.zeros(shape, bool)
    for cells in paths:
        painted[tuple(cells.T)] = True
    obstacles = np.logical_or.reduce(obstacle_sets) if obstacle_sets else np.zeros(shape, bool)
    tube, speed = _whole_grid_speed(painted, obstacles, sat, aoi, obstacle_aoi, depth_scale)

    empty = mut.SpeedMap(shape, sat=sat, aoi=aoi, depth_scale=depth_scale, obstacle_aoi=obstacle_aoi)
    at_once = empty.relearned(painted.copy(), obstacles.copy())
    np.testing.assert_array_equal(at_once.tube, tube)
    np.testing.assert_array_equal(at_once.speed, speed)

    # the first path and the first obstacles learned, the rest added one by one
    first = np.zeros(shape, bool)
    first[tuple(paths[0].T)] = True
    start = obstacle_sets[0].copy() if obstacle_sets else np.zeros(shape, bool)
    dut = empty.relearned(first, start)
    for cells in paths[1:]:
        dut.apply(dut.path_update(np.unique(cells, axis=0)))
    for mask in obstacle_sets[1:]:
        dut.apply(dut.obstacle_update(mask))
    np.testing.assert_array_equal(dut.tube, tube)
    np.testing.assert_array_equal(dut.obstacles, obstacles)
    np.testing.assert_array_equal(dut.speed, speed)


@pytest.mark.parametrize("ndim", [2, 3])
def test_obstacles_far_apart_get_a_piece_of_field_each(ndim):
    shape = (60,) * ndim
    obstacles = np.zeros(shape, bool)
    obstacles[(slice(2, 4),) * ndim] = True
    obstacles[(slice(50, 53),) * ndim] = True
    dut = mut.SpeedMap(shape, sat=0.25, aoi=3.0, depth_scale="tube", obstacle_aoi=3.0, obstacles=obstacles)
    assert len(dut.field.pieces) == 2
    _, speed = _whole_grid_speed(np.zeros(shape, bool), obstacles, 0.25, 3.0, 3.0, "tube")
    np.testing.assert_array_equal(dut.speed, speed)


def test_a_table_top_and_a_box_on_it_get_a_piece_of_field_each():
    """A slab across the grid and a box standing on it are one cluster of blocks; cut in
    two, their pieces hold well under half the cells of the cluster's one box, and F is
    the whole-grid map's, bit for bit (with a tube crossing the box's field)."""
    shape = (60, 60, 40)
    obstacles = np.zeros(shape, bool)
    obstacles[:, :, :3] = True  # the table top
    obstacles[25:32, 20:28, 3:30] = True  # the box
    painted = np.zeros(shape, bool)
    painted[5:55, 24, 20] = True
    dut = mut.SpeedMap(shape, sat=0.25, aoi=4.0, depth_scale="tube", obstacle_aoi=4.0, obstacles=obstacles)
    assert len(dut.field.pieces) == 2
    cells = sum(int(np.prod(hi - lo)) for (lo, hi), _ in dut.field.pieces)
    assert cells < 0.5 * 60 * 60 * (30 + 5)
    learned = dut.relearned(painted, obstacles)
    _, speed = _whole_grid_speed(painted, obstacles, 0.25, 4.0, 4.0, "tube")
    np.testing.assert_array_equal(learned.speed, speed)


@SETTINGS
@given(st.integers(1, 3), st.integers(0, 2**31 - 1), st.integers(0, 9))
def test_the_parts_of_a_cluster_are_its_blocks_each_once(ndim, seed, reach):
    occupied = _random_mask(np.random.default_rng(seed), ndim, 12 if ndim == 3 else 30, [0.05, 0.3, 0.9])
    shape = occupied.shape
    parts = mut._split_blocks(occupied, 8, reach)
    assert all(part.shape == shape and part.any() for part in parts)
    np.testing.assert_array_equal(np.sum(parts, axis=0), occupied.astype(int))


def test_cut_clusters_of_random_slabs_and_boxes_give_the_whole_grid_map():
    """Random scenes of a slab across the grid with boxes standing on it (one cluster each,
    which the field cuts into parts on many of them), with a random tube: F is the
    whole-grid map's bit for bit, from scratch and after the boxes are added one by one."""
    rng = np.random.default_rng(2412)
    cut = 0
    for trial in range(40):
        ndim = 2 if trial % 2 else 3
        shape = tuple(int(n) for n in rng.integers(32, 56 if ndim == 3 else 160, ndim))
        axis = int(rng.integers(ndim))
        obstacles = np.zeros(shape, bool)
        slab = [slice(None)] * ndim
        thickness = int(rng.integers(1, 4))
        slab[axis] = slice(0, thickness)
        obstacles[tuple(slab)] = True
        boxes = []
        for _ in range(int(rng.integers(1, 4))):
            box = np.zeros(shape, bool)
            lo = rng.integers(0, np.asarray(shape) - 8)
            size = rng.integers(2, 9, ndim)  # a post standing on the slab
            lo[axis] = thickness
            size[axis] = int(rng.integers(shape[axis] // 3, shape[axis] - thickness))
            box[tuple(slice(a, a + s) for a, s in zip(lo, size))] = True
            boxes.append(box)
        painted = np.zeros(shape, bool)
        painted[tuple(rng.integers(0, shape, size=(30, ndim)).T)] = True
        aoi, obstacle_aoi = float(rng.choice([2.0, 3.5, 5.0])), float(rng.choice([1.5, 3.0, 6.0]))
        everything = obstacles | np.logical_or.reduce(boxes)
        _, speed = _whole_grid_speed(painted, everything, 0.25, aoi, obstacle_aoi, "tube")
        empty = mut.SpeedMap(shape, sat=0.25, aoi=aoi, depth_scale="tube", obstacle_aoi=obstacle_aoi)
        at_once = empty.relearned(painted.copy(), everything.copy())
        np.testing.assert_array_equal(at_once.speed, speed)
        cut += len(at_once.field.pieces) > 1
        dut = empty.relearned(painted.copy(), obstacles.copy())
        for box in boxes:
            dut.apply(dut.obstacle_update(box))
        np.testing.assert_array_equal(dut.speed, speed)
    assert cut >= 10, cut  # the cut was exercised, not only the one-piece field
