r"""Bounded-cost arrival times and paths: one causal march for isotropic and direction-aware FML.

The planner needs the arrival time ``T`` of a wave from the goal only where the path will
run. This module computes it with a single-pass (Dijkstra-ordered) fast marching method
and bounds the work of a query in two steps:

1. **Exact, budgeted.** The wave from the goal is marched in plain arrival-time order
   until the start's neighbourhood is known, but for at most ``budget`` accepted cells.
   Values are exactly those of a march over the whole grid (bit for bit), so a start that
   lies within the budget (one on or near the demonstrations) gets the full-march path.
2. **Corridor.** Otherwise a coarse wave (blocks of ``coarsening``\ :sup:`d` cells) from the
   goal and one from the start give the coarse cells on near-optimal routes,
   ``T_goal + T_start <= (1 + epsilon) T* `` dilated by ``margin`` blocks; the fine wave is
   marched exactly *inside that corridor* until the start is known. Its path is the
   descent on this restricted ``T``: not bit-identical to the full march, but within one
   cell (Hausdorff) of its path and with the same κ to 0.01 on the tested queries
   (``tests/test_eikonal.py``). If the corridor does not connect the start to the goal
   (a coarse block bridged a thin wall) the wave is marched over the whole grid, so the
   planner is complete: a path exists iff the start and the goal are face-connected
   through free cells.

Which branch serves a query, and every value it computes, is a function of the speed
map (or metric), the goal and the start only — never of earlier queries. Caches (the
budgeted wave and the coarse wave of a goal) only save work.

**The update.** Every free cell takes the first-order upwind update of Eq. 2 from its
face neighbours at speed ``F``. A cell that carries a direction-aware metric
:math:`M = (t t^\top / a^2 + I - t t^\top) / F^2` also takes the update of an *obtuse
superbase* (Selling) stencil of its dual metric :math:`D = M^{-1} = F^2 (I + (a^2 - 1)
t t^\top)`: Selling's reduction writes :math:`D = \sum_k \rho_k e_k e_k^\top` with
``d (d + 1) / 2`` integer offsets ``e_k`` and weights :math:`\rho_k \ge 0`, and the update
solves :math:`\sum_k \rho_k \max(0, T - T(x \pm h e_k))^2 = h^2` (Mirebeau's monotone,
causal scheme). The cell keeps the smaller of the two values, so it is never slower than
the isotropic wave at speed ``F`` (``D >= F^2 I``), face connectivity (and so completeness)
holds everywhere, and with ``a = 1`` the march is exactly the isotropic one. Both updates
are causal — a value is never below the values it is computed from — so Dijkstra order
is exact and a march can stop early and resume. A stencil offset whose centre-to-centre
segment touches a blocked cell is not used, so the wave never jumps a wall or an
obstacle's corner.

**The descent** follows ``-grad T`` (isotropic cells; central differences, one-sided
beside unknown cells) or the discrete geodesic direction ``-D grad T`` of the Selling
update (direction-aware cells), interpolated over the cell block around the point, in
fixed arc-length steps. Every step's segment is checked cell by cell against blocked cells
(an exact traversal that counts touched corners and edges); where the direction cannot
make progress the path moves to the centre of the face neighbour with the lowest ``T``
(which a known cell always has), so it cannot stall. It ends exactly on the goal.

Arrays follow :mod:`fml_drake.grid`: cell arrays index ``[i, j(, k)]``; points are
continuous indices (cell centres on whole numbers) of shape ``(d,)`` or ``(m, d)``;
``h`` is the cell edge in world units; ``T`` is world length / speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from fml_drake._heap import pop as _pop
from fml_drake._heap import push_or_decrease as _push

__all__ = [
    "BoundedPlanner",
    "Plan",
    "Wave",
    "direction_metric_dual",
    "selling_decomposition",
]

FAR, TRIAL, KNOWN = 0, 1, 2
# stop reasons of the compiled march
_DONE, _BUDGET, _EMPTY = 0, 1, 2


# -- geometry helpers ------------------------------------------------------------------------
@njit(cache=True)
def _coords(flat, shape3):
    k = flat % shape3[2]
    rest = flat // shape3[2]
    j = rest % shape3[1]
    i = rest // shape3[1]
    return i, j, k


@njit(cache=True)
def _flat(i, j, k, shape3):
    return (i * shape3[1] + j) * shape3[2] + k


@njit(cache=True)
def segment_clear(p, q, shape3, speed):
    """Whether the segment p -> q (continuous indices, 3 entries) touches no blocked cell (speed <= 0).

    Cell ``i`` spans ``[i - 1/2, i + 1/2]`` on each axis. The walk is an exact
    traversal (Amanatides-Woo) that, where the segment passes through an edge or a
    corner, also checks every cell meeting there: touching counts as entering, the
    conservative choice for obstacles. Points outside the grid count as blocked.
    """
    cell = np.empty(3, dtype=np.int64)
    end = np.empty(3, dtype=np.int64)
    step = np.zeros(3, dtype=np.int64)
    t_max = np.full(3, np.inf)
    t_delta = np.full(3, np.inf)
    for a in range(3):
        lo = -0.5
        hi = shape3[a] - 0.5
        if p[a] < lo or p[a] > hi or q[a] < lo or q[a] > hi:
            return False
        u = p[a] + 0.5
        v = q[a] + 0.5
        cell[a] = min(int(math.floor(u)), shape3[a] - 1)
        end[a] = min(int(math.floor(v)), shape3[a] - 1)
        delta = v - u
        if delta > 0.0:
            step[a] = 1
            t_delta[a] = 1.0 / delta
            t_max[a] = (cell[a] + 1 - u) * t_delta[a]
        elif delta < 0.0:
            step[a] = -1
            t_delta[a] = -1.0 / delta
            t_max[a] = (u - cell[a]) * t_delta[a]
            if u == cell[a]:
                # starting exactly on a boundary while moving down: the lower cell is touched now
                t_max[a] = 0.0
    # a point on a cell boundary touches the cells on both sides
    if not _touch_clear(p, shape3, speed):
        return False
    nb = np.empty(3, dtype=np.int64)
    while True:
        t = min(t_max[0], min(t_max[1], t_max[2]))
        if t > 1.0:
            break
        tie = 0
        for a in range(3):
            if t_max[a] <= t + 1e-12:
                tie |= 1 << a
        sub = tie
        while sub > 0:
            inside = True
            for a in range(3):
                nb[a] = cell[a] + (step[a] if (sub >> a) & 1 else 0)
                if nb[a] < 0 or nb[a] >= shape3[a]:
                    inside = False
            if inside and speed[_flat(nb[0], nb[1], nb[2], shape3)] <= 0.0:
                return False
            sub = (sub - 1) & tie
        for a in range(3):
            if (tie >> a) & 1:
                cell[a] += step[a]
                t_max[a] += t_delta[a]
        done = False
        for a in range(3):
            if cell[a] < 0 or cell[a] >= shape3[a]:
                done = True
        if done:
            break
    return _touch_clear(q, shape3, speed)


@njit(cache=True)
def _touch_clear(p, shape3, speed):
    """Whether every cell whose closed box holds point p is free."""
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        u = p[a] + 0.5
        c = int(math.floor(u))
        lo[a] = c
        hi[a] = c
        if u == c:
            lo[a] = c - 1
        lo[a] = max(lo[a], 0)
        hi[a] = min(hi[a], shape3[a] - 1)
    for i in range(lo[0], hi[0] + 1):
        for j in range(lo[1], hi[1] + 1):
            for k in range(lo[2], hi[2] + 1):
                if speed[_flat(i, j, k, shape3)] <= 0.0:
                    return False
    return True


# -- Selling's obtuse superbase ------------------------------------------------------------------
@njit(cache=True)
def _dot(D, u, v, d):
    s = 0.0
    for a in range(d):
        for b in range(d):
            s += u[a] * D[a, b] * v[b]
    return s


@njit(cache=True)
def _selling(D, offsets, weights):
    """Selling's reduction of a symmetric positive definite ``D`` (2x2 or 3x3).

    Writes ``m = d (d + 1) / 2`` integer offsets ``e_k`` and weights ``rho_k >= 0`` with
    ``D = sum_k rho_k e_k e_k^T``. Starts from the superbase (e_1, ..., e_d, -sum) and
    flips any pair with a positive scalar product until the superbase is obtuse; each
    flip lowers the superbase's energy, so the loop ends (after O(log condition) flips).
    """
    d = D.shape[0]
    n = d + 1
    b = np.zeros((n, d))
    for a in range(d):
        b[a, a] = 1.0
        b[d, a] = -1.0
    scale = 0.0
    for a in range(d):
        scale += D[a, a]
    for _ in range(100000):
        changed = False
        for i in range(n):
            for j in range(i + 1, n):
                if _dot(D, b[i], b[j], d) > 1e-13 * scale:
                    bi = b[i].copy()
                    if d == 2:
                        k = 3 - i - j
                        for a in range(d):
                            b[k, a] = bi[a] - b[j, a]
                            b[i, a] = -bi[a]
                    else:
                        for l in range(n):
                            if l != i and l != j:
                                for a in range(d):
                                    b[l, a] += bi[a]
                        for a in range(d):
                            b[i, a] = -bi[a]
                    changed = True
        if not changed:
            break
    r = 0
    ks = np.empty(2, dtype=np.int64)
    for i in range(n):
        for j in range(i + 1, n):
            weights[r] = max(-_dot(D, b[i], b[j], d), 0.0)
            if d == 2:
                k = 3 - i - j
                offsets[r, 0] = -int(b[k, 1])
                offsets[r, 1] = int(b[k, 0])
            else:
                c = 0
                for l in range(n):
                    if l != i and l != j:
                        ks[c] = l
                        c += 1
                u = b[ks[0]]
                v = b[ks[1]]
                offsets[r, 0] = int(u[1] * v[2] - u[2] * v[1])
                offsets[r, 1] = int(u[2] * v[0] - u[0] * v[2])
                offsets[r, 2] = int(u[0] * v[1] - u[1] * v[0])
            r += 1


def selling_decomposition(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets ``e`` (m, d) and weights ``rho`` (m,) with ``D = sum_k rho_k e_k e_k^T``.

    Args:
        D: symmetric positive definite (d, d), d = 2 or 3.
    """
    D = np.ascontiguousarray(D, dtype=float)
    d = D.shape[0]
    if D.shape not in ((2, 2), (3, 3)):
        raise ValueError(f"D must be 2x2 or 3x3, got {D.shape}")
    m = d * (d + 1) // 2
    offsets = np.zeros((m, d), dtype=np.int64)
    weights = np.zeros(m)
    _selling(D, offsets, weights)
    return offsets, weights


