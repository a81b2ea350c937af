"""The two waves of FM²: distance from a set of cells, and travel time under a speed map.

Distances and times are in world units (``resolution`` is the cell edge ``h``).

- :func:`distance_from` — distance of every cell centre to the nearest cell of a set:
  an exact Euclidean distance transform by default, fast marching as an option.
- :func:`travel_time` — arrival time ``T`` of a wave seeded at a point (at its exact
  sub-cell position) moving with speed ``F``: the compiled :class:`ArrivalTimeSolver`
  by default, scikit-fmm (first or second order) as the reference.

:class:`ArrivalTimeSolver` is a first-order fast marching method (the upwind update
of Eq. 2 of the paper) compiled with numba. It can stop as soon as given cells are
known, and resume later: in plain arrival-time order every accepted cell holds exactly
the value a full march gives it, so a reader of final values
(:func:`final_time`) never depends on how far earlier queries pushed the wave. A march
may also be guided towards a target with an A*-like priority
``T(x) + |x - target| / (sqrt(d) F_max)``; that visits fewer cells, but its accepted
values can differ from a full march's (a first-order update depends on which neighbours
are known when a cell is accepted, and the guided order accepts some cells before a
neighbour that would have lowered them), so the learner marches in plain order.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
from numba import njit

from fml_drake._cells import block_corner
from fml_drake._cells import flat as cell_flat
from fml_drake._cells import segment_clear
from fml_drake._heap import pop as _pop
from fml_drake._heap import push_or_decrease as _push_or_decrease
from fml_drake._heap import sift_down as _sift_down

FAR, TRIAL, KNOWN = 0, 1, 2


# -- distance wave -------------------------------------------------------------------
def distance_from(cells: np.ndarray, resolution: float = 1.0, method: str = "edt", order: int = 1) -> np.ndarray:
    """Distance from every cell centre to the nearest cell of a set.

    Args:
        cells: bool array (any shape, 1-D to 3-D for ``edt``/``fmm``, any for ``scipy``);
            True marks the set the wave starts from.
        resolution: cell edge length; the result is in the same unit.
        method: ``"edt"`` exact Euclidean distance transform (default); ``"scipy"`` the
            same with ``scipy.ndimage``; ``"fmm"`` fast marching (scikit-fmm), which measures
            to the set's boundary half a cell beyond its centres, so ``h/2`` is added to agree
            with the exact transform on face neighbours.
        order: fast-marching order (1 or 2), only for ``method="fmm"``.

    Returns:
        float array of the same shape; 0 on the set, ``inf`` everywhere if the set is empty.
    """
    cells = np.asarray(cells, dtype=bool)
    if not cells.any():
        return np.full(cells.shape, np.inf)
    if method == "edt" and cells.ndim <= 3:
        import edt

        # edt measures non-zero voxels to the nearest zero voxel; its threads split
        # independent lines, so the result does not depend on their number.
        threads = min(os.cpu_count() or 1, 4)
        return edt.edt(np.ascontiguousarray(~cells), black_border=False, parallel=threads).astype(float) * resolution
    if method in ("edt", "scipy"):
        from scipy import ndimage

        return ndimage.distance_transform_edt(~cells) * resolution
    if method == "fmm":
        import skfmm

        if cells.all():
            return np.zeros(cells.shape)
        phi = np.where(cells, -1.0, 1.0)
        distance = skfmm.distance(phi, dx=float(resolution), order=int(order))
        return np.where(cells, 0.0, np.asarray(distance) + 0.5 * resolution)
    raise ValueError(f"unknown distance method {method!r}: use 'edt', 'scipy' or 'fmm'")


# -- travel-time wave --------------------------------------------------------------------
def travel_time(
    speed: np.ndarray,
    resolution: float,
    seed_index,
    method: str = "fmm",
    order: int = 1,
) -> np.ndarray:
    """Arrival time over the whole grid of a wave from one point under a speed map.

    Args:
        speed: speed F per cell, shape (n_1, ..., n_d), values >= 0 (0 = blocked).
        resolution: cell edge ``h`` (world units).
        seed_index: continuous index of the seed, shape (d,) (cell centres are whole
            numbers, see :class:`fml_drake.grid.Grid`).
        method: ``"fmm"`` the compiled solver (first order); ``"skfmm"`` scikit-fmm.
        order: 1 or 2, scikit-fmm only.

    Returns:
        T, same shape as ``speed``; ``inf`` where the wave never arrives.
    """
    speed = np.asarray(speed, dtype=float)
    if method == "fmm":
        solver = ArrivalTimeSolver(speed, resolution, seed_index)
        solver.march()
        return solver.arrival_time
    if method == "skfmm":
        return _skfmm_travel_time(speed, resolution, np.asarray(seed_index, dtype=float), order)
    raise ValueError(f"unknown travel-time method {method!r}: use 'fmm' or 'skfmm'")


def _skfmm_travel_time(speed, resolution, seed_index, order):
    import skfmm

    # A level set whose zero contour is a small sphere around the seed: scikit-fmm
    # initialises the cells next to it from the exact distance, so the seed keeps its
    # sub-cell position; the sphere's radius is added back afterwards.
    radius = 1.0 * resolution
    index_grids = np.meshgrid(*[np.arange(n, dtype=float) for n in speed.shape], indexing="ij")
    distance = resolution * np.sqrt(sum((g - s) ** 2 for g, s in zip(index_grids, seed_index)))
    phi = np.ma.MaskedArray(distance - radius, mask=speed <= 0)
    seed_speed = float(_interpolate(speed, seed_index))
    time = skfmm.travel_time(phi, np.where(speed > 0, speed, 1.0), dx=float(resolution), order=int(order))
    time = np.ma.filled(time, np.inf).astype(float)
    inside = distance <= radius
    time = np.where(inside, distance / max(seed_speed, 1e-12), time + radius / max(seed_speed, 1e-12))
    time[speed <= 0] = np.inf
    return time


def _interpolate(values: np.ndarray, index: np.ndarray) -> float:
    """Multilinear interpolation of a cell array at one continuous index (clamped)."""
    from scipy.ndimage import map_coordinates

    return float(map_coordinates(values, np.asarray(index, dtype=float).reshape(-1, 1), order=1, mode="nearest")[0])


class MarchState(NamedTuple):
    """The arrays of one resumable march, handed to the compiled kernels as one value.

    All cell arrays are flat (C order) over the grid padded to three axes.
    """

    speed: np.ndarray  # (n,) float64, F per cell
    blocked: np.ndarray  # (n,) bool, F <= 0
    shape3: np.ndarray  # (3,) int64, the grid's shape padded with ones
    time: np.ndarray  # (n,) float64, T (final where KNOWN, an upper bound where TRIAL)
    state: np.ndarray  # (n,) int8, FAR / TRIAL / KNOWN
    seeded: np.ndarray  # (n,) bool, cells that hold their straight-line time to the seed
    heap_cell: np.ndarray
    heap_key: np.ndarray
    heap_pos: np.ndarray
    heap_size: np.ndarray  # (1,) int64
    target3: np.ndarray  # (3,) float64, the A* target; NaN first entry for plain order
    numbers: np.ndarray  # (3,) float64: cell edge h, heuristic scale, cells accepted


class ArrivalTimeSolver:
    """Resumable first-order fast marching from one seed point under a speed map.

    Args:
        speed: F per cell, shape (n_1, ..., n_d) with d <= 3; 0 marks blocked cells.
        resolution: cell edge ``h``.
        seed_index: continuous index of the seed, shape (d,); it must lie in a cell with
            positive speed. The cells of the ``2^d`` block around it whose centre the
            seed sees (the segment between them keeps out of blocked cells, see
            :func:`fml_drake._cells.segment_clear`) start from their exact straight-line
            time to the seed; the others are reached by the march like any cell, so the
            wave never crosses a wall round the seed.

    Attributes:
        arrival_time: T, shape of ``speed``; ``inf`` where not (yet) reached. Values of
            cells not yet known are upper bounds (trial values) or ``inf``.
        known: bool array, cells whose T is final.
        seeded: bool array, the block cells started from the seed.

    Marched in plain order (no ``target_index``), a known cell holds the value a full
    march gives it, however far earlier calls went; :meth:`final_time` (and the compiled
    :func:`final_time`) march on until a cell is known, so a reader of final values never
    depends on how far the wave went before.
    """

    def __init__(self, speed: np.ndarray, resolution: float, seed_index):
        speed = np.ascontiguousarray(speed, dtype=np.float64)
        if speed.ndim > 3:
            raise ValueError(f"the compiled solver handles 1-D to 3-D grids, got {speed.ndim}-D; use method='skfmm'")
        self.shape = speed.shape
        self.resolution = float(resolution)
        self.seed_index = np.asarray(seed_index, dtype=float).reshape(-1)
        shape3 = np.ones(3, dtype=np.int64)
        shape3[: speed.ndim] = speed.shape
        self._ndim = speed.ndim
        flat_speed = speed.reshape(-1)
        n = flat_speed.size
        target3 = np.zeros(3)
        target3[0] = np.nan
        self._state_arrays = MarchState(
            speed=flat_speed,
            blocked=flat_speed <= 0.0,
            shape3=shape3,
            time=np.full(n, np.inf),
            state=np.zeros(n, dtype=np.int8),
            seeded=np.zeros(n, dtype=np.bool_),
            heap_cell=np.empty(n, dtype=np.int64),
            heap_key=np.empty(n, dtype=np.float64),
            heap_pos=np.full(n, -1, dtype=np.int64),
            heap_size=np.zeros(1, dtype=np.int64),
            target3=target3,
            numbers=np.array([self.resolution, 0.0, 0.0]),
        )
        self._inverse_max_speed = 1.0 / (math.sqrt(self._ndim) * max(float(speed.max()), 1e-300))
        self.heuristic_weight = 1.0
        seed3 = np.zeros(3)
        seed3[: self._ndim] = self.seed_index
        self._seed3 = seed3
        _seed(self._state_arrays, seed3)

    @property
    def march_state(self) -> MarchState:
        """The arrays the compiled kernels work on (for :mod:`fml_drake.paths`)."""
        return self._state_arrays

    @property
    def n_accepted(self) -> int:
        """Cells accepted so far (seed block excluded), by :meth:`march` and by readers of final values."""
        return int(self._state_arrays.numbers[2])

    @property
    def arrival_time(self) -> np.ndarray:
        return self._state_arrays.time.reshape(self.shape)

    @property
    def known(self) -> np.ndarray:
        return (self._state_arrays.state == KNOWN).reshape(self.shape)

    @property
    def seeded(self) -> np.ndarray:
        return self._state_arrays.seeded.reshape(self.shape)

    def flat_index(self, cells: np.ndarray) -> np.ndarray:
        cells = np.atleast_2d(np.asarray(cells, dtype=np.int64))
        return np.ravel_multi_index(tuple(cells.T), self.shape)

    def _set_target(self, target_index) -> None:
        m = self._state_arrays
        target3 = np.zeros(3)
        if target_index is None:
            target3[0] = np.nan  # plain arrival-time order
        else:
            target3[: self._ndim] = np.asarray(target_index, dtype=float).reshape(-1)
        # heuristic weight per cell of distance to the target; 0 = plain fast marching
        scale = 0.0 if np.isnan(target3[0]) else self.resolution * self._inverse_max_speed * self.heuristic_weight
        if not np.array_equal(target3, m.target3, equal_nan=True) or scale != m.numbers[1]:
            m.target3[:] = target3
            m.numbers[1] = scale
            _rekey(m.heap_cell, m.heap_key, m.heap_pos, m.heap_size, m.time, m.shape3, m.target3, scale)

    def march(self, target_index=None, until_cells=None) -> bool:
        """Advance the wave.

        Args:
            target_index: continuous index the wave is guided towards (A* priority;
                the values then accepted can differ from a full march's, see the module
                docstring); None marches in plain arrival-time order.
            until_cells: integer cell indices (m, d) that must become known before the
                march stops; None marches until the heap is empty.

        Returns:
            True if every cell in ``until_cells`` is known (or the grid is done), False
            if the wave ran out first (those cells are unreachable).
        """
        self._set_target(target_index)
        if until_cells is None:
            wanted = np.empty(0, dtype=np.int64)
        else:
            wanted = self.flat_index(until_cells)
        _march(self._state_arrays, wanted)
        return bool(np.all(self._state_arrays.state[wanted] == KNOWN))

    def final_time(self, cells) -> np.ndarray:
        """Final T of integer cells (m, d), marching on as far as needed; ``inf`` if unreachable."""
        flat = self.flat_index(cells)
        return np.array([final_time(self._state_arrays, int(c)) for c in flat])


# -- compiled kernels ----------------------------------------------------------------------
@njit(cache=True)
def _coords(flat, shape3):
    k = flat % shape3[2]
    rest = flat // shape3[2]
    j = rest % shape3[1]
    i = rest // shape3[1]
    return i, j, k


@njit(cache=True)
def _heuristic_at(i, j, k, target3, scale):
    if scale == 0.0:
        return 0.0
    di = i - target3[0]
    dj = j - target3[1]
    dk = k - target3[2]
    return scale * math.sqrt(di * di + dj * dj + dk * dk)


@njit(cache=True)
def _heuristic(flat, shape3, target3, scale):
    if scale == 0.0:
        return 0.0
    i, j, k = _coords(flat, shape3)
    return _heuristic_at(i, j, k, target3, scale)


@njit(cache=True)
def _rekey(heap_cell, heap_key, heap_pos, heap_size, time, shape3, target3, scale):
    size = heap_size[0]
    for p in range(size):
        heap_key[p] = time[heap_cell[p]] + _heuristic(heap_cell[p], shape3, target3, scale)
    for p in range(size // 2 - 1, -1, -1):
        _sift_down(heap_cell, heap_key, heap_pos, size, p)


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


# Where T is this many times the cell's step h / F or more, the quadratic in T itself
# loses the step to cancellation (its discriminant is a difference of T^2-sized terms):
# the update is then solved for T - a0, which keeps full precision. Below it, the
# classic form, whose results the tests and benchmarks were measured with.
_RELATIVE_FORM_ABOVE = 1e6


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
def _solve_update(speed, shape3, h, time, state, flat, i, j, k):
    """First-order upwind update of cell ``flat`` at (i, j, k) from its known neighbours (Eq. 2)."""
    f = speed[flat]
    if f <= 0.0:
        return np.inf
    s0 = shape3[1] * shape3[2]
    s1 = shape3[2]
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
def _seed(m, seed3):
    """Start the march: the block cells the seed sees take their straight-line time."""
    speed = m.speed
    shape3 = m.shape3
    h = m.numbers[0]
    idx = np.empty(3, dtype=np.int64)
    # speed at the seed by multilinear interpolation over its block
    seed_speed = 0.0
    weight_sum = 0.0
    for corner in range(8):
        w = block_corner(seed3, shape3, corner, idx)
        if w < 0.0:
            continue
        flat = cell_flat(idx[0], idx[1], idx[2], shape3)
        if speed[flat] > 0.0:
            seed_speed += w * speed[flat]
            weight_sum += w
    if weight_sum > 0.0:
        seed_speed /= weight_sum
    # the block's cells that see the seed start from their straight-line time to it
    centre = np.empty(3)
    for corner in range(8):
        if block_corner(seed3, shape3, corner, idx) < 0.0:
            continue
        flat = cell_flat(idx[0], idx[1], idx[2], shape3)
        if speed[flat] <= 0.0 or m.state[flat] == KNOWN:
            continue
        for axis in range(3):
            centre[axis] = idx[axis]
        if not segment_clear(seed3, centre, m.blocked, shape3, 0.5):
            continue
        dist2 = 0.0
        for axis in range(3):
            d = (idx[axis] - seed3[axis]) * h
            dist2 += d * d
        m.time[flat] = math.sqrt(dist2) / (0.5 * (speed[flat] + seed_speed))
        m.state[flat] = KNOWN
        m.seeded[flat] = True
    # the neighbours of the seeded cells become trial cells
    for corner in range(8):
        if block_corner(seed3, shape3, corner, idx) < 0.0:
            continue
        flat = cell_flat(idx[0], idx[1], idx[2], shape3)
        if m.seeded[flat]:
            _relax_neighbours(speed, shape3, h, m.time, m.state, m.heap_cell, m.heap_key, m.heap_pos,
                              m.heap_size, flat, np.zeros(3), 0.0)


@njit(cache=True)
def _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, nb, i, j, k, target3, scale):
    if state[nb] == KNOWN or speed[nb] <= 0.0:
        return
    t = _solve_update(speed, shape3, h, time, state, nb, i, j, k)
    if t < time[nb]:
        time[nb] = t
        state[nb] = TRIAL
        _push_or_decrease(heap_cell, heap_key, heap_pos, heap_size, nb, t + _heuristic_at(i, j, k, target3, scale))


@njit(cache=True)
def _relax_neighbours(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat, target3, scale):
    i, j, k = _coords(flat, shape3)
    s0 = shape3[1] * shape3[2]
    s1 = shape3[2]
    if i > 0:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat - s0, i - 1, j, k, target3, scale)
    if i < shape3[0] - 1:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat + s0, i + 1, j, k, target3, scale)
    if j > 0:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat - s1, i, j - 1, k, target3, scale)
    if j < shape3[1] - 1:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat + s1, i, j + 1, k, target3, scale)
    if k > 0:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat - 1, i, j, k - 1, target3, scale)
    if k < shape3[2] - 1:
        _relax_one(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat + 1, i, j, k + 1, target3, scale)


@njit(cache=True, inline="always")
def _accept_next(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, target3, scale):
    """Accept the heap's first cell (its T is final) and update its neighbours; returns it."""
    flat = _pop(heap_cell, heap_key, heap_pos, heap_size)
    state[flat] = KNOWN
    _relax_neighbours(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, flat, target3, scale)
    return flat


