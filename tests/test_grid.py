import numpy as np
import pytest

from fml_drake.grid import Grid


def test_world_index_round_trip_is_sub_cell():
    dut = Grid(lower=(0.0, -1.0), upper=(1.0, 1.0), resolution=0.1)
    assert dut.shape == (10, 20)
    points = np.array([[0.05, -0.95], [0.123, 0.456], [1.0, 1.0]])
    index = dut.to_index(points)
    # the first point is the centre of cell (0, 0): a whole-number index
    np.testing.assert_allclose(index[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(index[1], [0.73, 14.06], atol=1e-9)
    np.testing.assert_allclose(dut.to_world(index), points, atol=1e-12)
    np.testing.assert_array_equal(dut.cell_of(points), [[0, 0], [1, 14], [9, 19]])


def test_bounds_and_bad_input_are_named():
    dut = Grid((0, 0, 0), (1.5, 1.5, 1.5), 0.01)
    assert dut.shape == (150, 150, 150)
    assert dut.contains([[0, 0, 0], [1.5, 1.5, 1.5]]).all()
    assert not dut.contains([1.6, 0.2, 0.2]).any()
    with pytest.raises(ValueError, match="outside the grid"):
        dut.check_inside([[0.1, 0.1, 0.1], [0.1, 2.0, 0.1]])
    with pytest.raises(ValueError, match="NaN"):
        dut.to_index([np.nan, 0.1, 0.1])
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        dut.to_index([0.1, 0.1])
    with pytest.raises(ValueError, match="resolution"):
        Grid((0, 0), (1, 1), 0.0)
    with pytest.raises(ValueError, match="must exceed"):
        Grid((0, 0), (1, -1), 0.1)
    # a box narrower than one cell is refused, naming the axis (it was widened to a whole cell)
    with pytest.raises(ValueError, match="spans 0.001 along axis 0, less than one cell of 1"):
        Grid((0,), (0.001,), 1.0)
    with pytest.raises(ValueError, match="along axis 1, less than one cell"):
        Grid((0, 0, 0), (1, 0.05, 1), 0.1)
    assert Grid((0, 0), (0.1, 1), 0.1).shape == (1, 10)  # exactly one cell is a grid


def _segment_hits_cell(a, b, cell):
    """Whether segment a-b (cell units, cell i spans [i, i+1)) meets the closed box of ``cell``."""
    lo, hi = np.asarray(cell, float), np.asarray(cell, float) + 1
    t0, t1 = 0.0, 1.0
    d = b - a
    for axis in range(len(a)):
        if abs(d[axis]) < 1e-15:
            if a[axis] < lo[axis] - 1e-9 or a[axis] > hi[axis] + 1e-9:
                return False
            continue
        ta, tb = sorted(((lo[axis] - a[axis]) / d[axis], (hi[axis] - a[axis]) / d[axis]))
        t0, t1 = max(t0, ta), min(t1, tb)
    return t0 <= t1 + 1e-9


@pytest.mark.parametrize("ndim", [2, 3])
def test_rasterize_leaves_no_gap_and_marks_only_crossed_cells(ndim):
    rng = np.random.default_rng(7)
    dut = Grid(np.zeros(ndim), np.ones(ndim), 0.05)
    # few, far-apart samples: a sampler that only painted the samples would leave gaps
    polyline = rng.uniform(0.01, 0.99, size=(6, ndim))
    cells = dut.segment_cells(polyline)
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    assert np.all(steps <= 1), "consecutive cells must be face neighbours (no gaps)"
    scaled = (polyline - dut.lower) / dut.resolution
    for cell in np.unique(cells, axis=0):
        assert any(_segment_hits_cell(a, b, cell) for a, b in zip(scaled[:-1], scaled[1:]))
    mask = dut.rasterize(polyline)
    assert mask.sum() == len(np.unique(cells, axis=0))
    # every sample's own cell is marked
    assert mask[tuple(dut.cell_of(polyline).T)].all()