@njit(cache=True)
def _build_stencils(cells, dual, shape3, speed, d, st_w, st_nb):
    """Selling weights and the two neighbours (+e, -e) of every stencil offset of each cell.

    A neighbour is -1 (unusable) if it lies outside the grid, is blocked, or the segment
    between the two centres touches a blocked cell.
    """
    m = d * (d + 1) // 2
    offsets = np.zeros((m, d), dtype=np.int64)
    weights = np.zeros(m)
    D = np.zeros((d, d))
    p = np.zeros(3)
    q = np.zeros(3)
    nb = np.zeros(3, dtype=np.int64)
    for n in range(cells.shape[0]):
        x = cells[n]
        for a in range(d):
            for b in range(d):
                D[a, b] = dual[n, a, b]
        _selling(D, offsets, weights)
        i, j, k = _coords(x, shape3)
        c = (i, j, k)
        for r in range(m):
            st_w[n, r] = weights[r]
            for side in range(2):
                sign = 1 if side == 0 else -1
                inside = True
                for a in range(3):
                    o = sign * offsets[r, a] if a < d else 0
                    nb[a] = c[a] + o
                    if nb[a] < 0 or nb[a] >= shape3[a]:
                        inside = False
                flat = -1
                if inside and weights[r] > 0.0:
                    flat = _flat(nb[0], nb[1], nb[2], shape3)
                    for a in range(3):
                        p[a] = c[a]
                        q[a] = nb[a]
                    if speed[flat] <= 0.0 or not segment_clear(p, q, shape3, speed):
                        flat = -1
                st_nb[n, 2 * r + side] = flat


def direction_metric_dual(speed: np.ndarray, tangents: np.ndarray, anisotropy: float) -> np.ndarray:
    r"""Dual metrics :math:`D = M^{-1} = F^2 (I + (a^2 - 1) t t^\top)` of direction-aware cells.

    Args:
        speed: (n,) F of the cells, > 0.
        tangents: (n, d) unit tangents of the demonstrations at the cells.
        anisotropy: a >= 1.

    Returns:
        (n, d, d) tensors.
    """
    speed = np.asarray(speed, dtype=float).reshape(-1)
    t = np.asarray(tangents, dtype=float)
    d = t.shape[1]
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    t = np.divide(t, norm, out=np.zeros_like(t), where=norm > 0)
    tt = t[:, :, None] * t[:, None, :]
    return speed[:, None, None] ** 2 * (np.eye(d)[None] + (float(anisotropy) ** 2 - 1.0) * tt)


