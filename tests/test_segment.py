"""The one segment test every path step uses: exact and conservative cell traversal."""

import itertools

import numpy as np
import pytest

from fml_drake._cells import segment_clear as mut_segment_clear
from planning_properties import _meets_open_cell


def segment_clear(a, b, blocked):
    shape3 = np.ones(3, dtype=np.int64)
    shape3[: blocked.ndim] = blocked.shape
    a3, b3 = np.full(3, 0.5), np.full(3, 0.5)
    a3[: len(a)], b3[: len(b)] = a, b
    return mut_segment_clear(a3, b3, np.ascontiguousarray(blocked).reshape(-1), shape3)


def meets_a_blocked_cell(a, b, blocked):
    """The exact definition: the segment meets the interior of a blocked cell, or ends in one."""
    shape = np.asarray(blocked.shape)
    for point in (a, b):
        if blocked[tuple(np.minimum(np.floor(point).astype(int), shape - 1))]:
            return True
    return any(blocked[cell] and _meets_open_cell(np.asarray(a), np.asarray(b), np.asarray(cell, float))
               for cell in itertools.product(*[range(n) for n in blocked.shape]))


@pytest.mark.parametrize("ndim", [2, 3])
def test_a_clear_segment_meets_no_blocked_cell_even_through_edges_and_corners(ndim):
    # end points on a quarter-cell lattice: segments through cell edges, corners and
    # along faces are common
    rng = np.random.default_rng(7 + ndim)
    checked = 0
    for _ in range(600):
        shape = tuple(rng.integers(2, 5, ndim))
        blocked = rng.random(shape) < 0.3
        a = rng.integers(0, 4 * np.asarray(shape) + 1) / 4.0
        b = np.clip(a + rng.integers(-6, 7, ndim) / 4.0, 0, shape)
        if segment_clear(a, b, blocked):
            assert not meets_a_blocked_cell(a, b, blocked), (a, b, np.argwhere(blocked).tolist())
            checked += 1
    assert checked > 100


@pytest.mark.parametrize("ndim", [2, 3])
def test_a_generic_segment_is_clear_exactly_when_it_meets_no_blocked_cell(ndim):
    rng = np.random.default_rng(11 + ndim)
    for _ in range(400):
        shape = tuple(rng.integers(2, 5, ndim))
        blocked = rng.random(shape) < 0.3
        a, b = rng.uniform(0, shape), rng.uniform(0, shape)
        assert segment_clear(a, b, blocked) == (not meets_a_blocked_cell(a, b, blocked)), (a, b)


def test_grazing_an_obstacle_counts_as_blocked():
    blocked = np.zeros((3, 3), bool)
    blocked[1, 0] = True
    # through the corner shared by (0, 0), (1, 0), (0, 1), (1, 1)
    assert not segment_clear([0.5, 0.5], [1.5, 1.5], blocked)
    # within a face between (0, 0)-(1, 0) ... and (0, 1)-(1, 1)
    assert not segment_clear([0.5, 1.0], [2.5, 1.0], blocked)
    # a hair's breadth off the face is still the face (tolerance 1e-9 cells)
    assert not segment_clear([0.5, 1.0 + 1e-12], [2.5, 1.0 + 1e-12], blocked)
    assert segment_clear([0.5, 1.5], [2.5, 1.5], blocked)
    # a point is in the cell that holds it
    assert segment_clear([1.0, 1.0], [1.0, 1.0], blocked)
    assert not segment_clear([1.0, 0.5], [1.0, 0.5], blocked)
    # a step shorter than the tolerance, onto the face of a blocked cell, is a point
    wall = np.zeros((3, 3), bool)
    wall[1, :] = True
    assert segment_clear([2.0 + 4e-16, 0.5], [2.0, 0.5], wall)
    assert not segment_clear([2.0 + 4e-16, 0.5], [2.0 - 4e-16, 0.5], wall)


def test_3d_edges_and_corners():
    blocked = np.zeros((2, 2, 2), bool)
    blocked[1, 0, 1] = True
    # through the cube's centre, the corner of all eight cells
    assert not segment_clear([0.5, 1.5, 0.5], [1.5, 0.5, 1.0], blocked)
    # along the edge x = 1, z = 1 (shared by four cells, one blocked)
    assert not segment_clear([1.0, 0.2, 1.0], [1.0, 1.8, 1.0], blocked)
    # the same edge with the blocked cell elsewhere
    blocked[:] = False
    blocked[0, 1, 0] = True
    assert not segment_clear([1.0, 1.2, 1.0], [1.0, 1.8, 1.0], blocked)
    assert segment_clear([1.5, 1.2, 1.5], [1.5, 1.8, 1.5], blocked)
