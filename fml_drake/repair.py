r"""Repairing a goal's wave after the speed map changed, instead of marching it again.

A :class:`fml_drake.eikonal.Wave` accepts cells in the order of their arrival time ``T``
(ties to the lower cell index), and each update is causal: a cell's value is above the
values it is computed from. So the march on a changed map follows the march on the old
one, cell for cell and bit for bit, until it first reads a cell that changed. A *changed*
cell is one whose speed, blocked flag, place in the wave's domain or direction-aware
stencil differs; its new value is above the value of the neighbour it is computed from,
and a cell it feeds is above it, so every accepted cell whose old value is below

.. math::

    t_{cut} = \min\bigl(\min_{x \text{ changed}} \; \min_{y \in \{x\} \cup N(x)} T_{old}(y),\; T_{stop}\bigr)

keeps its value (``N(x)``: the face neighbours of x and the cells of its stencils, old and
new, the cells x's update reads; ``T_stop``: the smallest trial value of a wave that had
stopped early, below which every cell was accepted). :func:`repair_wave` keeps those cells
(and the seed block), puts every other cell back to the new map's initial state, and
rebuilds the trial front exactly as a fresh march has it when it reaches ``t_cut``: each
front cell replays the updates it took, one per kept neighbour in that neighbour's order of
acceptance (the seed block first, all at once, as the march seeds it), each from the
neighbours accepted by then. The repaired wave is then the fresh march's state at
``t_cut`` (the same accepted cells and values, the same trial values; the heap's shape
differs, its order by key and index does not), so a march resumed from it accepts the
fresh march's cells with its values, bit for bit: a repaired plan is a fresh plan.

A change in the seed block round the goal changes the seeding itself: :func:`repair_wave`
returns None and the caller marches a new wave. Obstacles only slow the map and freed
cells only speed it, so neither can lower a kept value: the bound holds for cells blocked,
freed, slowed (Eq. 7 round a new block) and sped up (round a removed one) alike.
"""

from __future__ import annotations

import numpy as np

from fml_drake._heap import push as _push
from fml_drake._jit import njit
from fml_drake.eikonal import _DIRECTION_AWARE, CLOSED, FAR, KNOWN, TRIAL, CellMap, Wave, cell_update, coords
from fml_drake.eikonal import stencil_reach

__all__ = ["changed_cells", "repair_wave", "RepairStats"]


class RepairStats:
    """What one repair did.

    Attributes:
        cut: ``t_cut`` (``inf`` if nothing the wave had reached changed).
        kept: accepted cells kept (seed block included).
        front: trial cells rebuilt on the front.
    """

    __slots__ = ("cut", "kept", "front")

    def __init__(self, cut: float, kept: int, front: int):
        self.cut, self.kept, self.front = cut, kept, front

    def __repr__(self) -> str:
        return f"RepairStats(cut={self.cut!r}, kept={self.kept}, front={self.front})"


def changed_cells(old: CellMap, new: CellMap, old_template: np.ndarray | None = None,
                  new_template: np.ndarray | None = None) -> np.ndarray:
    """Flat cells whose update differs between two cell maps of one grid: speed (and so the
    blocked flag), direction-aware stencil (weights, neighbours, or whether the cell has one)
    or, given the two waves' initial states, place in the wave's domain. Sorted, int64.

    Args:
        old, new: the cell maps (same grid, same ``h``).
        old_template, new_template: optional initial wave states (int8, flat) over each map.
    """
    if not np.array_equal(old.shape3, new.shape3) or old.h != new.h:
        raise ValueError("the two cell maps must cover the same grid at the same resolution")
    parts = [np.flatnonzero(old.speed != new.speed)]
    if old_template is not None and new_template is not None:
        parts.append(np.flatnonzero(old_template != new_template))
    if old.has_stencils or new.has_stencils:
        parts.append(_stencil_changes(old, new))
    return np.unique(np.concatenate(parts)).astype(np.int64)


def _stencil_changes(old: CellMap, new: CellMap) -> np.ndarray:
    """Cells direction-aware on one map only, or on both with other weights or neighbours."""
    old_cells = np.flatnonzero(old.aniso_of >= 0) if old.has_stencils else np.zeros(0, np.int64)
    new_cells = np.flatnonzero(new.aniso_of >= 0) if new.has_stencils else np.zeros(0, np.int64)
    both = np.intersect1d(old_cells, new_cells, assume_unique=True)
    only = np.setxor1d(old_cells, new_cells, assume_unique=True)
    if both.size:
        a, b = old.aniso_of[both], new.aniso_of[both]
        differs = np.any(old.weights[a] != new.weights[b], axis=1) | np.any(old.neighbours[a] != new.neighbours[b],
                                                                            axis=1)
        only = np.concatenate([only, both[differs]])
    return only


