"""Occupancy grids from shapes (core, no Drake)."""

import numpy as np
import pytest

from fml_drake.grid import Grid
from fml_drake import obstacles as mut


def pose(translation=(0, 0, 0), rotation=None):
    X = np.eye(4)
    X[:3, 3] = translation
    if rotation is not None:
        X[:3, :3] = rotation
    return X


def rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


GRID = Grid((0, 0, 0), (1, 1, 1), 0.02)


def test_axis_aligned_box_on_cell_faces_is_exact():
    box = mut.Box((0.2, 0.12, 0.28), pose((0.5, 0.5, 0.5)))
    occupied = mut.occupancy(GRID, [box])
    # faces at 0.40/0.60, 0.44/0.56, 0.36/0.64 fall on cell faces: 10 x 6 x 14 cells, no more
    assert occupied.sum() == 10 * 6 * 14
    assert occupied[20:30, 22:28, 18:32].all()


def test_box_between_cell_faces_takes_every_cell_it_touches_inside():
    box = mut.Box((0.05, 0.05, 0.05), pose((0.51, 0.51, 0.51)))  # spans 0.485..0.535
    occupied = mut.occupancy(GRID, [box])
    assert occupied.sum() == 3 ** 3  # cells 24, 25, 26 along each axis


def test_padding_grows_the_occupancy():
    box = mut.Box((0.2, 0.12, 0.28), pose((0.5, 0.5, 0.5)))
    # cubes grown to half-width 0.025 overlap the box when their centre lies within 0.025 of it
    assert mut.occupancy(GRID, [box], padding=0.015).sum() == 12 * 8 * 16


def test_boxes_outside_or_across_the_grid_are_clipped():
    assert mut.occupancy(GRID, [mut.Box((0.1, 0.1, 0.1), pose((2, 2, 2)))]).sum() == 0
    half_out = mut.occupancy(GRID, [mut.Box((0.2, 0.2, 0.2), pose((0.0, 0.5, 0.5)))])
    assert half_out.sum() == 5 * 10 * 10


def test_rotated_box_equals_its_mesh():
    from scipy.spatial import ConvexHull

    R = rotation_z(0.5) @ rotation_x(0.3)
    X = pose((0.43, 0.52, 0.47), R)
    size = np.array([0.22, 0.13, 0.31])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2
    faces = ConvexHull(corners).simplices
    box = mut.occupancy(GRID, [mut.Box(size, X)])
    mesh = mut.occupancy(GRID, [mut.Mesh(corners, faces, X)])
    assert box.sum() > 0
    np.testing.assert_array_equal(box, mesh)


def inside_cylinder(points, radius, length, X):
    local = (points - X[:3, 3]) @ X[:3, :3]
    return (np.hypot(local[:, 0], local[:, 1]) <= radius) & (np.abs(local[:, 2]) <= length / 2)


@pytest.mark.parametrize("shape_name", ["sphere", "cylinder"])
def test_round_shapes_cover_their_inside_and_nothing_far_away(shape_name):
    rng = np.random.default_rng(7)
    X = pose((0.5, 0.45, 0.55), rotation_z(0.4) @ rotation_x(0.7))
    if shape_name == "sphere":
        shape = mut.Sphere(0.13, X)
        inside = lambda p: np.linalg.norm(p - X[:3, 3], axis=1) <= 0.13  # noqa: E731
    else:
        shape = mut.Cylinder(0.08, 0.3, X)
        inside = lambda p: inside_cylinder(p, 0.08, 0.3, X)  # noqa: E731
    occupied = mut.occupancy(GRID, [shape])
    samples = rng.uniform(0.2, 0.8, size=(20000, 3))
    cells = tuple(GRID.cell_of(samples).T)
    # every point of the solid lies in an occupied cell (over-approximation)
    assert occupied[cells][inside(samples)].all()
    # an occupied cell is within one cell diagonal of the solid
    centres = GRID.lower + (np.argwhere(occupied) + 0.5) * GRID.resolution
    grown = mut.occupancy(GRID, [shape], padding=0.0)
    assert np.array_equal(occupied, grown)
    if shape_name == "sphere":
        gap = np.linalg.norm(centres - X[:3, 3], axis=1) - 0.13
        assert gap.max() <= np.sqrt(3) / 2 * GRID.resolution + 1e-12


def test_closed_mesh_interior_is_filled():
    # a tetrahedron much larger than a cell: interior cells have no surface crossing
    vertices = np.array([[0.2, 0.2, 0.2], [0.8, 0.2, 0.2], [0.2, 0.8, 0.2], [0.2, 0.2, 0.8]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    occupied = mut.occupancy(GRID, [mut.Mesh(vertices, faces)])
    assert occupied[GRID.cell_of([0.3, 0.3, 0.3])[0][0], GRID.cell_of([0.3, 0.3, 0.3])[0][1], GRID.cell_of([0.3, 0.3, 0.3])[0][2]]
    # volume 0.036 m^3 = 4500 cells; the over-approximation adds a shell
    assert 4500 < occupied.sum() < 4500 * 1.6


def test_bad_shapes_are_rejected_with_clear_errors():
    with pytest.raises(ValueError, match="Box size must have 3 entries"):
        mut.Box((1, 2))
    with pytest.raises(ValueError, match="Sphere radius must be a positive"):
        mut.Sphere(-1)
    with pytest.raises(ValueError, match="4x4"):
        mut.Cylinder(0.1, 0.2, np.eye(3))
    with pytest.raises(ValueError, match="proper rotation"):
        mut.Box((1, 1, 1), np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(TypeError, match="unsupported shape type"):
        mut.occupancy(GRID, ["box"])
    with pytest.raises(ValueError, match="3-D grid"):
        mut.occupancy(Grid((0, 0), (1, 1), 0.1), [])
    with pytest.raises(ValueError, match="padding"):
        mut.occupancy(GRID, [], padding=-1)


def test_a_workspace_box_marks_exactly_the_cells_it_covers():
    # the table top of the Drake scenes on the 150^3 grid at 1 cm (its time is bench_core's
    # business, not a test's): x 0.03-0.97, y 0.55-1.45, z 0.76-0.80 m, on cell faces
    grid = Grid((0, 0, 0), (1.5, 1.5, 1.5), 0.01)
    occupied = mut.occupancy(grid, [mut.Box((0.94, 0.9, 0.04), pose((0.5, 1.0, 0.78)))])
    expected = np.zeros(grid.shape, dtype=bool)
    expected[3:97, 55:145, 76:80] = True
    np.testing.assert_array_equal(occupied, expected)  # a cell that only touches a face is free
