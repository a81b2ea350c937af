"""Paths from arrival times: gradient descent on T, and time parametrisation.

:func:`descend` follows the interpolated, normalised gradient of T from a start to
the goal in fixed arc-length steps. Every step is a segment that keeps out of
blocked cells (:func:`fml_drake._cells.segment_clear`, exact and conservative: a step
grazing an obstacle's corner is refused). Where the interpolated gradient cannot make
progress (next to a blocked cell, or on a flat spot) the descent falls back to a move
towards the centre of the face neighbour with the lowest T. A cell the march reached
always has one (the neighbour its value was computed from; the segment to its centre
stays inside the two free cells), and a cell started from the seed sees the goal from
its centre, so the descent cannot stall. It stops on the goal exactly, and raises
:class:`NoPathError` rather than returning a truncated path.

Before each step the descent makes the cells it may read final
(:func:`fml_drake.waves.ensure_final` resumes the early-stopped march until they are
known), and reads nothing else: a path depends on the speed map, the goal and the start
alone, never on how far earlier queries pushed the wave.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fml_drake._cells import base as _base
from fml_drake._cells import block_corner as _corner
from fml_drake._cells import flat as _flat
from fml_drake._cells import segment_clear
from fml_drake.waves import ArrivalTimeSolver, ensure_final, known_time


class NoPathError(RuntimeError):
    """No path joins the start to the goal (unreachable, or the descent failed)."""


# status codes of the compiled descent
_REACHED, _UNREACHABLE, _TOO_LONG, _STUCK = 0, 1, 2, 3

# steps a descent may take per cell of the grid: a cap on its time and memory whatever T says
_STEPS_PER_CELL = 3.0


def descend(
    solver: ArrivalTimeSolver,
    start_index: np.ndarray,
    goal_index: np.ndarray,
    step: float = 0.25,
    max_steps: int | None = None,
) -> np.ndarray:
    """Descend the arrival time T of a solver's wave from a start to the goal.

    Args:
        solver: the march from the goal (it is resumed wherever the descent needs a
            value that is not final yet); its speed map's non-positive cells are
            never entered.
        start_index, goal_index: continuous indices, shape (d,); ``goal_index`` is the
            solver's seed.
        step: arc-length step in cells.
        max_steps: cap on the number of steps; by default three times the longest
            path T allows (a path of time T at speed <= 1 is at most T long), plus 100,
            and at most three steps per grid cell and unit of ``step``.

    Returns:
        Continuous indices of the path, shape (m, d), from the start to the goal
        (both included exactly); consecutive points are ``step`` apart except the last.

    Raises:
        NoPathError: if the start is not reached by the wave, or the descent does not
            reach the goal within ``max_steps``.
    """
    m = solver.march_state
    ndim = len(solver.shape)
    start3 = np.zeros(3)
    start3[:ndim] = start_index
    goal3 = np.zeros(3)
    goal3[:ndim] = goal_index
    n_cells = int(m.speed.size)
    cap = int(_STEPS_PER_CELL * n_cells / step) + 100
    if max_steps is None:
        start_time = _final_interpolation(m, start3)
        if not np.isfinite(start_time):
            raise NoPathError("the start is not reached by the wave from the goal (it is enclosed)")
        # speed <= 1, so the geodesic is at most start_time long (start_time / h cells)
        max_steps = int(min(3.0 * start_time / (solver.resolution * step) + 100, cap))
    out, count, status = _descend(m, start3, goal3, float(step), int(max_steps))
    if status == _UNREACHABLE:
        raise NoPathError("the start is not reached by the wave from the goal (it is enclosed)")
    if status == _TOO_LONG:
        raise NoPathError(
            f"the descent did not reach the goal within {max_steps} steps of {step} cells; "
            "the arrival-time field is inconsistent with the start"
        )
    if status == _STUCK:
        raise NoPathError(
            f"the descent got stuck at index {out[count - 1, :ndim].tolist()}: no free face neighbour "
            "has a lower arrival time"
        )
    return out[:count, :ndim].copy()


def arrival_time_at(solver: ArrivalTimeSolver, index) -> float:
    """T interpolated multilinearly at a continuous index over its block's reached corners (final values)."""
    p = np.zeros(3)
    p[: len(solver.shape)] = np.asarray(index, dtype=float).reshape(-1)
    return float(_final_interpolation(solver.march_state, p))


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
    from scipy.ndimage import map_coordinates

    index = np.atleast_2d(np.asarray(index, dtype=float))
    return map_coordinates(np.asarray(values, dtype=float), index.T, order=1, mode="nearest")


# -- compiled kernels -------------------------------------------------------------------
# The readers take T and the march's states as plain arrays and read known cells only:
# the descent first makes every cell a step can read final (``_ensure_around``).
@njit(cache=True, inline="always")
def _usable(time, state, flat):
    return known_time(time, state, flat) < np.inf