def repair_wave(wave: Wave, cells: CellMap, template: np.ndarray, changed: np.ndarray,
                reach: int | None = None) -> RepairStats | None:
    """Repair ``wave`` in place onto the new map ``cells``; None if it cannot be (the caller marches anew).

    Args:
        wave: a wave over the old map (any point of its march). It is changed in place;
            on None it is left as it was.
        cells: the new map, same grid.
        template: the new initial state of the wave (int8, flat): ``CLOSED`` on blocked
            cells and outside the wave's domain, ``FAR`` elsewhere.
        changed: flat cells whose update differs (:func:`changed_cells`).
        reach: a bound on the new map's :func:`~fml_drake.eikonal.stencil_reach` (None: measured;
            a larger bound only widens the box the front is rebuilt in).

    Returns:
        the repair's :class:`RepairStats`, or None when a changed cell lies in the 4^d box
        round the seed (the seeding itself may differ).
    """
    old = wave.cells
    arrays = wave._arrays
    changed = np.ascontiguousarray(changed, dtype=np.int64)
    template = np.ascontiguousarray(template, dtype=np.int8)
    if template.shape != arrays.state.shape:
        raise ValueError(f"template must be a flat state of {arrays.state.size} cells, got shape {template.shape}")
    if _near_seed(changed, wave.seed3, cells.shape3):
        return None
    seeds = np.sort(wave.seeds()).astype(np.int64)
    cut = _cut(*old, *cells, arrays.time, arrays.state, changed)
    if arrays.heap_size[0] > 0:
        cut = min(cut, float(arrays.heap_key[0]))
    kept, lo, hi = _reset(arrays.time, arrays.state, template, seeds, cut, cells.shape3)
    arrays.heap_size[0] = 0
    arrays.counter[0] = kept - seeds.size
    front = 0
    if kept:
        # face neighbours, or the longest stencil offset
        reach = max(stencil_reach(cells) if reach is None else int(reach), 1)
        lo = np.maximum(lo - reach, 0)
        hi = np.minimum(hi + reach + 1, cells.shape3)
        front = _rebuild_front(*cells, *arrays, seeds, lo, hi)
    wave.cells = cells
    return RepairStats(float(cut), int(kept), int(front))


def _near_seed(changed: np.ndarray, seed3: np.ndarray, shape3: np.ndarray) -> bool:
    if changed.size == 0:
        return False
    i, j, k = np.unravel_index(changed, tuple(int(n) for n in shape3))
    where = np.stack([i, j, k], axis=1)
    base = np.floor(seed3).astype(np.int64)
    lo = np.where(shape3 > 1, base - 1, 0)
    hi = np.where(shape3 > 1, base + 2, 0)
    return bool(np.any(np.all((where >= lo) & (where <= hi), axis=1)))


@njit(cache=True)
def _cut(o_speed, o_blocked, o_shape3, o_h, o_has, o_kind, o_aniso_of, o_weights, o_neighbours, o_inverse,
         o_rev_ptr, o_rev, o_m, n_speed, n_blocked, n_shape3, n_h, n_has, n_kind, n_aniso_of, n_weights,
         n_neighbours, n_inverse, n_rev_ptr, n_rev, n_m, time, state, changed):
    """The smallest old value among the changed cells and the cells their updates read (old
    and new stencils), over the cells the wave had accepted (inf if none)."""
    s1 = o_shape3[2]
    s0 = o_shape3[1] * s1
    best = np.inf
    for x in changed:
        if state[x] == KNOWN and time[x] < best:
            best = time[x]
        i, j, k = coords(x, o_shape3)
        for d in range(6):
            a = d // 2
            c = i if a == 0 else (j if a == 1 else k)
            n = o_shape3[a]
            stride = s0 if a == 0 else (s1 if a == 1 else 1)
            if d % 2 == 0:
                if c == 0:
                    continue
                y = x - stride
            else:
                if c == n - 1:
                    continue
                y = x + stride
            if state[y] == KNOWN and time[y] < best:
                best = time[y]
        best = _stencil_min(o_has, o_kind, o_aniso_of, o_neighbours, o_m, x, time, state, best)
        best = _stencil_min(n_has, n_kind, n_aniso_of, n_neighbours, n_m, x, time, state, best)
    return best