@njit(cache=True)
def final_time(m, flat):
    """The final T of cell ``flat``: the march goes on until the cell is known.

    ``inf`` for a blocked cell and for a cell the wave never reaches. Every reader of T
    that must not depend on how far earlier queries pushed the wave reads through here,
    or through :func:`ensure_final` and then :func:`known_time`.
    """
    time = m.time
    state = m.state
    if state[flat] == KNOWN:
        return time[flat]
    if m.blocked[flat]:
        return np.inf
    speed, shape3, h, scale = m.speed, m.shape3, m.numbers[0], m.numbers[1]
    heap_cell, heap_key, heap_pos, heap_size, target3 = m.heap_cell, m.heap_key, m.heap_pos, m.heap_size, m.target3
    accepted = 0
    while heap_size[0] > 0 and state[flat] != KNOWN:
        _accept_next(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, target3, scale)
        accepted += 1
    m.numbers[2] += accepted
    if state[flat] != KNOWN:
        return np.inf
    return time[flat]


@njit(cache=True)
def ensure_final(m, lo, hi):
    """March on until every free cell of the box ``lo..hi`` (3 axes, inclusive, clipped
    to the grid) is known, or the wave has stopped without reaching it.

    Afterwards :func:`known_time` gives the final T of every cell in the box. One call
    per box keeps the readers' inner loops free of the march (a kernel that may march
    is far slower to call, whether it marches or not).
    """
    shape3 = m.shape3
    for i in range(max(lo[0], 0), min(hi[0], shape3[0] - 1) + 1):
        for j in range(max(lo[1], 0), min(hi[1], shape3[1] - 1) + 1):
            for k in range(max(lo[2], 0), min(hi[2], shape3[2] - 1) + 1):
                flat = cell_flat(i, j, k, shape3)
                if m.state[flat] != KNOWN and not m.blocked[flat]:
                    final_time(m, flat)


