"""Compiled helpers for cell arrays padded to three axes (unused axes have length 1).

A continuous index ``p`` (cell centres on whole numbers) lies in the block of ``2^d``
cells whose lowest corner :func:`block_of` gives; multilinear interpolation weighs each
corner of that block (:func:`block_corner`).

:func:`segment_clear` is the one test of whether a straight segment keeps out of blocked
cells; every path step, the seeding of the waves round a goal and the direction-aware
descent use it.
"""

import math

import numpy as np

from fml_drake._jit import njit


def shape3_of(shape) -> np.ndarray:
    """A grid shape padded with ones to three axes (int64)."""
    shape3 = np.ones(3, dtype=np.int64)
    shape3[: len(shape)] = shape
    return shape3


def widened_box(mask: np.ndarray, margin: int):
    """The box (a tuple of slices) round ``mask``'s True cells widened by ``margin`` cells on
    every side and clipped to the array, or None when it has none: where a dilation of
    ``margin`` cells can reach, so it needs to run there only."""
    cells = np.argwhere(mask)
    if len(cells) == 0:
        return None
    lo = np.maximum(cells.min(axis=0) - margin, 0)
    hi = np.minimum(cells.max(axis=0) + margin + 1, mask.shape)
    return tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))


def last_axis_inner(values, fill: int = 1) -> np.ndarray:
    """Per-axis values of a grid (its shape, or a box's corner) placed among three axes with
    its last axis last and the others first, ``fill`` on the axes it lacks: (n,) -> (1, 1, n),
    (n0, n1) -> (n0, 1, n1). For kernels whose innermost loop runs along the third axis and
    gains from a long one (padded at the end, as by :func:`shape3_of`, a 2-D array's
    innermost loops would have one cell each); int64."""
    values = [int(v) for v in values]
    out = np.full(3, fill, dtype=np.int64)
    if values:
        out[: len(values) - 1] = values[:-1]
        out[2] = values[-1]
    return out


@njit(cache=True)
def flat(i, j, k, shape3):
    return (i * shape3[1] + j) * shape3[2] + k


@njit(cache=True, inline="always")
def block_of(p, shape3, base, frac):
    """Write into ``base`` and ``frac`` the lowest corner of the 2-cell block round the
    continuous index ``p`` (3,) and p's place in it, per axis (0 along a single-cell axis)."""
    for a in range(3):
        if shape3[a] == 1:
            base[a] = 0
            frac[a] = 0.0
        else:
            b = int(math.floor(p[a]))
            b = min(max(b, 0), shape3[a] - 2)
            base[a] = b
            frac[a] = min(max(p[a] - b, 0.0), 1.0)


@njit(cache=True, inline="always")
def block_corner(corner, shape3, base, frac, idx):
    """Corner ``corner`` (0-7; bit a set: the upper cell along axis a) of the block at ``base``
    (:func:`block_of`): writes its cell into ``idx`` and returns its multilinear weight for
    ``frac``; -1 for a corner past a single-cell axis."""
    w = 1.0
    for a in range(3):
        off = (corner >> a) & 1
        if shape3[a] == 1:
            if off == 1:
                return -1.0
            idx[a] = 0
        else:
            idx[a] = base[a] + off
            w *= frac[a] if off == 1 else 1.0 - frac[a]
    return w


# A crossing of two cell boundaries closer than this (in the segment's parameter t in
# [0, 1]) is treated as a crossing through their common edge or corner; a segment whose
# coordinate stays this close to a boundary plane runs inside that face.
SEGMENT_TOLERANCE = 1e-9


@njit(cache=True, inline="always")
def _any_blocked(i, j, k, face_axes, blocked, shape3):
    """Whether cell (i, j, k), or a cell below it along any of the ``face_axes`` (a bit mask), is blocked."""
    if face_axes == 0:
        return blocked[flat(i, j, k, shape3)]
    for combo in range(8):
        if combo & ~face_axes:
            continue
        if blocked[flat(i - (combo & 1), j - ((combo >> 1) & 1), k - ((combo >> 2) & 1), shape3)]:
            return True
    return False