@njit(cache=True)
def _stencil_min(has, kind, aniso_of, neighbours, m, x, time, state, best):
    """``best`` lowered to the smallest accepted value among cell ``x``'s direction-aware stencil
    neighbours in one cell map (unchanged if ``x`` has no stencil there)."""
    if has and kind[x] & _DIRECTION_AWARE:
        q = aniso_of[x]
        for r in range(2 * m):
            y = neighbours[q, r]
            if y >= 0 and state[y] == KNOWN and time[y] < best:
                best = time[y]
    return best


@njit(cache=True)
def _reset(time, state, template, seeds, cut, shape3):
    """Keep the accepted cells below ``cut`` and the seeds; every other cell takes the
    template's state. Returns (kept, lo, hi): their number and bounding box (hi inclusive)."""
    n = state.shape[0]
    lo = np.full(3, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(3, -1, dtype=np.int64)
    kept = 0
    p = 0
    for x in range(n):
        is_seed = False
        while p < seeds.shape[0] and seeds[p] < x:
            p += 1
        if p < seeds.shape[0] and seeds[p] == x:
            is_seed = True
        if state[x] == KNOWN and (is_seed or time[x] < cut):
            kept += 1
            i, j, k = coords(x, shape3)
            lo[0] = min(lo[0], i)
            lo[1] = min(lo[1], j)
            lo[2] = min(lo[2], k)
            hi[0] = max(hi[0], i)
            hi[1] = max(hi[1], j)
            hi[2] = max(hi[2], k)
        else:
            state[x] = template[x]
    return kept, lo, hi


@njit(cache=True)
def _rebuild_front(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, inverse_metric,
                   rev_ptr, rev, m, time, state, hc, hk, hp, hs, counter, seeds, lo, hi):
    """Give every free cell in the box [lo, hi) next to a kept cell the trial value a fresh
    march gives it by then, and push it. Returns the number of front cells.

    A fresh march updates a cell each time one of the cells its update reads is accepted
    (the seed block at once, then the others in order of value and index), from the cells
    accepted by then, and keeps the smallest; the replay does the same with the kept
    cells, hiding the later ones while each update runs."""
    s1 = shape3[2]
    s0 = shape3[1] * s1
    feeders = np.empty(6 + 2 * m, dtype=np.int64)
    keys = np.empty(6 + 2 * m)
    front = 0
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                x = (i * shape3[1] + j) * shape3[2] + k
                if state[x] != FAR:
                    continue
                # the kept cells x's update reads: face neighbours, then its stencil's cells
                nf = 0
                for d in range(6):
                    a = d // 2
                    c = i if a == 0 else (j if a == 1 else k)
                    stride = s0 if a == 0 else (s1 if a == 1 else 1)
                    if d % 2 == 0:
                        if c == 0:
                            continue
                        y = x - stride
                    else:
                        if c == shape3[a] - 1:
                            continue
                        y = x + stride
                    if state[y] == KNOWN:
                        feeders[nf] = y
                        nf += 1
                if has_stencils and kind[x] & _DIRECTION_AWARE:
                    q = aniso_of[x]
                    for r in range(2 * m):
                        y = neighbours[q, r]
                        if y < 0 or state[y] != KNOWN:
                            continue
                        seen = False
                        for f in range(nf):
                            if feeders[f] == y:
                                seen = True
                        if not seen:
                            feeders[nf] = y
                            nf += 1
                if nf == 0:
                    continue
                # order of acceptance: seeds first (key -inf), then by (T, index)
                for f in range(nf):
                    y = feeders[f]
                    keys[f] = -np.inf if _is_seed(seeds, y) else time[y]
                for f in range(1, nf):
                    y = feeders[f]
                    key = keys[f]
                    g = f
                    while g > 0 and (keys[g - 1] > key or (keys[g - 1] == key and feeders[g - 1] > y)):
                        feeders[g] = feeders[g - 1]
                        keys[g] = keys[g - 1]
                        g -= 1
                    feeders[g] = y
                    keys[g] = key
                for f in range(nf):
                    state[feeders[f]] = FAR
                best = np.inf
                f = 0
                while f < nf:
                    # reveal the next acceptance event (all the seeds at once)
                    if keys[f] == -np.inf:
                        while f < nf and keys[f] == -np.inf:
                            state[feeders[f]] = KNOWN
                            f += 1
                    else:
                        state[feeders[f]] = KNOWN
                        f += 1
                    t = cell_update(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time,
                                    state, x, i, j, k)
                    if t < best:
                        best = t
                if best < np.inf:
                    time[x] = best
                    state[x] = TRIAL
                    _push(hc, hk, hp, hs, x, best)
                    front += 1
    return front


@njit(cache=True, inline="always")
def _is_seed(seeds, y):
    for s in seeds:
        if s == y:
            return True
    return False