@njit(cache=True)
def _ensure_around(m, p, done):
    """Make final every cell a step from ``p`` can read: the blocks of p and of any point
    within a cell of it, and their face neighbours (``base(p) - 1 .. base(p) + 2``).
    ``done`` (3,) holds the block last made final, and is skipped if it is the same."""
    same = True
    for a in range(3):
        b = _base(p[a], m.shape3[a]) if m.shape3[a] > 1 else 0
        if b != done[a]:
            same = False
        done[a] = b
    if same:
        return
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = done[a] - 1
        hi[a] = done[a] + 2
    ensure_final(m, lo, hi)


@njit(cache=True)
def _final_interpolation(m, p):
    _ensure_around(m, p, np.full(3, -10, dtype=np.int64))
    return interpolate_known(m.time, m.state, m.shape3, p)


@njit(cache=True)
def interpolate_known(time, state, shape3, p):
    """Multilinear interpolation of T at p over its reached corners (renormalised)."""
    idx = np.empty(3, dtype=np.int64)
    total = 0.0
    weight = 0.0
    for corner in range(8):
        w = _corner(p, shape3, corner, idx)
        if w <= 0.0:
            continue
        t = known_time(time, state, _flat(idx[0], idx[1], idx[2], shape3))
        if t < np.inf:
            total += w * t
            weight += w
    if weight == 0.0:
        return np.inf
    return total / weight


@njit(cache=True)
def _node_gradient(time, state, shape3, i, j, k, g):
    """Gradient of T at a cell centre, from reached neighbours only.

    Central differences, except where T rises through the cell ten times faster on
    one side than on the other (a thin tube between slow cells): there the gentler
    one-sided difference, since the central one would straddle the valley and make
    the descent zig-zag across it. With one reached neighbour, the one-sided
    difference towards it if it is lower.
    """
    c = (i, j, k)
    flat = _flat(i, j, k, shape3)
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    here = known_time(time, state, flat)
    for a in range(3):
        g[a] = 0.0
        if shape3[a] == 1:
            continue
        lo = known_time(time, state, flat - strides[a]) if c[a] > 0 else np.inf
        hi = known_time(time, state, flat + strides[a]) if c[a] < shape3[a] - 1 else np.inf
        back = here - lo  # inf when lo is missing
        forward = hi - here
        if lo < np.inf and hi < np.inf:
            if back * forward > 0.0 and (abs(back) > 10.0 * abs(forward) or abs(forward) > 10.0 * abs(back)):
                # T rises through the cell ten times faster on one side: the wall of a
                # thin tube's valley; take the gentler side, or the descent zig-zags
                # across the valley instead of running along it
                g[a] = back if abs(back) < abs(forward) else forward
            else:
                g[a] = 0.5 * (back + forward)
        elif lo < here:
            g[a] = back
        elif hi < here:
            g[a] = forward


@njit(cache=True)
def _gradient(time, state, shape3, p, out):
    """Multilinear interpolation of node gradients at p; returns False if none is usable."""
    g = np.empty(3)
    idx = np.empty(3, dtype=np.int64)
    for a in range(3):
        out[a] = 0.0
    weight = 0.0
    for corner in range(8):
        w = _corner(p, shape3, corner, idx)
        if w <= 0.0:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if not _usable(time, state, flat):
            continue
        _node_gradient(time, state, shape3, idx[0], idx[1], idx[2], g)
        for a in range(3):
            out[a] += w * g[a]
        weight += w
    return weight > 0.0


@njit(cache=True)
def _cell(p, shape3):
    c = np.empty(3, dtype=np.int64)
    for a in range(3):
        v = int(math.floor(p[a] + 0.5))
        c[a] = min(max(v, 0), shape3[a] - 1)
    return c


@njit(cache=True)
def _clear(blocked, shape3, p, q):
    """Whether the step from p to q (continuous indices) keeps out of blocked cells."""
    return segment_clear(p, q, blocked, shape3, 0.5)


@njit(cache=True)
def _append(out, count, p):
    if count >= out.shape[0]:
        grown = np.empty((2 * out.shape[0], 3))
        grown[:count] = out[:count]
        out = grown
    for a in range(3):
        out[count, a] = p[a]
    return out, count + 1


