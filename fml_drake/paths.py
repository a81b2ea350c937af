"""Paths from arrival times: the descent on T, and time parametrisation.

:func:`descend` follows ``-grad T`` (isotropic cells; central differences, one-sided
beside unknown cells, the gentler side across a thin tube's valley) or the discrete
geodesic direction ``-D grad T`` of the Selling update (direction-aware cells of
:mod:`fml_drake.eikonal`), interpolated multilinearly over the cell block round the
point, in fixed arc-length steps. A gradient step is taken only if its segment keeps out
of blocked cells (:func:`fml_drake._cells.segment_clear`, exact and conservative: a step
grazing an obstacle's edge or corner is refused), it lands in a usable cell, and it
lowers the interpolated T. Otherwise — next to an obstacle, on a flat spot, or when the
gradient has not reached a lower cell for ``patience`` steps — the path goes to its
cell's centre and on, centre to centre, to the face or stencil neighbour with the lowest
T, until it is below the T at which it left the gradient. That neighbour always exists
(a known cell's value came from one), the segment to it is clear (face neighbours share
a face; stencil offsets were kept only if clear), and each such phase ends lower than it
began, so the path cannot cycle. Inside the seed block round the goal (whose cells that
see the goal hold their straight-line time to it), or within a cell of the goal, a clear
straight segment finishes the path; a seeded cell without a lower neighbour sees the goal
from its centre. The path ends exactly on the goal.

The descent reads only *usable* cells: known, with ``T <= theta``. A wave marched in
arrival-time order knows every cell with ``T <= theta`` with its final value once it has
been marched to ``theta`` (:meth:`fml_drake.eikonal.Wave.march`), so a path depends on
the speed map, the goal, the start and ``theta`` alone — never on how far the wave went
before.

Arrays follow :mod:`fml_drake.eikonal` (flat over the grid padded to three axes);
points are continuous cell indices (cell centres are whole numbers, see
:class:`fml_drake.grid.Grid`), steps are in cells, times in world units; the learner
converts to and from world points.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import map_coordinates

from fml_drake._jit import njit
from fml_drake._cells import block_corner, block_of
from fml_drake._cells import flat as _flat
from fml_drake._cells import segment_clear
from fml_drake.eikonal import _DIRECTION_AWARE, KNOWN, CellMap, coords, face_update, selling_update


class NoPathError(RuntimeError):
    """No path joins the start to the goal (unreachable, or the descent failed)."""


# status codes of the compiled descent
REACHED, UNREACHABLE, STUCK = 0, 1, 2

# what the descent holds of a block corner's node direction
_NOT_YET, _NO_DIRECTION, _DIRECTION = 0, 1, 2

# steps a descent may take per cell of the grid and unit of step: a cap on its time and
# memory whatever T says
_STEPS_PER_CELL = 3.0


def descend(cells: CellMap, time: np.ndarray, state: np.ndarray, theta: float, seeds: np.ndarray, start_index,
            goal_index, step: float = 0.25, fastest: float = 1.0) -> tuple[np.ndarray, int]:
    """The descent on a wave's T from a start to the goal.

    Args:
        cells: the map the wave was marched on.
        time, state: the wave's flat arrays (:class:`fml_drake.eikonal.Wave`).
        theta: the largest T the descent may read (every cell with ``T <= theta`` must be known).
        seeds: flat cells the wave started from the goal (:meth:`fml_drake.eikonal.Wave.seeds`).
        start_index, goal_index: continuous indices, shape (d,); the goal is the wave's seed.
        step: arc-length step in cells.
        fastest: the largest speed along any direction (1 for F <= 1, ``a`` for a
            direction-aware metric): a path of time T is at most ``fastest * T`` long.

    Returns:
        (path, status): continuous indices (m, d) from the start to the goal (both
        exact) and :data:`REACHED`; or the points so far and :data:`UNREACHABLE` (the
        start's cell is not usable) or :data:`STUCK` (no lower neighbour, or the step cap).
    """
    d = len(np.asarray(start_index).reshape(-1))
    start3 = np.zeros(3)
    start3[:d] = start_index
    goal3 = np.zeros(3)
    goal3[:d] = goal_index
    t_start = interpolate_usable(time, state, theta, cells.shape3, start3)
    if not np.isfinite(t_start):
        return start3[None, :d].copy(), UNREACHABLE
    cap = int(_STEPS_PER_CELL * cells.speed.size / step) + 100
    max_steps = int(min(3.0 * fastest * t_start / (cells.h * step) + 100, cap))
    out = np.empty((max_steps + 2, 3))
    patience = int(math.ceil(4.0 / step)) + 2
    count, status = _descend(time, state, float(theta), cells.speed, cells.blocked, cells.shape3, cells.h,
                             cells.has_stencils, cells.kind, cells.aniso_of, cells.weights, cells.neighbours, cells.m,
                             np.asarray(seeds, dtype=np.int64), start3, goal3, float(step), max_steps, patience, out)
    return out[:count, :d].copy(), int(status)


def time_parametrize(path: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Times at the points of a path travelled at given speeds.

    Each segment is travelled at the mean of its end speeds.

    Args:
        path: (m, d) points, world units.
        speeds: (m,) positive speeds, world units per second.

    Returns:
        (m,) times in seconds, starting at 0.
    """
    path = np.asarray(path, dtype=float)
    speeds = np.asarray(speeds, dtype=float).reshape(-1)
    if path.ndim != 2 or speeds.shape != (len(path),):
        raise ValueError(f"speeds must have one value per path point: path {path.shape}, speeds {speeds.shape}")
    if not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise ValueError("speeds must be finite and positive")
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    segment_speed = 0.5 * (speeds[1:] + speeds[:-1])
    return np.concatenate([[0.0], np.cumsum(lengths / segment_speed)])


def interpolate(values: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of a cell array at continuous indices (m, d), clamped to the grid."""

    index = np.atleast_2d(np.asarray(index, dtype=float))
    return map_coordinates(np.asarray(values, dtype=float), index.T, order=1, mode="nearest")


# -- compiled kernels -------------------------------------------------------------------
@njit(cache=True, inline="always")
def _usable_time(time, state, theta, flat):
    """T of a usable cell (known, T <= theta), else inf."""
    if state[flat] == KNOWN and time[flat] <= theta:
        return time[flat]
    return np.inf


@njit(cache=True)
def interpolate_usable(time, state, theta, shape3, p):
    """Multilinear interpolation of T at p (3,) over the usable corners of its block (renormalised); inf if none."""
    return _interpolate_with(time, state, theta, shape3, p, np.empty(3, dtype=np.int64), np.empty(3),
                             np.empty(3, dtype=np.int64))


@njit(cache=True)
def _interpolate_with(time, state, theta, shape3, p, base, frac, idx):
    """:func:`interpolate_usable` with scratch arrays (base, frac, idx: (3,)), as the descent calls it
    at every step."""
    block_of(p, shape3, base, frac)
    total = 0.0
    weight = 0.0
    for corner in range(8):
        w = block_corner(corner, shape3, base, frac, idx)
        if w <= 0.0:
            continue
        t = _usable_time(time, state, theta, _flat(idx[0], idx[1], idx[2], shape3))
        if t < np.inf:
            total += w * t
            weight += w
    if weight == 0.0:
        return np.inf
    return total / weight


@njit(cache=True, inline="always")
def _row(has_stencils, kind, aniso_of, x):
    """Stencil row of a direction-aware cell, -1 for an isotropic one."""
    if has_stencils and kind[x] & _DIRECTION_AWARE:
        return aniso_of[x]
    return -1


@njit(cache=True, inline="always")
def _node_direction(time, state, theta, speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m,
                    x, g):
    """Descent direction at the centre of cell x (index units): -grad T, or -D grad T of its Selling update."""
    for a in range(3):
        g[a] = 0.0
    i, j, k = coords(x, shape3)
    c = (i, j, k)
    here = time[x]
    q = _row(has_stencils, kind, aniso_of, x)
    if q >= 0:
        t_face = face_update(speed[x], shape3, h, time, state, x, i, j, k)
        # the Selling part serves where it gave the cell its value
        t_sell = selling_update(q, weights, neighbours, time, state, h, m)
        if t_sell <= t_face:
            any_dir = False
            for r in range(m):
                best = np.inf
                nb = -1
                n1 = neighbours[q, 2 * r]
                n2 = neighbours[q, 2 * r + 1]
                if n1 >= 0:
                    t1 = _usable_time(time, state, theta, n1)
                    if t1 < best:
                        best = t1
                        nb = n1
                if n2 >= 0:
                    t2 = _usable_time(time, state, theta, n2)
                    if t2 < best:
                        best = t2
                        nb = n2
                if nb >= 0 and best < here:
                    ni, nj, nk = coords(nb, shape3)
                    w = weights[q, r] * (here - best)
                    g[0] += w * (ni - i)
                    g[1] += w * (nj - j)
                    g[2] += w * (nk - k)
                    any_dir = True
            if any_dir:
                return True
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    found = False
    for a in range(3):
        if shape3[a] == 1:
            continue
        lo = _usable_time(time, state, theta, x - strides[a]) if c[a] > 0 else np.inf
        hi = _usable_time(time, state, theta, x + strides[a]) if c[a] < shape3[a] - 1 else np.inf
        back = here - lo
        forward = hi - here
        if lo < np.inf and hi < np.inf:
            if back * forward > 0.0 and (abs(back) > 10.0 * abs(forward) or abs(forward) > 10.0 * abs(back)):
                # a thin tube's wall: the gentler side, or the descent zig-zags across the valley
                g[a] = -(back if abs(back) < abs(forward) else forward)
            else:
                g[a] = -0.5 * (back + forward)
        elif lo < here:
            g[a] = -back
        elif hi < here:
            g[a] = -forward
        if g[a] != 0.0:
            found = True
    return found


@njit(cache=True)
def _held_directions():
    """What :func:`_direction` holds of a block's corners, holding nothing yet: the block
    (3,) at -1, each corner's state (8,), its node direction (8, 3) and that direction's norm (8,)."""
    return np.full(3, -1, dtype=np.int64), np.zeros(8, dtype=np.int8), np.empty((8, 3)), np.empty(8)


@njit(cache=True)
def _direction(time, state, theta, speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, p, out,
               g, base, frac, idx, held):
    """Multilinear interpolation of the unit node directions of the usable cells of the block
    round p, into ``out``; g, base, frac, idx: scratch arrays (3,).

    ``held`` (:func:`_held_directions`) keeps the corners' node directions while the descent
    stays in one block, which most of its quarter-cell steps do. The sum is the one of
    directions computed afresh, bit for bit."""
    held_block, held_state, held_g, held_norm = held
    for a in range(3):
        out[a] = 0.0
    block_of(p, shape3, base, frac)
    if base[0] != held_block[0] or base[1] != held_block[1] or base[2] != held_block[2]:
        for a in range(3):
            held_block[a] = base[a]
        for corner in range(8):
            held_state[corner] = _NOT_YET
    weight = 0.0
    for corner in range(8):
        w = block_corner(corner, shape3, base, frac, idx)
        if w <= 0.0:
            continue
        if held_state[corner] == _NOT_YET:
            held_state[corner] = _NO_DIRECTION
            flat = _flat(idx[0], idx[1], idx[2], shape3)
            if _usable_time(time, state, theta, flat) < np.inf and _node_direction(
                    time, state, theta, speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m,
                    flat, g):
                held_state[corner] = _DIRECTION
                for a in range(3):
                    held_g[corner, a] = g[a]
                held_norm[corner] = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        if held_state[corner] == _NO_DIRECTION:
            continue
        for a in range(3):
            out[a] += w * held_g[corner, a] / held_norm[corner]
        weight += w
    return weight > 0.0


@njit(cache=True)
def _is_seed(seeds, x):
    for s in seeds:
        if s == x:
            return True
    return False


@njit(cache=True)
def _nearest_cell(p, shape3, c):
    """Write into ``c`` (3,) the cell nearest p; return its flat index."""
    for a in range(3):
        v = int(math.floor(p[a] + 0.5))
        c[a] = min(max(v, 0), shape3[a] - 1)
    return _flat(c[0], c[1], c[2], shape3)


@njit(cache=True)
def lower_neighbour(time, state, theta, shape3, has_stencils, kind, aniso_of, neighbours, m, x):
    """The usable face or stencil neighbour of x with the lowest T below T[x]; -1 if none.

    A known cell's value came from such a neighbour (a face neighbour, or for a
    direction-aware cell one of its stencil's), and the segment between the two centres
    is clear (face neighbours share a face; stencil offsets were kept only if clear).
    """
    i, j, k = coords(x, shape3)
    c = (i, j, k)
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    best = _usable_time(time, state, theta, x)
    found = -1
    for a in range(3):
        for direction in (-1, 1):
            n = c[a] + direction
            if n < 0 or n >= shape3[a]:
                continue
            nb = x + direction * strides[a]
            t = _usable_time(time, state, theta, nb)
            if t < best:
                best = t
                found = nb
    q = _row(has_stencils, kind, aniso_of, x)
    if q >= 0:
        for r in range(2 * m):
            nb = neighbours[q, r]
            if nb >= 0:
                t = _usable_time(time, state, theta, nb)
                if t < best:
                    best = t
                    found = nb
    return found


@njit(cache=True)
def _descend(time, state, theta, speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m,
             seeds, start, goal, step, max_steps, patience, out):
    """Descent from start to goal (continuous indices, 3 entries). Returns (count, status)."""
    # the seed block round the goal, stretched to hold a goal beyond the outer cell centres
    block_lo = np.empty(3)
    block_hi = np.empty(3)
    for a in range(3):
        b = min(max(math.floor(goal[a]), 0.0), shape3[a] - 2.0) if shape3[a] > 1 else 0.0
        block_lo[a] = min(b, goal[a]) - 1e-9
        block_hi[a] = max(b + 1.0, goal[a]) + 1e-9
    p = start.copy()
    count = 0
    for a in range(3):
        out[count, a] = p[a]
    count += 1
    # scratch arrays, made once: the loop below allocates nothing
    c = np.empty(3, dtype=np.int64)
    cc = np.empty(3, dtype=np.int64)
    g = np.empty(3)
    base = np.empty(3, dtype=np.int64)
    frac = np.empty(3)
    idx = np.empty(3, dtype=np.int64)
    held = _held_directions()
    if _usable_time(time, state, theta, _nearest_cell(p, shape3, c)) == np.inf:
        return count, UNREACHABLE
    v = np.empty(3)
    candidate = np.empty(3)
    target = np.empty(3)
    discrete = False
    have_target = False
    to_the_goal = False
    entry = np.inf
    t_here = _interpolate_with(time, state, theta, shape3, p, base, frac, idx)
    lowest_cell = np.inf
    since_lower = 0
    for _ in range(max_steps):
        t_next = np.inf  # T at the candidate, when the gradient step computes it
        to_goal = 0.0
        for a in range(3):
            to_goal += (goal[a] - p[a]) ** 2
        to_goal = math.sqrt(to_goal)
        x = _nearest_cell(p, shape3, c)
        t_cell = _usable_time(time, state, theta, x)
        if t_cell < lowest_cell:
            lowest_cell = t_cell
            since_lower = 0
        else:
            since_lower += 1
        in_block = True
        for a in range(3):
            if shape3[a] > 1 and (p[a] < block_lo[a] or p[a] > block_hi[a]):
                in_block = False
        if (in_block or to_goal <= 1.0) and segment_clear(p, goal, blocked, shape3, 0.5):
            # the seed block: straight to the goal
            if to_goal <= step:
                for a in range(3):
                    out[count, a] = goal[a]
                return count + 1, REACHED
            for a in range(3):
                candidate[a] = p[a] + step * (goal[a] - p[a]) / to_goal
        else:
            moved = False
            if not discrete and since_lower <= patience and \
                    _direction(time, state, theta, speed, shape3, h, has_stencils, kind, aniso_of, weights,
                               neighbours, m, p, v, g, base, frac, idx, held):
                norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                if norm > 1e-12:
                    for a in range(3):
                        candidate[a] = p[a] + step * v[a] / norm
                        if shape3[a] == 1:
                            candidate[a] = 0.0
                    if segment_clear(p, candidate, blocked, shape3, 0.5):
                        if _usable_time(time, state, theta, _nearest_cell(candidate, shape3, cc)) < np.inf:
                            t_next = _interpolate_with(time, state, theta, shape3, candidate, base, frac, idx)
                            if t_next < t_here:
                                moved = True
                            else:
                                t_next = np.inf
            if not moved:
                if not discrete:
                    discrete = True
                    entry = t_here
                    have_target = False
                if not have_target:
                    # first the own cell's centre (inside the cell's box, so clear), then
                    # from centre to centre down the lowest neighbours
                    at_centre = True
                    for a in range(3):
                        if abs(p[a] - c[a]) > 1e-12:
                            at_centre = False
                    nxt = x
                    if at_centre:
                        nxt = lower_neighbour(time, state, theta, shape3, has_stencils, kind, aniso_of, neighbours,
                                               m, x)
                        if nxt < 0 and not _is_seed(seeds, x):
                            return count, STUCK
                    to_the_goal = nxt < 0
                    if to_the_goal:
                        # a seeded cell's centre sees the goal
                        for a in range(3):
                            target[a] = goal[a]
                    else:
                        ti, tj, tk = coords(nxt, shape3)
                        target[0] = ti
                        target[1] = tj
                        target[2] = tk
                    have_target = True
                dist = 0.0
                for a in range(3):
                    dist += (target[a] - p[a]) ** 2
                dist = math.sqrt(dist)
                if dist <= step:
                    for a in range(3):
                        candidate[a] = target[a]
                    have_target = False
                    if to_the_goal:
                        for a in range(3):
                            out[count, a] = goal[a]
                        return count + 1, REACHED
                    tf = _usable_time(time, state, theta, _flat(int(target[0]), int(target[1]), int(target[2]), shape3))
                    if tf < entry:
                        discrete = False
                        since_lower = 0
                        lowest_cell = tf
                else:
                    for a in range(3):
                        candidate[a] = p[a] + step * (target[a] - p[a]) / dist
        for a in range(3):
            p[a] = candidate[a]
            out[count, a] = p[a]
        count += 1
        # p is the gradient step's candidate: its T is known already (the same call, the same value)
        t_here = t_next if t_next < np.inf else _interpolate_with(time, state, theta, shape3, p, base, frac, idx)
    return count, STUCK