# -- the march --------------------------------------------------------------------------------------
@njit(cache=True)
def _axis_min(time, state, flat, c, n_axis, stride):
    best = np.inf
    if c > 0:
        nb = flat - stride
        if state[nb] == KNOWN:
            best = time[nb]
    if c < n_axis - 1:
        nb = flat + stride
        if state[nb] == KNOWN and time[nb] < best:
            best = time[nb]
    return best


@njit(cache=True)
def _face_update(f, shape3, h, time, state, flat, i, j, k):
    """First-order upwind update (Eq. 2) from the known face neighbours, speed f."""
    s0 = shape3[1] * shape3[2]
    s1 = shape3[2]
    a0 = _axis_min(time, state, flat, i, shape3[0], s0) if shape3[0] > 1 else np.inf
    a1 = _axis_min(time, state, flat, j, shape3[1], s1) if shape3[1] > 1 else np.inf
    a2 = _axis_min(time, state, flat, k, shape3[2], 1) if shape3[2] > 1 else np.inf
    if a0 > a1:
        a0, a1 = a1, a0
    if a1 > a2:
        a1, a2 = a2, a1
    if a0 > a1:
        a0, a1 = a1, a0
    if a0 == np.inf:
        return np.inf
    rhs = h / f
    t = a0 + rhs
    if t <= a1:
        return t
    sum1 = a0 + a1
    sum2 = a0 * a0 + a1 * a1
    disc = sum1 * sum1 - 2.0 * (sum2 - rhs * rhs)
    t = 0.5 * (sum1 + math.sqrt(disc))
    if t <= a2:
        return t
    sum1 += a2
    sum2 += a2 * a2
    disc = sum1 * sum1 - 3.0 * (sum2 - rhs * rhs)
    return (sum1 + math.sqrt(disc)) / 3.0


@njit(cache=True)
def _selling_update(q, st_w, st_nb, time, state, h, m):
    """Solve sum_k rho_k max(0, t - T_k)^2 = h^2, T_k the smaller known value at +-e_k."""
    vals = np.empty(m)
    ws = np.empty(m)
    n = 0
    for r in range(m):
        a = np.inf
        n1 = st_nb[q, 2 * r]
        n2 = st_nb[q, 2 * r + 1]
        if n1 >= 0 and state[n1] == KNOWN:
            a = time[n1]
        if n2 >= 0 and state[n2] == KNOWN and time[n2] < a:
            a = time[n2]
        if a < np.inf and st_w[q, r] > 0.0:
            p = n
            while p > 0 and vals[p - 1] > a:
                vals[p] = vals[p - 1]
                ws[p] = ws[p - 1]
                p -= 1
            vals[p] = a
            ws[p] = st_w[q, r]
            n += 1
    if n == 0:
        return np.inf
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    t = np.inf
    for r in range(n):
        w = ws[r]
        s0 += w
        s1 += w * vals[r]
        s2 += w * vals[r] * vals[r]
        disc = s1 * s1 - s0 * (s2 - h * h)
        if disc < 0.0:
            disc = 0.0
        t = (s1 + math.sqrt(disc)) / s0
        if r + 1 < n and t <= vals[r + 1]:
            return t
    return t


@njit(cache=True)
def _value(x, speed, shape3, h, time, state, aniso_of, st_w, st_nb, m):
    i, j, k = _coords(x, shape3)
    t = _face_update(speed[x], shape3, h, time, state, x, i, j, k)
    q = aniso_of[x]
    if q >= 0:
        ts = _selling_update(q, st_w, st_nb, time, state, h, m)
        if ts < t:
            t = ts
    return t


@njit(cache=True)
def _relax(x, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs):
    if state[x] == KNOWN or speed[x] <= 0.0 or not domain[x]:
        return
    t = _value(x, speed, shape3, h, time, state, aniso_of, st_w, st_nb, m)
    if t < time[x]:
        time[x] = t
        state[x] = TRIAL
        _push(hc, hk, hp, hs, x, t)