@njit(cache=True, inline="always")
def known_time(time, state, flat):
    """T of a cell if it is known, else ``inf`` (final values after :func:`ensure_final`)."""
    return time[flat] if state[flat] == KNOWN else np.inf


@njit(cache=True)
def _march(m, wanted):
    # count the wanted cells still unknown; a popped cell is looked up in a sorted,
    # duplicate-free copy (a duplicate would never be counted down)
    time, state = m.time, m.state
    speed, shape3, h, scale = m.speed, m.shape3, m.numbers[0], m.numbers[1]
    heap_cell, heap_key, heap_pos, heap_size, target3 = m.heap_cell, m.heap_key, m.heap_pos, m.heap_size, m.target3
    order = np.unique(wanted)
    remaining = 0
    for w in order:
        if state[w] != KNOWN:
            remaining += 1
    check = order.size > 0
    accepted = 0
    while heap_size[0] > 0:
        if check and remaining == 0:
            break
        flat = _accept_next(speed, shape3, h, time, state, heap_cell, heap_key, heap_pos, heap_size, target3, scale)
        accepted += 1
        if check and flat >= order[0] and flat <= order[-1]:
            p = np.searchsorted(order, flat)
            if p < order.size and order[p] == flat:
                remaining -= 1
    m.numbers[2] += accepted
