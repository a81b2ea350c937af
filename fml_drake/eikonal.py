r"""The arrival-time march: one causal, resumable fast marching method for isotropic and
direction-aware cells.

A :class:`Wave` from a seed point accepts cells in arrival-time order (Dijkstra order, a
binary heap whose ties go to the lower cell index). Every free cell takes the
first-order upwind update of Eq. 2 from its face neighbours at speed ``F``. A cell that
carries a direction-aware metric :math:`M = (t t^\top / a^2 + I - t t^\top) / F^2` also
takes the update of an *obtuse superbase* (Selling) stencil of its dual metric
:math:`D = M^{-1} = F^2 (I + (a^2 - 1) t t^\top)`: Selling's reduction writes
:math:`D = \sum_k \rho_k e_k e_k^\top` with ``d (d + 1) / 2`` integer offsets ``e_k`` and
weights :math:`\rho_k \ge 0`, and the update solves
:math:`\sum_k \rho_k \max(0, T - T(x \pm h e_k))^2 = h^2` (Mirebeau's monotone, causal
scheme). The cell keeps the smaller of the two values, so it is never slower than the
isotropic wave at speed ``F`` (``D >= F^2 I``), face connectivity (and so completeness)
holds everywhere, and with ``a = 1`` the march is the isotropic one. Both updates are
causal — a value is never below the values it is computed from — so the order is exact:
a cell's value is final when it is accepted, a march can stop early and resume, and
the values it has accepted are those of a march over the whole grid, bit for bit,
however often it stopped. A stencil offset whose centre-to-centre segment touches a
blocked cell is not used, so the wave never jumps a wall or an obstacle's corner.

**The seed.** The cells of the ``2^d`` block round the seed whose centre the seed sees
(:func:`fml_drake._cells.segment_clear`) start from their straight-line time to it,
``|c - seed| h / F_avg`` (direction-aware cells: ``h sqrt(delta^T F^2 M delta) / F_avg``),
``F_avg`` the mean of the cell's speed and the seed's interpolated speed; the others are
reached by the march like any cell, so the wave never crosses a wall round the seed.

**Arrays.** Cell arrays are flat (C order) over the grid padded to three axes
(``shape3``, unused axes of length 1). A wave's ``state`` says what its ``time`` holds:
``FAR`` (nothing yet), ``TRIAL`` (an upper bound, the cell is in the heap), ``KNOWN``
(final) or ``CLOSED`` (blocked, or outside the wave's domain: never entered). ``time``
is meaningful only where ``state`` is ``TRIAL`` or ``KNOWN``; the arrays start
uninitialised, so a wave over a large grid costs only the cells it touches.

Points are continuous indices (cell centres on whole numbers); ``h`` is the cell edge in
world units; ``T`` is world length / speed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fml_drake._jit import njit
from fml_drake._cells import block_corner, block_of
from fml_drake._cells import flat as _flat
from fml_drake._cells import segment_clear, shape3_of
from fml_drake._heap import decrease as _decrease
from fml_drake._heap import pop as _pop
from fml_drake._heap import push as _push

__all__ = [
    "CLOSED",
    "FAR",
    "KNOWN",
    "TRIAL",
    "CellMap",
    "Wave",
    "direction_metric_dual",
    "selling_decomposition",
    "stencil_reach",
]

FAR, TRIAL, KNOWN, CLOSED = 0, 1, 2, 3
# bits of CellMap.kind
_DIRECTION_AWARE, _IN_A_STENCIL = 1, 2
# stop reasons of the compiled march
_DONE, _BUDGET, _EMPTY = 0, 1, 2
# Where T is this many times the cell's step h / F or more, the quadratic in T itself
# loses the step to cancellation (its discriminant is a difference of T^2-sized terms):
# the update is then solved for T - a0, which keeps full precision.
_RELATIVE_FORM_ABOVE = 1e6


class CellMap(NamedTuple):
    """The goal-independent arrays every wave over one speed map reads (one value for the kernels).

    ``speed`` and ``blocked`` are flat over the padded grid ``shape3``. The stencil arrays
    describe the direction-aware cells; with ``has_stencils`` False they are placeholders
    that are never read.
    """

    speed: np.ndarray  # (n,) float64, F, 0 on blocked cells
    blocked: np.ndarray  # (n,) bool, F <= 0
    shape3: np.ndarray  # (3,) int64
    h: float
    has_stencils: bool
    kind: np.ndarray  # (n,) uint8: _DIRECTION_AWARE | _IN_A_STENCIL bits
    aniso_of: np.ndarray  # (n,) int32, row of a direction-aware cell, -1 elsewhere
    weights: np.ndarray  # (n_aniso, m) float64
    neighbours: np.ndarray  # (n_aniso, 2 m) int64, cells at +e_k, -e_k; -1 unusable
    inverse_metric: np.ndarray  # (n_aniso, 3, 3) float64, M (padded), for the seed block
    rev_ptr: np.ndarray  # (n + 1,) int32, CSR of the cells whose stencil holds a cell
    rev: np.ndarray  # (entries,) int32
    m: int  # offsets per stencil, d (d + 1) / 2


class _WaveArrays(NamedTuple):
    time: np.ndarray  # (n,) float64
    state: np.ndarray  # (n,) int8
    heap_cell: np.ndarray  # (n,) int32
    heap_key: np.ndarray  # (n,) float64
    heap_pos: np.ndarray  # (n,) int32
    heap_size: np.ndarray  # (1,) int64
    counter: np.ndarray  # (1,) int64, cells accepted over the wave's life


def cell_map(speed: np.ndarray, resolution: float, aniso_cells=None, aniso_dual=None,
             previous: CellMap | None = None, previous_reach: int | None = None) -> CellMap:
    """The :class:`CellMap` of a speed map, optionally with direction-aware cells.

    Args:
        speed: F per cell, shape (n_1, ..., n_d), d <= 3, values >= 0 (0 = blocked).
        resolution: cell edge ``h``.
        aniso_cells: flat indices of the direction-aware cells (free cells).
        aniso_dual: their dual metrics ``D = M^-1``, shape (len(aniso_cells), d, d)
            (:func:`direction_metric_dual`).
        previous: optionally the map of the same grid and metric before F changed (obstacles
            added, moved or removed; the directions the same): a direction-aware cell whose
            speed is the same and that has no changed blocked cell within its stencil's reach
            takes its old stencil row instead of a new Selling decomposition (the same values:
            each row depends on its cell's metric and the blocked cells its offsets cross only).
        previous_reach: a bound on ``previous``'s :func:`stencil_reach` (None: measured).
    """
    return _cell_map(speed, resolution, aniso_cells, aniso_dual, previous, previous_reach)[0]


def _cell_map(speed, resolution, aniso_cells, aniso_dual, previous, previous_reach):
    """:func:`cell_map`, and a bound on the new map's :func:`stencil_reach` when ``previous`` lent
    it rows (the bound on the lender's, or the rows built anew's reach, whichever is larger;
    None otherwise)."""
    speed = np.ascontiguousarray(speed, dtype=np.float64)
    flat = speed.reshape(-1)
    blocked = flat <= 0.0
    shape3 = shape3_of(speed.shape)
    d = speed.ndim
    m = d * (d + 1) // 2
    if aniso_cells is None or len(aniso_cells) == 0:
        return CellMap(flat, blocked, shape3, float(resolution), False, np.zeros(1, np.uint8),
                       np.full(1, -1, np.int32), np.zeros((0, m)), np.zeros((0, 2 * m), np.int64),
                       np.zeros((0, 3, 3)), np.zeros(2, np.int32), np.zeros(0, np.int32), m), None
    cells = np.asarray(aniso_cells, dtype=np.int64)
    n = flat.size
    weights = np.zeros((len(cells), m))
    neighbours = np.zeros((len(cells), 2 * m), dtype=np.int64)
    dual = np.ascontiguousarray(aniso_dual, dtype=float)
    inverse = np.zeros((len(cells), 3, 3))
    reach = fresh = None
    if previous is not None:
        # the lender's reach, measured once if not given: the rows to build and the new bound read it
        lent = stencil_reach(previous) if previous_reach is None else int(previous_reach)
        fresh = _rows_to_build(previous, cells, flat, blocked, shape3, lent)
    if fresh is None:
        _build_stencils(cells, dual, shape3, blocked, d, weights, neighbours)
        inverse[:, :d, :d] = np.linalg.inv(dual)
    else:
        rows = previous.aniso_of[cells]
        weights[:] = previous.weights[rows]
        neighbours[:] = previous.neighbours[rows]
        # a lent row's cell has the same speed and direction, so the same metric: its inverse too
        inverse[:] = previous.inverse_metric[rows]
        built_w = np.zeros((fresh.size, m))
        built_nb = np.zeros((fresh.size, 2 * m), dtype=np.int64)
        _build_stencils(cells[fresh], dual[fresh], shape3, blocked, d, built_w, built_nb)
        weights[fresh] = built_w
        neighbours[fresh] = built_nb
        if fresh.size:
            inverse[fresh, :d, :d] = np.linalg.inv(dual[fresh])
        reach = max(lent, _rows_reach(cells[fresh], built_nb, shape3))
    aniso_of = np.full(n, -1, dtype=np.int32)
    aniso_of[cells] = np.arange(len(cells), dtype=np.int32)
    owner = np.repeat(cells, 2 * m)
    flat_nb = neighbours.reshape(-1)
    usable = flat_nb >= 0
    owner, flat_nb = owner[usable], flat_nb[usable]
    order = np.argsort(flat_nb, kind="stable")
    rev = np.ascontiguousarray(owner[order], dtype=np.int32)
    rev_ptr = np.zeros(n + 1, dtype=np.int32)
    _count_and_sum(flat_nb, rev_ptr)
    kind = np.zeros(n, dtype=np.uint8)
    kind[cells] |= _DIRECTION_AWARE
    kind[flat_nb] |= _IN_A_STENCIL
    return CellMap(flat, blocked, shape3, float(resolution), True, kind, aniso_of, weights, neighbours,
                   inverse, rev_ptr, rev, m), reach


@njit(cache=True)
def _count_and_sum(entries, pointers):
    """``pointers`` (n + 1, zeros) := the CSR offsets of ``entries`` grouped by value: pointers[y + 1]
    - pointers[y] is how often y occurs (one compiled pass each; numpy's bincount and cumsum
    took 40 ms at 150³)."""
    for y in entries:
        pointers[y + 1] += 1
    for y in range(1, pointers.shape[0]):
        pointers[y] += pointers[y - 1]


def stencil_reach(cells: CellMap) -> int:
    """The longest stencil offset of a map along any axis, in cells (0 without stencils)."""
    if not cells.has_stencils or cells.neighbours.size == 0:
        return 0
    owner_cells = np.flatnonzero(cells.aniso_of >= 0)
    row_cell = np.empty(cells.neighbours.shape[0], dtype=np.int64)
    row_cell[cells.aniso_of[owner_cells]] = owner_cells
    usable = cells.neighbours >= 0
    if not usable.any():
        return 0
    return _rows_reach(row_cell, cells.neighbours, cells.shape3)


def _rows_reach(row_cell: np.ndarray, neighbours: np.ndarray, shape3) -> int:
    """The longest usable offset along any axis, in cells, of stencil rows ``neighbours`` whose
    cells are ``row_cell`` (0 for no rows)."""
    usable = neighbours >= 0
    if not usable.any():
        return 0
    shape = tuple(int(v) for v in shape3)
    own = np.stack(np.unravel_index(np.repeat(row_cell, neighbours.shape[1])[usable.reshape(-1)], shape), axis=1)
    other = np.stack(np.unravel_index(neighbours[usable], shape), axis=1)
    return int(np.abs(own - other).max())


def _rows_to_build(previous: CellMap, cells: np.ndarray, speed: np.ndarray, blocked: np.ndarray, shape3,
                   previous_reach: int | None = None):
    """Which of ``cells`` (direction-aware on the new map) need a new stencil row, as indices into
    ``cells``; None if the previous map cannot lend any (another grid, or no stencils).
    ``previous_reach``: a bound on the previous map's stencil reach (None: measured)."""
    if (not previous.has_stencils or previous.speed.size != speed.size
            or not np.array_equal(previous.shape3, shape3)):
        return None
    rows = previous.aniso_of[cells]
    build = rows < 0
    build |= previous.speed[cells] != speed[cells]
    moved = np.flatnonzero(previous.blocked != blocked)
    if moved.size:
        # a row's segments stay within its longest offset (a larger bound only rebuilds more rows,
        # to the same values)
        reach = stencil_reach(previous) if previous_reach is None else int(previous_reach)
        shape = tuple(int(v) for v in shape3)
        where = np.stack(np.unravel_index(moved, shape), axis=1)
        lo, hi = where.min(axis=0) - reach - 1, where.max(axis=0) + reach + 1
        at = np.stack(np.unravel_index(cells, shape), axis=1)
        build |= np.all((at >= lo) & (at <= hi), axis=1)
    return np.flatnonzero(build)


# -- geometry helpers ------------------------------------------------------------------------
@njit(cache=True)
def coords(flat, shape3):
    """(i, j, k) of a flat cell index."""
    k = flat % shape3[2]
    rest = flat // shape3[2]
    j = rest % shape3[1]
    i = rest // shape3[1]
    return i, j, k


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
def _build_stencils(cells, dual, shape3, blocked, d, st_w, st_nb):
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
        for a in range(d):
            for b in range(d):
                D[a, b] = dual[n, a, b]
        _selling(D, offsets, weights)
        i, j, k = coords(cells[n], shape3)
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
                usable = -1
                if inside and weights[r] > 0.0:
                    usable = _flat(nb[0], nb[1], nb[2], shape3)
                    for a in range(3):
                        p[a] = c[a]
                        q[a] = nb[a]
                    if blocked[usable] or not segment_clear(p, q, blocked, shape3, 0.5):
                        usable = -1
                st_nb[n, 2 * r + side] = usable


def direction_metric_dual(speed: np.ndarray, tangents: np.ndarray, anisotropy: float) -> np.ndarray:
    r"""Dual metrics :math:`D = M^{-1} = F^2 (I + (a^2 - 1) t t^\top)` of direction-aware cells.

    Args:
        speed: (n,) F of the cells, > 0.
        tangents: (n, d) unit tangents of the demonstrations at the cells (a zero
            tangent gives the isotropic ``F^2 I``).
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


# -- the updates --------------------------------------------------------------------------------------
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
def _solve_relative(a0, a1, a2, rhs):
    """The upwind update solved for ``delta = T - a0`` (a0 <= a1 <= a2, a0 + rhs > a1)."""
    b1 = a1 - a0
    # two upwind values: 2 delta^2 - 2 b1 delta + b1^2 - rhs^2 = 0
    delta = 0.5 * (b1 + math.sqrt(2.0 * rhs * rhs - b1 * b1))
    if a2 == np.inf or a0 + delta <= a2:
        return a0 + delta
    b2 = a2 - a0
    total = b1 + b2
    disc = total * total - 3.0 * (b1 * b1 + b2 * b2 - rhs * rhs)
    return a0 + (total + math.sqrt(disc)) / 3.0


@njit(cache=True)
def face_update(f, shape3, h, time, state, flat, i, j, k):
    """First-order upwind update (Eq. 2) of cell ``flat`` at (i, j, k) from its known face neighbours, speed f."""
    s1 = shape3[2]
    s0 = shape3[1] * s1
    a0 = _axis_min(time, state, flat, i, shape3[0], s0) if shape3[0] > 1 else np.inf
    a1 = _axis_min(time, state, flat, j, shape3[1], s1) if shape3[1] > 1 else np.inf
    a2 = _axis_min(time, state, flat, k, shape3[2], 1) if shape3[2] > 1 else np.inf
    # sort a0 <= a1 <= a2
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
    if a0 > _RELATIVE_FORM_ABOVE * rhs:
        return _solve_relative(a0, a1, a2, rhs)
    # two upwind values: 2 t^2 - 2 (a0 + a1) t + a0^2 + a1^2 - rhs^2 = 0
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
def selling_update(q, weights, neighbours, time, state, h, m):
    """Solve sum_k rho_k max(0, t - T_k)^2 = h^2 for stencil row q, T_k the smaller known value at +-e_k."""
    vals = np.empty(m)
    ws = np.empty(m)
    n = 0
    for r in range(m):
        a = np.inf
        n1 = neighbours[q, 2 * r]
        n2 = neighbours[q, 2 * r + 1]
        if n1 >= 0 and state[n1] == KNOWN:
            a = time[n1]
        if n2 >= 0 and state[n2] == KNOWN and time[n2] < a:
            a = time[n2]
        if a < np.inf and weights[q, r] > 0.0:
            p = n
            while p > 0 and vals[p - 1] > a:
                vals[p] = vals[p - 1]
                ws[p] = ws[p - 1]
                p -= 1
            vals[p] = a
            ws[p] = weights[q, r]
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
def cell_update(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time, state, x, i, j, k):
    """The march's update of cell x at (i, j, k) from its known neighbours: the face update,
    or for a direction-aware cell the smaller of it and its stencil's (Selling) update."""
    t = face_update(speed[x], shape3, h, time, state, x, i, j, k)
    if has_stencils and kind[x] & _DIRECTION_AWARE:
        ts = selling_update(aniso_of[x], weights, neighbours, time, state, h, m)
        if ts < t:
            t = ts
    return t


@njit(cache=True, inline="always")
def holders_of(has_stencils, kind, rev_ptr, y):
    """(first, last): the range of ``rev`` listing the cells whose stencils hold cell y (empty
    for a cell in no stencil). A cell's neighbours in the march are its six face neighbours,
    then these."""
    if has_stencils and kind[y] & _IN_A_STENCIL:
        return rev_ptr[y], rev_ptr[y + 1]
    return 0, 0


# -- the march ----------------------------------------------------------------------------------------
# The kernels take the CellMap's and the wave's arrays one by one (``*cells, *arrays``):
# a call per accepted cell, none per neighbour, keeps a 150³ march near a microsecond a cell.
@njit(cache=True)
def _relax_around(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
                  rev_ptr, rev, m, time, state, hc, hk, hp, hs, y):
    """Update the face neighbours of the known cell y, and the cells whose stencils hold it,
    from their known neighbours (and their stencils')."""
    n0 = shape3[0]
    n1 = shape3[1]
    n2 = shape3[2]
    s1 = n2
    s0 = n1 * n2
    i, j, k = coords(y, shape3)
    first, last = holders_of(has_stencils, kind, rev_ptr, y)
    for d in range(6 + last - first):
        xi = i
        xj = j
        xk = k
        if d == 0:
            if i == 0:
                continue
            x = y - s0
            xi = i - 1
        elif d == 1:
            if i == n0 - 1:
                continue
            x = y + s0
            xi = i + 1
        elif d == 2:
            if j == 0:
                continue
            x = y - s1
            xj = j - 1
        elif d == 3:
            if j == n1 - 1:
                continue
            x = y + s1
            xj = j + 1
        elif d == 4:
            if k == 0:
                continue
            x = y - 1
            xk = k - 1
        elif d == 5:
            if k == n2 - 1:
                continue
            x = y + 1
            xk = k + 1
        else:
            x = rev[first + d - 6]
            xi, xj, xk = coords(x, shape3)
        s = state[x]
        if s >= KNOWN:  # known, blocked or outside the domain
            continue
        # cell_update, written out: through the call the march ran 15-30 % slower (measured)
        t = face_update(speed[x], shape3, h, time, state, x, xi, xj, xk)
        if has_stencils and kind[x] & _DIRECTION_AWARE:
            ts = selling_update(aniso_of[x], weights, neighbours, time, state, h, m)
            if ts < t:
                t = ts
        if t == np.inf:
            continue
        if s == FAR:
            time[x] = t
            state[x] = TRIAL
            _push(hc, hk, hp, hs, x, t)
        elif t < time[x]:
            time[x] = t
            _decrease(hc, hk, hp, x, t)


@njit(cache=True)
def _march(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
           rev_ptr, rev, m, time, state, hc, hk, hp, hs, counter, wanted, budget, bound, other):
    """Accept cells in arrival-time order until the wanted cells are known, then finish ties.

    ``wanted`` are sorted, duplicate-free flat cells (empty: march until the heap is
    empty, or until the smallest trial value exceeds ``bound``). Once all are known, the
    march goes on while the smallest trial value is ``<=`` the largest wanted value, so
    every cell with ``T <= theta`` is known whatever the order of equal keys. The march
    stops when the wave's count of accepted cells reaches ``budget``. ``other`` (flat
    times of another wave, or empty): a cell with ``T + other > bound`` is accepted but
    updates no neighbour. Returns (reason, theta).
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
        elif hk[0] > bound:
            return _DONE, theta
        if counter[0] >= budget:
            return _BUDGET, theta
        y = _pop(hc, hk, hp, hs)
        counter[0] += 1
        state[y] = KNOWN
        if other.size == 0 or time[y] + other[y] <= bound:
            _relax_around(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours,
                          inverse_metric, rev_ptr, rev, m, time, state, hc, hk, hp, hs, y)
        if check and remaining > 0 and y >= wanted[0] and y <= wanted[-1]:
            p = np.searchsorted(wanted, y)
            if p < wanted.size and wanted[p] == y:
                remaining -= 1
                if time[y] > theta:
                    theta = time[y]


@njit(cache=True)
def _seed(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
          rev_ptr, rev, m, time, state, hc, hk, hp, hs, counter, seed3, seeded):
    """Start the wave: the block cells that see the seed take their straight-line time, then
    their neighbours are updated. Writes the seeded cells to ``seeded``; returns their number."""
    idx = np.empty(3, dtype=np.int64)
    base = np.empty(3, dtype=np.int64)
    frac = np.empty(3)
    block_of(seed3, shape3, base, frac)
    # speed at the seed, interpolated over its block's free cells
    seed_speed = 0.0
    weight_sum = 0.0
    for corner in range(8):
        w = block_corner(corner, shape3, base, frac, idx)
        if w < 0.0:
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
        if block_corner(corner, shape3, base, frac, idx) < 0.0:
            continue
        flat = _flat(idx[0], idx[1], idx[2], shape3)
        if state[flat] != FAR:  # blocked, outside the domain, or seeded already
            continue
        for a in range(3):
            centre[a] = idx[a]
        if not segment_clear(seed3, centre, blocked, shape3, 0.5):
            continue
        q = aniso_of[flat] if has_stencils and kind[flat] & _DIRECTION_AWARE else -1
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
        _relax_around(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
                      rev_ptr, rev, m, time, state, hc, hk, hp, hs, seeded[s])
    return n_seeded


_NO_TIMES = np.zeros(0)


@njit(cache=True)
def _march_below_guided(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
                        rev_ptr, rev, m, time, state, hc, hk, hp, hs, counter,
                        g_speed, g_blocked, g_shape3, g_h, g_has_stencils, g_kind, g_aniso_of, g_weights,
                        g_neighbours, g_inverse_metric, g_rev_ptr, g_rev, g_m, g_time, g_state, g_hc, g_hk, g_hp,
                        g_hs, g_counter, bound, slack, wanted):
    """:meth:`Wave.march_below` with ``other = T_guide - slack``, the guide wave marched on only as
    far as each test reads it: at a cell y whose guide value is not known yet, the guide wave is
    marched until y is known or its smallest trial value passes what the test compares it with
    (then ``T_guide(y)`` is larger still, and y is pruned as with the whole guide wave)."""
    while True:
        if hs[0] == 0 or hk[0] > bound:
            return
        y = _pop(hc, hk, hp, hs)
        counter[0] += 1
        state[y] = KNOWN
        if g_state[y] != KNOWN:
            # T_guide(y) - slack + T(y) <= bound needs T_guide(y) <= bound + slack - T(y); a
            # march past that (and a little more, for the rounding of the two sides) settles it
            reach = bound + slack - time[y]
            wanted[0] = y
            _march(g_speed, g_blocked, g_shape3, g_h, g_has_stencils, g_kind, g_aniso_of, g_weights, g_neighbours,
                   g_inverse_metric, g_rev_ptr, g_rev, g_m, g_time, g_state, g_hc, g_hk, g_hp, g_hs, g_counter,
                   wanted, np.iinfo(np.int64).max, reach + 1e-9 * (1.0 + abs(reach)), _NO_TIMES)
        if g_state[y] == KNOWN and time[y] + (g_time[y] - slack) <= bound:
            _relax_around(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours,
                          inverse_metric, rev_ptr, rev, m, time, state, hc, hk, hp, hs, y)


# -- the wave object -------------------------------------------------------------------------------
class Wave:
    """A resumable march from one seed point over a :class:`CellMap`.

    Args:
        cells: the map (:func:`cell_map`).
        seed_index: continuous index of the seed, shape (d,); the block cells round it
            that see it start from their straight-line time.
        state: optional initial state (int8, flat): ``CLOSED`` on the cells the wave must
            not enter (blocked cells and cells outside its domain), ``FAR`` elsewhere. By
            default every free cell is ``FAR``.

    Attributes:
        time, state: flat arrays (see the module docstring); ``time`` is final where
            ``state == KNOWN``.
        accepted: cells accepted so far (the seeded block excluded).
    """

    def __init__(self, cells: CellMap, seed_index, state: np.ndarray | None = None):
        self.cells = cells
        self.shape3 = cells.shape3
        n = cells.speed.size
        if state is None:
            state = np.where(cells.blocked, np.int8(CLOSED), np.int8(FAR))
        # uninitialised: only cells the wave reaches are ever written or read
        self._arrays = _WaveArrays(
            time=np.empty(n), state=state, heap_cell=np.empty(n, dtype=np.int32), heap_key=np.empty(n),
            heap_pos=np.empty(n, dtype=np.int32), heap_size=np.zeros(1, dtype=np.int64),
            counter=np.zeros(1, dtype=np.int64))
        seed3 = np.zeros(3)
        seed = np.asarray(seed_index, dtype=float).reshape(-1)
        seed3[: len(seed)] = seed
        self.seed3 = seed3
        self._seeded = np.zeros(8, dtype=np.int64)
        self.n_seeded = int(_seed(*cells, *self._arrays, seed3, self._seeded))

    @property
    def time(self) -> np.ndarray:
        return self._arrays.time

    @property
    def state(self) -> np.ndarray:
        return self._arrays.state

    @property
    def accepted(self) -> int:
        return int(self._arrays.counter[0])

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
        reason, theta = _march(*self.cells, *self._arrays, wanted, budget, np.inf, _NO_TIMES)
        return ("done", "budget", "empty")[reason], float(theta)

    def march_below(self, bound: float, other: np.ndarray | None = None) -> None:
        """Advance until every cell with ``T <= bound`` is known (cells above may stay trial).

        ``other``: flat times of another wave (``inf`` where unknown). A cell with
        ``T + other > bound`` is then accepted but updates no neighbour: the wave serves
        only the cells where the two times sum to at most ``bound``. Along a path from
        the seed the sum never drops (the other time falls by at most what this one
        grows), so in the continuum no such cell lies upstream of one where the sum is
        at most ``bound`` and pruning changes none of their values. On the grid an upwind
        update is not the continuum's path: values can only rise, but on rough speed maps
        some rise well inside that set, so a caller passes ``other`` lowered by a slack."""
        other = _NO_TIMES if other is None else np.ascontiguousarray(other, dtype=float)
        _march(*self.cells, *self._arrays, np.zeros(0, dtype=np.int64), np.iinfo(np.int64).max, float(bound), other)

    def march_below_guided(self, bound: float, guide: "Wave", slack: float) -> None:
        """:meth:`march_below` with ``other`` the guide wave's times lowered by ``slack``, where
        the guide wave (another wave over the same cells) is marched on only as far as the
        pruning reads it, instead of being marched first to ``bound + slack`` everywhere.

        The cells this wave accepts and the values it gives them are those of
        ``march_below(bound, guide.known_time() - slack)`` after ``guide.march_below(bound +
        slack + d)`` for any ``d > 0``: a cell's test reads the guide's value there, or knows
        it is larger than the test's threshold (the guide marched past it). The guide is left
        part-marched (its known values are its whole march's, as always)."""
        if guide.cells.speed.shape != self.cells.speed.shape:
            raise ValueError("the guide wave must cover the same cells")
        _march_below_guided(*self.cells, *self._arrays, *guide.cells, *guide._arrays, float(bound), float(slack),
                            np.zeros(1, dtype=np.int64))

    def known_time(self) -> np.ndarray:
        """Flat T of the known cells, ``inf`` elsewhere."""
        return np.where(self._arrays.state == KNOWN, self._arrays.time, np.inf)
