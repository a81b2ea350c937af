"""Compiled helpers for cell arrays padded to three axes (unused axes have length 1).

A continuous index ``p`` (cell centres on whole numbers) lies in the block of ``2^d``
cells whose lowest corner is ``base(p)`` on each axis; multilinear interpolation weighs
each corner of that block.

:func:`segment_clear` is the one test of whether a straight segment keeps out of blocked
cells; every path step, the seeding of the waves round a goal and the direction-aware
descent use it.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def flat(i, j, k, shape3):
    return (i * shape3[1] + j) * shape3[2] + k


@njit(cache=True)
def base(p, n):
    b = int(math.floor(p))
    if b > n - 2:
        b = n - 2
    if b < 0:
        b = 0
    return b


@njit(cache=True)
def block_corner(p, shape3, corner, idx):
    """Cell ``idx`` and multilinear weight of one of the 2^d corners of the block round p.

    Returns a negative weight for corners that do not exist (unused axes)."""
    w = 1.0
    for a in range(3):
        off = (corner >> a) & 1
        if shape3[a] == 1:
            if off == 1:
                return -1.0
            idx[a] = 0
            continue
        low = base(p[a], shape3[a])
        idx[a] = low + off
        frac = min(max(p[a] - low, 0.0), 1.0)
        w *= frac if off == 1 else 1.0 - frac
    return w


# A crossing of two cell boundaries closer than this (in the segment's parameter t in
# [0, 1]) is treated as a crossing through their common edge or corner; a segment whose
# coordinate stays this close to a boundary plane runs inside that face.
SEGMENT_TOLERANCE = 1e-9


@njit(cache=True)
def _any_blocked(cell, face_axes, blocked, shape3):
    """Whether ``cell``, or a cell below it along any of the ``face_axes`` (a bit mask), is blocked."""
    for combo in range(8):
        if combo & ~face_axes:
            continue
        i = cell[0] - (combo & 1)
        j = cell[1] - ((combo >> 1) & 1)
        k = cell[2] - ((combo >> 2) & 1)
        if blocked[flat(i, j, k, shape3)]:
            return True
    return False


@njit(cache=True)
def segment_clear(a, b, blocked, shape3):
    """Whether the segment from ``a`` to ``b`` keeps out of blocked cells, conservatively.

    ``a`` and ``b`` are (3,) points in *edge coordinates*: cell ``i`` spans ``[i, i + 1)``
    on each axis (a continuous index plus 0.5; unused axes have length 1 in ``shape3``).
    ``blocked`` is a flat bool array of the padded grid. The walk is Amanatides-Woo from
    the cell holding ``a`` (``floor``, as :func:`fml_drake.grid.Grid.cell_of`) to the cell
    holding ``b``. Where the segment passes through an edge or a corner of cells (two or
    more boundaries crossed at once, within :data:`SEGMENT_TOLERANCE`), every cell touching
    that point is checked; where it runs inside a face between two cells, both are. So
    every cell whose interior the segment meets is checked, and a segment that only
    grazes an obstacle's edge or corner counts as blocked. A segment of zero length is
    its point, in the cell holding it. Points outside the grid are clamped to its border
    cells.
    """
    cell = np.zeros(3, dtype=np.int64)
    point = True
    for axis in range(3):
        if shape3[axis] > 1 and a[axis] != b[axis]:
            point = False
    if point:
        for axis in range(3):
            cell[axis] = min(max(int(math.floor(a[axis])), 0), shape3[axis] - 1) if shape3[axis] > 1 else 0
        return not blocked[flat(cell[0], cell[1], cell[2], shape3)]
    end = np.zeros(3, dtype=np.int64)
    step = np.zeros(3, dtype=np.int64)
    t_max = np.full(3, np.inf)
    t_delta = np.full(3, np.inf)
    face_axes = 0
    for axis in range(3):
        n = shape3[axis]
        if n == 1:
            continue
        pa = a[axis]
        pb = b[axis]
        cell[axis] = min(max(int(math.floor(pa)), 0), n - 1)
        end[axis] = min(max(int(math.floor(pb)), 0), n - 1)
        plane = math.floor(pa + 0.5)
        if (abs(pa - plane) <= SEGMENT_TOLERANCE and abs(pb - plane) <= SEGMENT_TOLERANCE
                and 0 < plane < n):
            # the segment lies in the face between cells plane - 1 and plane
            cell[axis] = int(plane)
            end[axis] = int(plane)
            face_axes |= 1 << axis
            continue
        delta = pb - pa
        if delta > 0.0:
            step[axis] = 1
            t_delta[axis] = 1.0 / delta
            t_max[axis] = (cell[axis] + 1 - pa) * t_delta[axis]
        elif delta < 0.0:
            step[axis] = -1
            t_delta[axis] = -1.0 / delta
            t_max[axis] = (pa - cell[axis]) * t_delta[axis]
    if _any_blocked(cell, face_axes, blocked, shape3):
        return False
    corner = np.zeros(3, dtype=np.int64)
    while True:
        # the next boundary crossed, among the axes that have not reached b's cell
        first = np.inf
        for axis in range(3):
            if cell[axis] != end[axis] and t_max[axis] < first:
                first = t_max[axis]
        if first == np.inf:
            return True
        crossing = 0
        for axis in range(3):
            if cell[axis] != end[axis] and t_max[axis] <= first + SEGMENT_TOLERANCE:
                crossing |= 1 << axis
        if crossing & (crossing - 1):
            # through an edge or a corner: the cells stepped along only some of the axes
            for subset in range(1, crossing):
                if subset & ~crossing:
                    continue
                for axis in range(3):
                    corner[axis] = cell[axis] + (step[axis] if (subset >> axis) & 1 else 0)
                if _any_blocked(corner, face_axes, blocked, shape3):
                    return False
        for axis in range(3):
            if (crossing >> axis) & 1:
                cell[axis] += step[axis]
                t_max[axis] += t_delta[axis]
        if _any_blocked(cell, face_axes, blocked, shape3):
            return False