@njit(cache=True)
def _descend(m, start, goal, step, max_steps):
    shape3 = m.shape3
    time = m.time
    state = m.state
    blocked = m.blocked
    seeded = m.seeded
    out = np.empty((256, 3))
    p = start.copy()
    out, count = _append(out, 0, p)
    done = np.full(3, -10, dtype=np.int64)  # the block whose surroundings are final
    _ensure_around(m, p, done)
    c0 = _cell(p, shape3)
    if not _usable(time, state, _flat(c0[0], c0[1], c0[2], shape3)):
        return out, count, _UNREACHABLE
    # the 2^d seed block around the goal; its cells that see the goal hold the
    # straight-line time to it
    block_lo = np.empty(3)
    for a in range(3):
        block_lo[a] = _base(goal[a], shape3[a]) if shape3[a] > 1 else 0.0
    grad = np.empty(3)
    candidate = np.empty(3)
    fallback_target = np.empty(3)
    in_fallback = False
    # The fallback descends from cell to cell until it is below the lowest T of the cells
    # the path has been in (``floor``), so gradient steps that climb (allowed: they lower
    # the interpolated T, which may leave out a blocked corner) cannot make it cycle.
    lowest = known_time(time, state, _flat(c0[0], c0[1], c0[2], shape3))
    floor = lowest
    chain = False
    t_here = interpolate_known(time, state, shape3, p)
    for _ in range(max_steps):
        _ensure_around(m, p, done)
        to_goal = 0.0
        in_block = True
        for a in range(3):
            d = goal[a] - p[a]
            to_goal += d * d
            # the block, stretched to hold a goal that lies beyond the outer cell centres
            lo = min(block_lo[a], goal[a])
            hi = max(block_lo[a] + 1.0, goal[a])
            if shape3[a] > 1 and (p[a] < lo - 1e-9 or p[a] > hi + 1e-9):
                in_block = False
        to_goal = math.sqrt(to_goal)
        if to_goal <= step and _clear(blocked, shape3, p, goal):
            out, count = _append(out, count, goal)
            return out, count, _REACHED
        moved = False
        if in_block and _clear(blocked, shape3, p, goal):
            # straight to the goal inside the seed block
            for a in range(3):
                candidate[a] = p[a] + step * (goal[a] - p[a]) / to_goal
            moved = True
            in_fallback = False
            chain = False
        if not moved and not in_fallback:
            if not chain and _gradient(time, state, shape3, p, grad):
                norm = math.sqrt(grad[0] ** 2 + grad[1] ** 2 + grad[2] ** 2)
                if norm > 0.0 and norm < np.inf:
                    for a in range(3):
                        candidate[a] = p[a] - step * grad[a] / norm
                    cc = _cell(candidate, shape3)
                    if _usable(time, state, _flat(cc[0], cc[1], cc[2], shape3)) and _clear(blocked, shape3, p, candidate):
                        t_next = interpolate_known(time, state, shape3, candidate)
                        if t_next < t_here:
                            moved = True
            if not moved:
                # towards the centre of the face neighbour with the lowest T
                c = _cell(p, shape3)
                flat = _flat(c[0], c[1], c[2], shape3)
                best = known_time(time, state, flat)
                best_axis = -1
                best_dir = 0
                strides = (shape3[1] * shape3[2], shape3[2], 1)
                for a in range(3):
                    if shape3[a] == 1:
                        continue
                    for direction in (-1, 1):
                        n = c[a] + direction
                        if n < 0 or n >= shape3[a]:
                            continue
                        nb = flat + direction * strides[a]
                        t_nb = known_time(time, state, nb)
                        if t_nb < best:
                            best = t_nb
                            best_axis = a
                            best_dir = direction
                if best_axis < 0 and not seeded[flat]:
                    return out, count, _STUCK
                # a cell started from the seed without a lower neighbour: its centre,
                # which sees the goal
                for a in range(3):
                    fallback_target[a] = float(c[a])
                if best_axis >= 0:
                    fallback_target[best_axis] += best_dir
                if not chain:
                    floor = lowest
                in_fallback = True
        if not moved and in_fallback:
            dist = 0.0
            for a in range(3):
                dist += (fallback_target[a] - p[a]) ** 2
            dist = math.sqrt(dist)
            if dist <= step:
                for a in range(3):
                    candidate[a] = fallback_target[a]
                in_fallback = False
                # on, cell by cell, until below every cell the path has been in
                ct = _cell(candidate, shape3)
                flat = _flat(ct[0], ct[1], ct[2], shape3)
                chain = known_time(time, state, flat) >= floor and not seeded[flat]
            else:
                for a in range(3):
                    candidate[a] = p[a] + step * (fallback_target[a] - p[a]) / dist
            if not _clear(blocked, shape3, p, candidate):
                return out, count, _STUCK
            moved = True
        for a in range(3):
            # stay inside the grid's box (continuous indices -0.5 .. n - 0.5)
            p[a] = min(max(candidate[a], -0.5), shape3[a] - 0.5) if shape3[a] > 1 else 0.0
        out, count = _append(out, count, p)
        t_here = interpolate_known(time, state, shape3, p)
        cp = _cell(p, shape3)
        t_cell = known_time(time, state, _flat(cp[0], cp[1], cp[2], shape3))
        if t_cell < lowest:
            lowest = t_cell
    return out, count, _TOO_LONG