@njit(cache=True)
def segment_clear(a, b, blocked, shape3, shift=0.0):
    """Whether the segment from ``a`` to ``b`` keeps out of blocked cells, conservatively.

    ``a + shift`` and ``b + shift`` are (3,) points in *edge coordinates*: cell ``i`` spans
    ``[i, i + 1)`` on each axis (``shift=0.5`` takes continuous indices, whose cell
    centres are whole numbers; unused axes have length 1 in ``shape3`` and equal
    coordinates at both ends). ``blocked`` is
    a flat bool array of the padded grid. The walk is Amanatides-Woo from the cell
    holding ``a`` (``floor``, as :func:`fml_drake.grid.Grid.cell_of`) to the cell
    holding ``b``. Where the segment passes through an edge or a corner of cells (two or
    more boundaries crossed at once, within :data:`SEGMENT_TOLERANCE`), every cell touching
    that point is checked; where it runs inside a face between two cells, both are. So
    every cell whose interior the segment meets is checked, and a segment that only
    grazes an obstacle's edge or corner counts as blocked. A segment shorter than the
    tolerance is a point, in the cells holding its ends. Points outside the grid are
    clamped to its border cells.
    """
    # per axis, as scalars (no arrays: this runs at every step of every path): the
    # current cell, b's cell, the step, t of the next boundary, t between boundaries,
    # whether the segment lies in a face between two cells
    # (unused axes hold equal coordinates at both ends)
    if max(abs(b[0] - a[0]), abs(b[1] - a[1]), abs(b[2] - a[2])) <= SEGMENT_TOLERANCE:
        # a point (or a step too short to run along a face) is in the cells holding its ends
        return not (blocked[flat(_floor_cell(a[0] + shift, shape3[0]), _floor_cell(a[1] + shift, shape3[1]),
                                 _floor_cell(a[2] + shift, shape3[2]), shape3)]
                    or blocked[flat(_floor_cell(b[0] + shift, shape3[0]), _floor_cell(b[1] + shift, shape3[1]),
                                    _floor_cell(b[2] + shift, shape3[2]), shape3)])
    c0, e0, s0, m0, d0, f0 = _axis_start(a[0] + shift, b[0] + shift, shape3[0])
    c1, e1, s1, m1, d1, f1 = _axis_start(a[1] + shift, b[1] + shift, shape3[1])
    c2, e2, s2, m2, d2, f2 = _axis_start(a[2] + shift, b[2] + shift, shape3[2])
    face_axes = (1 if f0 else 0) | (2 if f1 else 0) | (4 if f2 else 0)
    if _any_blocked(c0, c1, c2, face_axes, blocked, shape3):
        return False
    while True:
        # the next boundary crossed, among the axes that have not reached b's cell
        first = np.inf
        if c0 != e0 and m0 < first:
            first = m0
        if c1 != e1 and m1 < first:
            first = m1
        if c2 != e2 and m2 < first:
            first = m2
        if first == np.inf:
            return True
        limit = first + SEGMENT_TOLERANCE
        crossing = ((1 if c0 != e0 and m0 <= limit else 0) | (2 if c1 != e1 and m1 <= limit else 0)
                    | (4 if c2 != e2 and m2 <= limit else 0))
        if crossing & (crossing - 1):
            # through an edge or a corner: the cells stepped along only some of the axes
            for subset in range(1, crossing):
                if subset & ~crossing:
                    continue
                i = c0 + (s0 if subset & 1 else 0)
                j = c1 + (s1 if subset & 2 else 0)
                k = c2 + (s2 if subset & 4 else 0)
                if _any_blocked(i, j, k, face_axes, blocked, shape3):
                    return False
        if crossing & 1:
            c0 += s0
            m0 += d0
        if crossing & 2:
            c1 += s1
            m1 += d1
        if crossing & 4:
            c2 += s2
            m2 += d2
        if _any_blocked(c0, c1, c2, face_axes, blocked, shape3):
            return False


@njit(cache=True, inline="always")
def _floor_cell(x, n):
    return min(max(int(math.floor(x)), 0), n - 1) if n > 1 else 0


@njit(cache=True, inline="always")
def _axis_start(pa, pb, n):
    """One axis of the walk from pa to pb (edge coordinates) on an axis of n cells:
    (cell, end cell, step, t of the next boundary, t between boundaries, in a face)."""
    if n == 1:
        return 0, 0, 0, np.inf, np.inf, False
    cell = _floor_cell(pa, n)
    end = _floor_cell(pb, n)
    plane = math.floor(pa + 0.5)
    if abs(pa - plane) <= SEGMENT_TOLERANCE and abs(pb - plane) <= SEGMENT_TOLERANCE and 0 < plane < n:
        # the segment lies in the face between cells plane - 1 and plane
        return int(plane), int(plane), 0, np.inf, np.inf, True
    delta = pb - pa
    if delta == 0.0:
        return cell, end, 0, np.inf, np.inf, False
    if delta > 0.0:
        t_delta = 1.0 / delta
        return cell, end, 1, (cell + 1 - pa) * t_delta, t_delta, False
    t_delta = -1.0 / delta
    return cell, end, -1, (pa - cell) * t_delta, t_delta, False
