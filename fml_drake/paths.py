"""Paths from arrival times: gradient descent on T, and time parametrisation.

:func:`descend` follows the interpolated, normalised gradient of T from a start to
the goal in fixed arc-length steps. Where the interpolated gradient cannot make
progress (next to a blocked cell, or on a flat spot) it falls back to a move towards
the centre of the face neighbour with the lowest T; a known cell always has one (the
neighbour its value was computed from), so the descent cannot stall, and it never
steps into a blocked cell. It stops on the goal exactly, and raises
:class:`NoPathError` rather than returning a truncated path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fml_drake._cells import base as _base
from fml_drake._cells import block_corner as _corner
from fml_drake._cells import flat as _flat


class NoPathError(RuntimeError):
    """No path joins the start to the goal (unreachable, or the descent failed)."""


# status codes of the compiled descent
_REACHED, _UNREACHABLE, _TOO_LONG = 0, 1, 2


def descend(
    time: np.ndarray,
    known: np.ndarray,
    speed: np.ndarray,
    start_index: np.ndarray,
    goal_index: np.ndarray,
    step: float = 0.25,
    max_steps: int | None = None,
    resolution: float = 1.0,
) -> np.ndarray:
    """Descend the arrival time T from a start to the goal.

    Args:
        time: T, shape (n_1, ..., n_d), d <= 3.
        known: bool array of the same shape, cells whose T is final.
        speed: F, same shape; cells with F <= 0 are never entered.
        start_index, goal_index: continuous indices, shape (d,).
        step: arc-length step in cells.
        resolution: cell edge in the units of T's length (T / resolution is in cells).
        max_steps: cap on the number of steps; by default three times the longest
            path T allows (a path of time T at speed <= 1 is at most T long), plus 100.

    Returns:
        Continuous indices of the path, shape (m, d), from the start to the goal
        (both included exactly); consecutive points are ``step`` apart except the last.

    Raises:
        NoPathError: if the start is not reached by the wave, or the descent does not
            reach the goal within ``max_steps``.
    """
    ndim = time.ndim
    shape3 = np.ones(3, dtype=np.int64)
    shape3[:ndim] = time.shape
    start3 = np.zeros(3)
    start3[:ndim] = start_index
    goal3 = np.zeros(3)
    goal3[:ndim] = goal_index
    t_flat = np.ascontiguousarray(time, dtype=np.float64).reshape(-1)
    k_flat = np.ascontiguousarray(known, dtype=np.bool_).reshape(-1)
    f_flat = np.ascontiguousarray(speed, dtype=np.float64).reshape(-1)
    if max_steps is None:
        start_time = _interpolate_known(t_flat, k_flat, shape3, start3)
        if not np.isfinite(start_time):
            raise NoPathError("the start is not reached by the wave from the goal (it is enclosed)")
        # speed <= 1, so the geodesic is at most start_time long (start_time / h cells)
        max_steps = int(3.0 * start_time / (resolution * step)) + 100
    out = np.empty((int(max_steps) + 2, 3))
    count, status = _descend(t_flat, k_flat, f_flat, shape3, start3, goal3, float(step), int(max_steps), out)
    if status == _UNREACHABLE:
        raise NoPathError("the start is not reached by the wave from the goal (it is enclosed)")
    if status == _TOO_LONG:
        raise NoPathError(
            f"the descent did not reach the goal within {max_steps} steps of {step} cells; "
            "the arrival-time field is inconsistent with the start"
        )
    return out[:count, :ndim].copy()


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
@njit(cache=True)
def _usable(t, known, flat):
    return known[flat] and t[flat] < np.inf


@njit(cache=True)
def _interpolate_known(t, known, shape3, p):
    """Multilinear interpolation of T at p over known corners (renormalised)."""
    idx = np.empty(3, dtype=np.int64)
    total = 0.0
    weight = 0.0
    for corner in range(8):
        w = _corner(p, shape3, corner, idx)
        if w <= 0.0:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if _usable(t, known, flat):
            total += w * t[flat]
            weight += w
    if weight == 0.0:
        return np.inf
    return total / weight


@njit(cache=True)
def _node_gradient(t, known, shape3, i, j, k, g):
    """Gradient of T at a cell centre, from usable neighbours only.

    Central differences, except where T rises through the cell ten times faster on
    one side than on the other (a thin tube between slow cells): there the gentler
    one-sided difference, since the central one would straddle the valley and make
    the descent zig-zag across it. With one usable neighbour, the one-sided
    difference towards it if it is lower.
    """
    c = (i, j, k)
    flat = _flat(i, j, k, shape3)
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    here = t[flat]
    for a in range(3):
        g[a] = 0.0
        if shape3[a] == 1:
            continue
        lo = t[flat - strides[a]] if c[a] > 0 and _usable(t, known, flat - strides[a]) else np.inf
        hi = t[flat + strides[a]] if c[a] < shape3[a] - 1 and _usable(t, known, flat + strides[a]) else np.inf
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
def _gradient(t, known, shape3, p, out):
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
        if not _usable(t, known, flat):
            continue
        _node_gradient(t, known, shape3, idx[0], idx[1], idx[2], g)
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
def _free(t, known, speed, shape3, p):
    c = _cell(p, shape3)
    flat = _flat(c[0], c[1], c[2], shape3)
    return speed[flat] > 0.0 and _usable(t, known, flat)


@njit(cache=True)
def _descend(t, known, speed, shape3, start, goal, step, max_steps, out):
    p = start.copy()
    count = 0
    for a in range(3):
        out[count, a] = p[a]
    count += 1
    c0 = _cell(p, shape3)
    if not _usable(t, known, _flat(c0[0], c0[1], c0[2], shape3)):
        return count, _UNREACHABLE
    # the 2^d seed block around the goal, where T is the straight-line time
    block_lo = np.empty(3)
    for a in range(3):
        block_lo[a] = _base(goal[a], shape3[a]) if shape3[a] > 1 else 0.0
    grad = np.empty(3)
    candidate = np.empty(3)
    fallback_target = np.empty(3)
    in_fallback = False
    t_here = _interpolate_known(t, known, shape3, p)
    for _ in range(max_steps):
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
        if to_goal <= step:
            for a in range(3):
                out[count, a] = goal[a]
            return count + 1, _REACHED
        moved = False
        if in_block:
            # straight to the goal inside the seed block
            for a in range(3):
                candidate[a] = p[a] + step * (goal[a] - p[a]) / to_goal
            moved = True
            in_fallback = False
        if not moved and not in_fallback:
            if _gradient(t, known, shape3, p, grad):
                norm = math.sqrt(grad[0] ** 2 + grad[1] ** 2 + grad[2] ** 2)
                if norm > 0.0 and norm < np.inf:
                    for a in range(3):
                        candidate[a] = p[a] - step * grad[a] / norm
                    if _free(t, known, speed, shape3, candidate):
                        t_next = _interpolate_known(t, known, shape3, candidate)
                        if t_next < t_here:
                            moved = True
            if not moved:
                # towards the centre of the face neighbour with the lowest T
                c = _cell(p, shape3)
                flat = _flat(c[0], c[1], c[2], shape3)
                best = t[flat] if _usable(t, known, flat) else np.inf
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
                        if speed[nb] > 0.0 and _usable(t, known, nb) and t[nb] < best:
                            best = t[nb]
                            best_axis = a
                            best_dir = direction
                for a in range(3):
                    fallback_target[a] = float(c[a])
                if best_axis >= 0:
                    fallback_target[best_axis] += best_dir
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
            else:
                for a in range(3):
                    candidate[a] = p[a] + step * (fallback_target[a] - p[a]) / dist
            moved = True
        for a in range(3):
            # stay inside the grid's box (continuous indices -0.5 .. n - 0.5)
            p[a] = min(max(candidate[a], -0.5), shape3[a] - 0.5) if shape3[a] > 1 else 0.0
            out[count, a] = p[a]
        count += 1
        t_here = _interpolate_known(t, known, shape3, p)
    return count, _TOO_LONG