@njit(cache=True)
def _accept(y, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev, hc, hk, hp, hs):
    """Mark y known and update the cells whose stencils hold it."""
    state[y] = KNOWN
    i, j, k = _coords(y, shape3)
    s0 = shape3[1] * shape3[2]
    s1 = shape3[2]
    if i > 0:
        _relax(y - s0, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    if i < shape3[0] - 1:
        _relax(y + s0, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    if j > 0:
        _relax(y - s1, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    if j < shape3[1] - 1:
        _relax(y + s1, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    if k > 0:
        _relax(y - 1, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    if k < shape3[2] - 1:
        _relax(y + 1, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)
    for r in range(rev_ptr[y], rev_ptr[y + 1]):
        _relax(rev[r], speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, hc, hk, hp, hs)


@njit(cache=True)
def _march(speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev,
           hc, hk, hp, hs, counter, wanted, budget):
    """Accept cells in arrival-time order until the wanted cells are known, then finish ties.

    ``wanted`` are sorted, duplicate-free flat cells (empty: march until the heap is
    empty). Once all are known, the march goes on while the smallest trial value is
    ``<=`` the largest wanted value, so every cell with ``T <= theta`` is known whatever
    the order of equal keys. ``counter[0]`` counts accepted cells over the wave's life;
    the march stops when it reaches ``budget``. Returns (reason, theta).
    """
    remaining = 0
    theta = -np.inf
    for w in wanted:
        if state[w] == KNOWN:
            if time[w] > theta:
                theta = time[w]
        else:
            remaining += 1
    check = wanted.size > 0
    while True:
        if hs[0] == 0:
            return _EMPTY, theta
        if check and remaining == 0:
            if hk[0] > theta:
                return _DONE, theta
        if counter[0] >= budget:
            return _BUDGET, theta
        y = _pop(hc, hk, hp, hs)
        counter[0] += 1
        _accept(y, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev, hc, hk, hp, hs)
        if check and remaining > 0 and y >= wanted[0] and y <= wanted[-1]:
            p = np.searchsorted(wanted, y)
            if p < wanted.size and wanted[p] == y:
                remaining -= 1
                if time[y] > theta:
                    theta = time[y]


@njit(cache=True)
def _march_below(speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev,
                 hc, hk, hp, hs, counter, bound):
    while hs[0] > 0 and hk[0] <= bound:
        y = _pop(hc, hk, hp, hs)
        counter[0] += 1
        _accept(y, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev, hc, hk, hp, hs)


@njit(cache=True)
def _seed(speed, domain, shape3, h, seed3, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev,
          hc, hk, hp, hs, inverse_metric, seeded):
    """Initialise the 2^d block round the seed with straight-line times, then its neighbours.

    A block cell is seeded only if the segment from the seed to its centre touches no
    blocked cell (it is marched like any other cell otherwise). Isotropic cells take
    ``|c - seed| h / F_avg`` (F_avg the mean of the cell's and the seed's interpolated
    speed, as the isotropic solver of :mod:`fml_drake.waves` does); direction-aware ones
    ``h sqrt(delta^T F^2 M delta) / F_avg``, the same with the metric's shape.
    """
    idx = np.empty(3, dtype=np.int64)
    base = np.empty(3, dtype=np.int64)
    frac = np.empty(3)
    for a in range(3):
        if shape3[a] == 1:
            base[a] = 0
            frac[a] = 0.0
        else:
            b = int(math.floor(seed3[a]))
            b = min(max(b, 0), shape3[a] - 2)
            base[a] = b
            frac[a] = min(max(seed3[a] - b, 0.0), 1.0)
    seed_speed = 0.0
    weight_sum = 0.0
    for corner in range(8):
        w = 1.0
        ok = True
        for a in range(3):
            off = (corner >> a) & 1
            if shape3[a] == 1 and off == 1:
                ok = False
                break
            idx[a] = base[a] + off
            if shape3[a] > 1:
                w *= frac[a] if off == 1 else 1.0 - frac[a]
        if not ok:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if speed[flat] > 0.0:
            seed_speed += w * speed[flat]
            weight_sum += w
    if weight_sum > 0.0:
        seed_speed /= weight_sum
    centre = np.empty(3)
    n_seeded = 0
    for corner in range(8):
        ok = True
        for a in range(3):
            off = (corner >> a) & 1
            if shape3[a] == 1 and off == 1:
                ok = False
                break
            idx[a] = base[a] + off
        if not ok:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if speed[flat] <= 0.0 or not domain[flat] or state[flat] == KNOWN:
            continue
        for a in range(3):
            centre[a] = idx[a]
        if not segment_clear(seed3, centre, shape3, speed):
            continue
        q = aniso_of[flat]
        if q >= 0:
            # the metric's shape F^2 M at the cell, its scale from the mean speed as below
            quad = 0.0
            f2 = speed[flat] * speed[flat]
            for a in range(3):
                for b in range(3):
                    quad += (idx[a] - seed3[a]) * f2 * inverse_metric[q, a, b] * (idx[b] - seed3[b])
            time[flat] = h * math.sqrt(max(quad, 0.0)) / (0.5 * (speed[flat] + seed_speed))
        else:
            dist2 = 0.0
            for a in range(3):
                dd = (idx[a] - seed3[a]) * h
                dist2 += dd * dd
            time[flat] = math.sqrt(dist2) / (0.5 * (speed[flat] + seed_speed))
        state[flat] = KNOWN
        seeded[n_seeded] = flat
        n_seeded += 1
    for s in range(n_seeded):
        # neighbours of the seeded cells become trial cells (the seeded ones are known)
        y = seeded[s]
        _accept(y, speed, domain, shape3, h, time, state, aniso_of, st_w, st_nb, m, rev_ptr, rev, hc, hk, hp, hs)
    return n_seeded


# -- the wave object -------------------------------------------------------------------------------
class Wave:
    """A resumable march from one seed under a speed map, optionally direction-aware in some cells.

    Args:
        speed: F per cell, shape (n_1, ..., n_d), d <= 3, values >= 0 (0 = blocked).
        resolution: cell edge ``h``.
        seed_index: continuous index of the seed (the goal), shape (d,), in a free cell.
        stencils: optional :class:`_Stencils` of direction-aware cells (from
            :meth:`BoundedPlanner` or :func:`_make_stencils`).
        domain: optional bool array of ``speed``'s shape; the wave stays inside it.

    Attributes:
        time: flat T, ``inf`` where not reached; final where ``state == KNOWN``.
        state: flat int8, FAR / TRIAL / KNOWN.
        accepted: cells accepted so far.
    """

    def __init__(self, speed, resolution, seed_index, stencils=None, domain=None):
        speed = np.ascontiguousarray(speed, dtype=np.float64)
        self.shape = speed.shape
        self.ndim = speed.ndim
        self.shape3 = _shape3(speed.shape)
        self.h = float(resolution)
        self.speed = speed.reshape(-1)
        n = self.speed.size
        self.domain = _all_true(n) if domain is None else np.ascontiguousarray(domain, dtype=np.bool_).reshape(-1)
        self.stencils = _empty_stencils(n, self.ndim) if stencils is None else stencils
        self.time = np.full(n, np.inf)
        self.state = np.zeros(n, dtype=np.int8)
        # heap arrays: 32-bit cells and positions (grids below 2^31 cells) keep a 150³ wave near 90 MB
        self._hc = np.empty(n, dtype=np.int32)
        self._hk = np.empty(n, dtype=np.float64)
        self._hp = np.full(n, -1, dtype=np.int32)
        self._hs = np.zeros(1, dtype=np.int64)
        self._counter = np.zeros(1, dtype=np.int64)
        seed3 = np.zeros(3)
        seed3[: self.ndim] = np.asarray(seed_index, dtype=float).reshape(-1)
        self.seed3 = seed3
        s = self.stencils
        self._seeded = np.zeros(8, dtype=np.int64)
        self.n_seeded = int(_seed(self.speed, self.domain, self.shape3, self.h, seed3, self.time, self.state,
                                  s.aniso_of, s.weights, s.neighbours, s.m, s.rev_ptr, s.rev,
                                  self._hc, self._hk, self._hp, self._hs, s.inverse_metric, self._seeded))

    @property
    def accepted(self) -> int:
        return int(self._counter[0])

    def seeds(self) -> np.ndarray:
        """Flat cells initialised from the seed (the block round it, where clear)."""
        return self._seeded[: self.n_seeded]

    def march(self, wanted=None, budget: int | None = None) -> tuple[str, float]:
        """Advance until the ``wanted`` flat cells are known (and ties at their largest T).

        Args:
            wanted: flat cell indices; None marches until the heap is empty.
            budget: stop once this many cells have been accepted over the wave's life.

        Returns:
            (reason, theta): reason ``"done"``, ``"budget"`` or ``"empty"``; theta the
            largest T among the known wanted cells (-inf if none).
        """
        wanted = np.unique(np.asarray([] if wanted is None else wanted, dtype=np.int64))
        budget = np.iinfo(np.int64).max if budget is None else int(budget)
        s = self.stencils
        reason, theta = _march(self.speed, self.domain, self.shape3, self.h, self.time, self.state,
                               s.aniso_of, s.weights, s.neighbours, s.m, s.rev_ptr, s.rev,
                               self._hc, self._hk, self._hp, self._hs, self._counter, wanted, budget)
        return ("done", "budget", "empty")[reason], float(theta)

    def march_below(self, bound: float) -> None:
        """Advance until every cell with ``T <= bound`` is known (cells above may stay trial)."""
        s = self.stencils
        _march_below(self.speed, self.domain, self.shape3, self.h, self.time, self.state,
                     s.aniso_of, s.weights, s.neighbours, s.m, s.rev_ptr, s.rev,
                     self._hc, self._hk, self._hp, self._hs, self._counter, float(bound))

    @property
    def arrival_time(self) -> np.ndarray:
        return self.time.reshape(self.shape)

    @property
    def known(self) -> np.ndarray:
        return (self.state == KNOWN).reshape(self.shape)


@dataclass
class _Stencils:
    aniso_of: np.ndarray  # (n,) row of each direction-aware cell, -1 elsewhere
    weights: np.ndarray  # (n_aniso, m)
    neighbours: np.ndarray  # (n_aniso, 2 m) flat cells at +e_k, -e_k; -1 unusable
    inverse_metric: np.ndarray  # (n_aniso, 3, 3) M (padded), for the seed block
    rev_ptr: np.ndarray  # (n + 1,) CSR: cells whose stencil holds a cell
    rev: np.ndarray
    m: int
    cells: np.ndarray  # (n_aniso,) flat indices


def _shape3(shape) -> np.ndarray:
    shape3 = np.ones(3, dtype=np.int64)
    shape3[: len(shape)] = shape
    return shape3


def _all_true(n):
    return np.ones(n, dtype=np.bool_)


def _empty_stencils(n, d) -> _Stencils:
    m = d * (d + 1) // 2
    return _Stencils(np.full(n, -1, dtype=np.int64), np.zeros((0, m)), np.zeros((0, 2 * m), dtype=np.int64),
                     np.zeros((0, 3, 3)), np.zeros(n + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), m,
                     np.zeros(0, dtype=np.int64))


def _make_stencils(shape, speed_flat, cells, dual) -> _Stencils:
    """Selling stencils of the direction-aware ``cells`` (flat) with dual metrics (n, d, d)."""
    d = len(shape)
    n = int(np.prod(shape))
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) == 0:
        return _empty_stencils(n, d)
    m = d * (d + 1) // 2
    shape3 = _shape3(shape)
    weights = np.zeros((len(cells), m))
    neighbours = np.zeros((len(cells), 2 * m), dtype=np.int64)
    dual = np.ascontiguousarray(dual, dtype=float)
    _build_stencils(cells, dual, shape3, speed_flat, d, weights, neighbours)
    aniso_of = np.full(n, -1, dtype=np.int64)
    aniso_of[cells] = np.arange(len(cells))
    owner = np.repeat(cells, 2 * m)
    flat_nb = neighbours.reshape(-1)
    ok = flat_nb >= 0
    owner, flat_nb = owner[ok], flat_nb[ok]
    order = np.argsort(flat_nb, kind="stable")
    rev = np.ascontiguousarray(owner[order])
    rev_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat_nb, minlength=n), out=rev_ptr[1:])
    inverse = np.zeros((len(cells), 3, 3))
    inverse[:, :d, :d] = np.linalg.inv(dual)
    return _Stencils(aniso_of, weights, neighbours, inverse, rev_ptr, rev, m, cells)


# -- descent -------------------------------------------------------------------------------------
@njit(cache=True)
def _usable(time, state, theta, flat):
    return state[flat] == KNOWN and time[flat] <= theta


@njit(cache=True)
def _interp(time, state, theta, shape3, p):
    """Multilinear interpolation of T at p over usable corners (renormalised); inf if none."""
    base = np.empty(3, dtype=np.int64)
    frac = np.empty(3)
    for a in range(3):
        if shape3[a] == 1:
            base[a] = 0
            frac[a] = 0.0
        else:
            b = int(math.floor(p[a]))
            b = min(max(b, 0), shape3[a] - 2)
            base[a] = b
            frac[a] = min(max(p[a] - b, 0.0), 1.0)
    total = 0.0
    weight = 0.0
    for corner in range(8):
        w = 1.0
        ok = True
        idx0 = 0
        idx1 = 0
        idx2 = 0
        for a in range(3):
            off = (corner >> a) & 1
            if shape3[a] == 1:
                if off == 1:
                    ok = False
                    break
                continue
            w *= frac[a] if off == 1 else 1.0 - frac[a]
            if a == 0:
                idx0 = base[0] + off
            elif a == 1:
                idx1 = base[1] + off
            else:
                idx2 = base[2] + off
        if not ok or w <= 0.0:
            continue
        flat = _flat(idx0, idx1, idx2, shape3)
        if _usable(time, state, theta, flat):
            total += w * time[flat]
            weight += w
    if weight == 0.0:
        return np.inf
    return total / weight


@njit(cache=True)
def _node_direction(time, state, theta, speed, shape3, h, aniso_of, st_w, st_nb, m, x, g):
    """Descent direction at the centre of cell x (index units): -grad T, or -D grad T of its Selling update."""
    for a in range(3):
        g[a] = 0.0
    i, j, k = _coords(x, shape3)
    c = (i, j, k)
    here = time[x]
    q = aniso_of[x]
    if q >= 0:
        t_face = _face_update(speed[x], shape3, h, time, state, x, i, j, k)
        # the Selling part serves where it gave the cell its value
        t_sell = _selling_update(q, st_w, st_nb, time, state, h, m)
        if t_sell <= t_face:
            any_dir = False
            for r in range(m):
                best = np.inf
                nb = -1
                n1 = st_nb[q, 2 * r]
                n2 = st_nb[q, 2 * r + 1]
                if n1 >= 0 and _usable(time, state, theta, n1):
                    best = time[n1]
                    nb = n1
                if n2 >= 0 and _usable(time, state, theta, n2) and time[n2] < best:
                    best = time[n2]
                    nb = n2
                if nb >= 0 and best < here:
                    ni, nj, nk = _coords(nb, shape3)
                    w = st_w[q, r] * (here - best)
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
        lo = np.inf
        hi = np.inf
        if c[a] > 0 and _usable(time, state, theta, x - strides[a]):
            lo = time[x - strides[a]]
        if c[a] < shape3[a] - 1 and _usable(time, state, theta, x + strides[a]):
            hi = time[x + strides[a]]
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
def _direction(time, state, theta, speed, shape3, h, aniso_of, st_w, st_nb, m, p, out):
    """Multilinear interpolation of the unit node directions of the cell block round p."""
    g = np.empty(3)
    base = np.empty(3, dtype=np.int64)
    frac = np.empty(3)
    for a in range(3):
        out[a] = 0.0
        if shape3[a] == 1:
            base[a] = 0
            frac[a] = 0.0
        else:
            b = int(math.floor(p[a]))
            b = min(max(b, 0), shape3[a] - 2)
            base[a] = b
            frac[a] = min(max(p[a] - b, 0.0), 1.0)
    weight = 0.0
    idx = np.empty(3, dtype=np.int64)
    for corner in range(8):
        w = 1.0
        ok = True
        for a in range(3):
            off = (corner >> a) & 1
            if shape3[a] == 1:
                if off == 1:
                    ok = False
                    break
                idx[a] = 0
                continue
            idx[a] = base[a] + off
            w *= frac[a] if off == 1 else 1.0 - frac[a]
        if not ok or w <= 0.0:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if not _usable(time, state, theta, flat):
            continue
        if not _node_direction(time, state, theta, speed, shape3, h, aniso_of, st_w, st_nb, m, flat, g):
            continue
        norm = math.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
        for a in range(3):
            out[a] += w * g[a] / norm
        weight += w
    return weight > 0.0


@njit(cache=True)
def _nearest_cell(p, shape3):
    c = np.empty(3, dtype=np.int64)
    for a in range(3):
        v = int(math.floor(p[a] + 0.5))
        c[a] = min(max(v, 0), shape3[a] - 1)
    return c


@njit(cache=True)
def _lower_neighbour(time, state, theta, shape3, aniso_of, st_nb, m, x):
    """The usable face or stencil neighbour of x with the lowest T below T[x]; -1 if none.

    A known cell's value came from such a neighbour (a face neighbour, or for a
    direction-aware cell one of its stencil's), and the segment between the two centres
    is clear (face neighbours share a face; stencil offsets were kept only if clear).
    """
    i, j, k = _coords(x, shape3)
    c = (i, j, k)
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    best = time[x]
    found = -1
    for a in range(3):
        for direction in (-1, 1):
            n = c[a] + direction
            if n < 0 or n >= shape3[a]:
                continue
            nb = x + direction * strides[a]
            if _usable(time, state, theta, nb) and time[nb] < best:
                best = time[nb]
                found = nb
    q = aniso_of[x]
    if q >= 0:
        for r in range(2 * m):
            nb = st_nb[q, r]
            if nb >= 0 and _usable(time, state, theta, nb) and time[nb] < best:
                best = time[nb]
                found = nb
    return found


@njit(cache=True)
def _descend(time, state, theta, speed, shape3, h, aniso_of, st_w, st_nb, m, start, goal, step, max_steps,
             patience, out):
    """Descent from start to goal (continuous indices, 3 entries). Returns (count, status).

    Gradient steps are taken while they lower the interpolated T and reach cells of lower
    T within ``patience`` steps. Otherwise the path goes to its cell's centre and on from
    centre to centre to the neighbour of lowest T (:func:`_lower_neighbour`) until it is
    below the T at which it left the gradient: each such phase ends lower than it began,
    so the path cannot cycle. Status 0 reached, 1 the start is not usable, 2 step cap.
    """
    p = start.copy()
    count = 0
    for a in range(3):
        out[count, a] = p[a]
    count += 1
    c0 = _nearest_cell(p, shape3)
    if not _usable(time, state, theta, _flat(c0[0], c0[1], c0[2], shape3)):
        return count, 1
    v = np.empty(3)
    candidate = np.empty(3)
    target = np.empty(3)
    discrete = False
    have_target = False
    entry = np.inf
    t_here = _interp(time, state, theta, shape3, p)
    lowest_cell = np.inf
    since_lower = 0
    for _ in range(max_steps):
        to_goal = 0.0
        for a in range(3):
            to_goal += (goal[a] - p[a]) ** 2
        to_goal = math.sqrt(to_goal)
        c = _nearest_cell(p, shape3)
        x = _flat(c[0], c[1], c[2], shape3)
        if time[x] < lowest_cell:
            lowest_cell = time[x]
            since_lower = 0
        else:
            since_lower += 1
        if to_goal <= 1.0 and segment_clear(p, goal, shape3, speed):
            # the seed block: straight to the goal
            if to_goal <= step:
                for a in range(3):
                    out[count, a] = goal[a]
                return count + 1, 0
            for a in range(3):
                candidate[a] = p[a] + step * (goal[a] - p[a]) / to_goal
        else:
            moved = False
            if not discrete and since_lower <= patience and \
                    _direction(time, state, theta, speed, shape3, h, aniso_of, st_w, st_nb, m, p, v):
                norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                if norm > 1e-12:
                    for a in range(3):
                        candidate[a] = p[a] + step * v[a] / norm
                        if shape3[a] == 1:
                            candidate[a] = 0.0
                    if segment_clear(p, candidate, shape3, speed):
                        cc = _nearest_cell(candidate, shape3)
                        if _usable(time, state, theta, _flat(cc[0], cc[1], cc[2], shape3)):
                            if _interp(time, state, theta, shape3, candidate) < t_here:
                                moved = True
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
                        nxt = _lower_neighbour(time, state, theta, shape3, aniso_of, st_nb, m, x)
                        if nxt < 0:
                            return count, 2
                    ti, tj, tk = _coords(nxt, shape3)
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
                    tf = time[_flat(int(target[0]), int(target[1]), int(target[2]), shape3)]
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
        t_here = _interp(time, state, theta, shape3, p)
    return count, 2


# -- the planner ------------------------------------------------------------------------------------
@dataclass
class Plan:
    """One query's outcome.

    Attributes:
        path: (m, d) continuous indices from the start to the goal (both exact).
        mode: ``"exact"`` (budgeted full-march values), ``"corridor"`` (exact march
            inside the coarse corridor) or ``"full"`` (the corridor could not serve).
        arrival_time: T interpolated at the start.
        cells: fine cells accepted for this query (0 when a cached wave served it).
    """

    path: np.ndarray
    mode: str
    arrival_time: float
    cells: int


class NoPath(RuntimeError):
    """The start and the goal are not connected through free cells."""


class BoundedPlanner:
    """Paths from any start to one goal at a cost bounded by the query's corridor, not the grid.

    Args:
        speed: F per cell (d = 2 or 3), 0 on blocked cells.
        resolution: cell edge ``h``.
        goal_index: continuous index of the goal, shape (d,), in a free cell.
        aniso_cells: optional flat indices of direction-aware cells (the tube).
        aniso_dual: their dual metrics ``D = M^-1``, shape (n, d, d)
            (:func:`direction_metric_dual`).
        budget: cells the exact wave from the goal may accept before a query falls back
            to the corridor.
        coarsening: edge of a coarse block in cells.
        epsilon: relative slack of the near-optimal coarse set.
        margin: dilation of that set, in coarse blocks.
        step: arc-length step of the descent, cells.
    """

    def __init__(self, speed, resolution, goal_index, *, aniso_cells=None, aniso_dual=None,
                 budget: int = 150_000, coarsening: int = 4, epsilon: float = 0.02, margin: int = 1,
                 sources_slack: float = 1.0, step: float = 0.25):
        speed = np.ascontiguousarray(speed, dtype=np.float64)
        if speed.ndim not in (2, 3):
            raise ValueError(f"the planner works on 2-D and 3-D grids, got {speed.ndim}-D")
        self.speed = speed
        self.shape = speed.shape
        self.ndim = speed.ndim
        self.h = float(resolution)
        self.goal = np.asarray(goal_index, dtype=float).reshape(-1)
        self.budget = int(budget)
        self.coarsening = int(coarsening)
        self.epsilon = float(epsilon)
        self.margin = int(margin)
        self.sources_slack = float(sources_slack)
        self.step = float(step)
        flat = speed.reshape(-1)
        self._fastest = max(1.0, float(np.max(flat)))
        # the coarse guide is isotropic: a direction-aware cell enters it at its largest
        # speed (along the demonstrations), so the guide never prices the tube too dear
        self._guide = speed
        if aniso_cells is not None and len(aniso_cells):
            self.stencils = _make_stencils(self.shape, flat, aniso_cells, aniso_dual)
            fastest = np.sqrt(np.linalg.eigvalsh(np.asarray(aniso_dual, dtype=float))[:, -1])
            self._fastest = max(self._fastest, float(np.max(fastest)))
            guide = speed.copy().reshape(-1)
            guide[self.stencils.cells] = np.maximum(guide[self.stencils.cells], fastest)
            self._guide = guide.reshape(self.shape)
        else:
            self.stencils = _empty_stencils(flat.size, self.ndim)
        self._exact_wave = None  # the budgeted wave from the goal, made on first use
        self._coarse = None  # (coarse speed, coarse goal wave), built on first use
        self._coarse_sorted = None

    # -- queries ------------------------------------------------------------------------------
    def plan(self, start_index) -> Plan:
        """Path from ``start_index`` (continuous index, (d,)) to the goal.

        Raises:
            NoPath: the start is not connected to the goal.
        """
        start = np.asarray(start_index, dtype=float).reshape(-1)
        if start.shape != (self.ndim,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start must be a finite continuous index of shape ({self.ndim},), got {start_index!r}")
        if np.any(start < -0.5) or np.any(start > np.asarray(self.shape) - 0.5):
            raise ValueError(f"start {start.tolist()} lies outside the grid")
        cell = np.clip(np.floor(start + 0.5).astype(int), 0, np.asarray(self.shape) - 1)
        if self.speed[tuple(cell)] <= 0:
            raise ValueError(f"start {start.tolist()} lies in a blocked cell {cell.tolist()}")
        wanted = self._neighbourhood(start)
        if self._exact_estimate(start) <= self.budget:
            before = self._exact.accepted
            reason, theta = self._exact.march(wanted, budget=self.budget)
            if reason != "budget" and self._start_known(self._exact, start):
                return self._finish(self._exact, theta, start, "exact", self._exact.accepted - before)
            if reason == "empty" and not self._start_known(self._exact, start):
                raise NoPath("the start is not connected to the goal through free cells")
        domain = self.corridor(start)
        wave = Wave(self.speed, self.h, self.goal, self.stencils, domain=domain)
        reason, theta = wave.march(wanted[domain.reshape(-1)[wanted]])
        if self._start_known(wave, start):
            return self._finish(wave, theta, start, "corridor", wave.accepted)
        wave = Wave(self.speed, self.h, self.goal, self.stencils)
        reason, theta = wave.march(wanted)
        if not self._start_known(wave, start):
            raise NoPath("the start is not connected to the goal through free cells")
        return self._finish(wave, theta, start, "full", wave.accepted)

    def corridor(self, start_index, margin: int | None = None) -> np.ndarray:
        """Fine cells of the query's corridor (bool, grid shape).

        The union of (a) the coarse chain from the start down the coarse goal wave to the
        goal (face neighbours of decreasing T, so it is connected) and (b) the coarse
        blocks on near-optimal routes, ``T_goal + T_start <= (1 + epsilon) T*``, dilated by
        ``margin`` blocks (default :attr:`margin`), plus the cell blocks round the start
        and the goal.
        """
        from scipy import ndimage

        margin = self.margin if margin is None else int(margin)
        coarse_speed, goal_wave, c_goal = self._coarse_goal()
        c = self.coarsening
        c_start = (np.asarray(start_index, dtype=float) + 0.5) / c - 0.5
        start_wave = Wave(coarse_speed, self.h * c, c_start)
        # cells with T_start above T_goal(start) (1 + epsilon) + slack cannot join the band
        start_cell = np.clip(np.floor(c_start + 0.5).astype(int), 0, np.asarray(coarse_speed.shape) - 1)
        reach = float(goal_wave.arrival_time[tuple(start_cell)])
        slowness = 1.0 / _seed_speed(coarse_speed, goal_wave) + 1.0 / _seed_speed(coarse_speed, start_wave)
        if np.isfinite(reach):
            # best <= reach + T_start(start cell) <= reach + h c / F_start, so every cell of
            # the band (and the minimum) has T_start below this bound: the band is the one
            # a start wave over the whole coarse grid gives
            bound = (reach + self.h * c * slowness) * (1.0 + self.epsilon) + self.sources_slack * self.h * c * slowness
            start_wave.march_below(bound)
        else:
            start_wave.march()
        total = goal_wave.time + np.where(start_wave.state == KNOWN, start_wave.time, np.inf)
        best = float(np.min(total))
        # relative slack for route choice, absolute slack for the coarse wave's error
        # near its point sources (a few blocks' travel time at the endpoints' speed)
        slack = self.epsilon * best + self.sources_slack * self.h * c * slowness
        band = total <= best + slack
        start_cell = np.clip(np.floor(c_start + 0.5).astype(int), 0, np.asarray(coarse_speed.shape) - 1)
        _coarse_chain(goal_wave.time, goal_wave.state, goal_wave.shape3,
                      int(np.ravel_multi_index(tuple(start_cell), coarse_speed.shape)), band)
        band = band.reshape(coarse_speed.shape)
        if margin > 0:
            band = ndimage.binary_dilation(band, iterations=margin,
                                           structure=np.ones((3,) * self.ndim, dtype=bool))
        fine = band
        for axis in range(self.ndim):
            fine = np.repeat(fine, c, axis=axis)
        fine = fine[tuple(slice(0, n) for n in self.shape)]
        # the cell blocks round the start and the goal always belong to it
        for point in (np.asarray(start_index, dtype=float), self.goal):
            lo = np.maximum(np.floor(point).astype(int) - 1, 0)
            hi = np.minimum(np.floor(point).astype(int) + 3, self.shape)
            fine[tuple(slice(a, b) for a, b in zip(lo, hi))] = True
        return np.ascontiguousarray(fine)

    # -- internals ---------------------------------------------------------------------------
    @property
    def _exact(self) -> Wave:
        if self._exact_wave is None:
            self._exact_wave = Wave(self.speed, self.h, self.goal, self.stencils)
        return self._exact_wave

    def _exact_estimate(self, start) -> float:
        """Fine cells an exact march to ``start`` would accept, estimated from the coarse goal wave.

        ``c^d`` times the coarse cells whose time does not exceed the largest coarse time
        round the start; infinite if the start's coarse cells are not reached. A function
        of the goal and the start alone, so the branch a query takes is too.
        """
        coarse_speed, goal_wave, _ = self._coarse_goal()
        c = self.coarsening
        c_start = (start + 0.5) / c - 0.5
        lo = np.clip(np.floor(c_start).astype(int), 0, np.asarray(coarse_speed.shape) - 1)
        hi = np.clip(lo + 2, 0, np.asarray(coarse_speed.shape))
        block = goal_wave.arrival_time[tuple(slice(a, b) for a, b in zip(lo, hi))]
        finite = block[np.isfinite(block)]
        if finite.size == 0:
            return np.inf
        if self._coarse_sorted is None:
            times = goal_wave.time[np.isfinite(goal_wave.time)]
            self._coarse_sorted = np.sort(times)
        return float(np.searchsorted(self._coarse_sorted, finite.max(), side="right")) * c ** self.ndim

    def _coarse_goal(self):
        if self._coarse is None:
            c = self.coarsening
            coarse_speed = coarse_speed_map(self._guide, c)
            c_goal = (self.goal + 0.5) / c - 0.5
            wave = Wave(coarse_speed, self.h * c, c_goal)
            wave.march()
            self._coarse = (coarse_speed, wave, c_goal)
        return self._coarse

    def _neighbourhood(self, index):
        """Free flat cells the descent's first steps read: the 2^d block round the point and its ring."""
        shape = np.asarray(self.shape)
        base = np.clip(np.floor(index).astype(int), 0, np.maximum(shape - 2, 0))
        lo = np.maximum(base - 1, 0)
        hi = np.minimum(base + 3, shape)
        cells = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij"), -1)
        cells = cells.reshape(-1, self.ndim)
        flat = np.ravel_multi_index(tuple(cells.T), self.shape)
        return flat[self.speed.reshape(-1)[flat] > 0]

    def _start_known(self, wave, start):
        cell = np.clip(np.floor(start + 0.5).astype(int), 0, np.asarray(self.shape) - 1)
        return wave.state[np.ravel_multi_index(tuple(cell), self.shape)] == KNOWN

    def _finish(self, wave, theta, start, mode, cells):
        s = self.stencils
        start3 = np.zeros(3)
        start3[: self.ndim] = start
        goal3 = np.zeros(3)
        goal3[: self.ndim] = self.goal
        t_start = _interp(wave.time, wave.state, theta, wave.shape3, start3)
        # a path of time T at speed <= 1 (<= a along direction-aware cells) is at most a T long
        fastest = self._fastest
        max_steps = int(3.0 * fastest * t_start / (self.h * self.step)) + 100
        out = np.empty((max_steps + 2, 3))
        patience = int(math.ceil(4.0 / self.step)) + 2
        count, status = _descend(wave.time, wave.state, theta, wave.speed, wave.shape3, self.h, s.aniso_of, s.weights,
                                 s.neighbours, s.m, start3, goal3, self.step, max_steps, patience, out)
        if status != 0:
            raise NoPath(f"the descent from {start.tolist()} did not reach the goal ({mode} wave, status {status})")
        path = out[:count, : self.ndim].copy()
        return Plan(path=path, mode=mode, arrival_time=float(t_start), cells=int(cells))


@njit(cache=True)
def _coarse_chain(time, state, shape3, start, out):
    """Mark in ``out`` the walk from ``start`` to the face neighbour of lowest T, down to a seed cell."""
    x = start
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    for _ in range(time.shape[0]):
        out[x] = True
        if state[x] != KNOWN:
            return
        i, j, k = _coords(x, shape3)
        c = (i, j, k)
        best = time[x]
        nxt = -1
        for a in range(3):
            for direction in (-1, 1):
                n = c[a] + direction
                if n < 0 or n >= shape3[a]:
                    continue
                nb = x + direction * strides[a]
                if state[nb] == KNOWN and time[nb] < best:
                    best = time[nb]
                    nxt = nb
        if nxt < 0:
            return  # a seed cell
        x = nxt


def _seed_speed(speed, wave) -> float:
    seeds = wave.seeds()
    return max(float(speed.reshape(-1)[seeds].min()), 1e-12) if seeds.size else 1e-12


def coarse_speed_map(speed: np.ndarray, factor: int) -> np.ndarray:
    """Speed of blocks of ``factor^d`` cells: the largest speed of their cells (0 if all are blocked).

    The largest speed keeps a fast tube a few cells wide as fast on the coarse grid as on
    its spine (a harmonic or arithmetic mean prices it too dear, and the coarse route then
    misses it: measured in ``docs/fast_planning.md``). A block with any free cell is free,
    so two face-connected free cells lie in the same or face-adjacent free blocks: the
    coarse grid never disconnects what the fine one connects.
    """
    speed = np.asarray(speed, dtype=float)
    c = int(factor)
    pad = [(0, (-n) % c) for n in speed.shape]
    padded = np.pad(speed, pad, constant_values=0.0)
    shape = []
    for n in padded.shape:
        shape += [n // c, c]
    blocks = padded.reshape(shape)
    axes = tuple(range(1, 2 * speed.ndim, 2))
    return blocks.max(axis=axes)
