r"""Planning at a cost bounded by the query, not the grid: which wave serves a query.

A plan is the descent (:func:`fml_drake.paths.descend`) on the arrival time ``T`` of a
wave from the goal (:class:`fml_drake.eikonal.Wave`). The wave is needed only where the
path will run, so :class:`BoundedPlanner` bounds the work of a query in two steps:

1. **Exact, budgeted.** The wave from the goal is marched over the whole grid in plain
   arrival-time order until the start's neighbourhood is known (and on while the smallest
   trial value is ``<= theta``, the largest of them), but for at most ``budget`` accepted
   cells. Its values are those of a march over the whole grid, bit for bit, so the path
   is the full-march path. The wave is kept per goal: a later start it already covers
   costs only the descent. (A start that the experience region of 3 holds is served there.)
2. **Corridor.** Otherwise a coarse wave (blocks of ``coarsening``\ :sup:`d` cells, each at
   the largest speed of its cells) from the goal and one from the start give the coarse
   blocks on near-optimal routes, ``T_goal + T_start <= (1 + epsilon) T* + slack``, with the
   coarse chain from the start down ``T_goal``, dilated by ``margin`` blocks (the start wave
   goes on only from blocks whose sum is near that bound: :meth:`Wave.march_below`); the fine wave
   is marched exactly *inside that corridor* until the start is known. Its path is not
   bit-identical to the full-march path; the documented guarantee, measured over many
   random queries (``tests/test_planning.py``), is a path within one cell (Hausdorff) of
   it with κ within 0.01. If the corridor does not connect the start to the goal (a
   coarse block bridged a thin wall) the fine wave is marched over the whole grid, so the
   planner is complete: a path exists iff the start and the goal are face-connected
   through free cells (which the free cells' labels tell at once, so a start with no path
   is refused without that march).
3. **Experience region**, tried first when the map has experience. The coarse blocks
   holding an experience cell (the demonstrations' tube), dilated by ``region_margin``
   blocks, form a region fixed by the map. A start whose corridor lies inside the region
   (and whose goal's block is in it) is served by the goal's wave over the whole region:
   marched once per goal, by the goal's first query whichever branch serves it (within
   ``region_budget`` cells), then kept, so every later start near the experience costs the corridor's coarse part
   and the descent, a few milliseconds. Since that query marches the region anyway, such a
   start is not given the exact wave as well, even within ``budget``. Its domain holds the
   corridor's blocks; the guarantee is the corridor's, measured the same way
   (``tests/test_planning.py``; on the queries measured, the region's paths were the full march's).
   A start whose corridor leaves the region is tried on the exact wave (1), then served
   by the kept region wave *continued* into the corridor's blocks outside it, the region's values held fixed, so it marches
   only those blocks. The continuation serves only if none of its known cells would lower
   a region value the descent may read: its values then solve the eikonal equation on the
   region and the corridor together, a domain that holds the corridor's; otherwise (the
   corridor offers a shortcut between two parts of the region) the query takes step 2.

Which branch serves a query — decided before any fine cell is marched, from the coarse
goal wave's estimate of the cells an exact march would accept — and every value it
computes are functions of the speed map (and metric), the goal and the start alone,
never of earlier queries; the caches (the map's coarse speeds, a goal's coarse wave,
exact wave and region wave) only save work.

Points are continuous indices of the grid (cell centres on whole numbers), ``(d,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fml_drake._jit import njit
from fml_drake import eikonal
from fml_drake._cells import last_axis_inner, widened_box
from fml_drake.eikonal import _DIRECTION_AWARE, CLOSED, FAR, KNOWN, TRIAL, CellMap, Wave
from fml_drake.eikonal import cell_update, coords, holders_of
from fml_drake._heap import push as _push
from fml_drake.paths import REACHED, UNREACHABLE, descend, interpolate_usable, lower_neighbour
from fml_drake.repair import changed_cells, repair_wave

__all__ = ["BoundedPlanner", "NoPath", "Plan", "PlanningMap", "coarse_speed_map", "default_coarsening",
           "replanning_options"]

COARSE_CELLS = 32_768
"""About how many cells the coarse grid has (see :func:`default_coarsening`)."""

REPLANNING_COARSE_CELLS = 125_000
"""About how many cells the coarse grid has when the map changes between plans (3 at 150³;
see :func:`replanning_options`)."""

REPLANNING_EXACT_BUDGET = 50_000
"""The exact budget when the map changes between plans (see :func:`replanning_options`)."""

_LOWERING_TOLERANCE = 1e-9
"""Relative change of a known value that a continuation of the region wave may make (rounding)."""


class NoPath(RuntimeError):
    """The start and the goal are not connected through free cells."""


@dataclass
class Plan:
    """One query's outcome.

    Attributes:
        path: (m, d) continuous indices from the start to the goal (both exact).
        mode: ``"exact"`` (full-march values), ``"experience"`` (the goal's kept wave over
            the experience region), ``"extended"`` (that wave continued into the corridor's
            blocks outside the region), ``"corridor"`` (exact march inside the coarse
            corridor) or ``"full"`` (the corridor could not serve).
        arrival_time: T interpolated at the start.
        cells: fine cells accepted for this query (0 when a kept wave already covered it),
            the region wave's included when this query marched it.
    """

    path: np.ndarray
    mode: str
    arrival_time: float
    cells: int


def default_coarsening(shape, coarse_cells: int = COARSE_CELLS) -> int:
    """Edge of a coarse block: the smallest whole number giving at most about ``coarse_cells``
    coarse cells (:data:`COARSE_CELLS`: 5 at 150³, 6 at 1000², 1 on small grids)."""
    cells = float(np.prod(shape))
    return max(1, int(math.ceil((cells / coarse_cells) ** (1.0 / len(shape)) - 1e-9)))


def replanning_options(shape) -> dict:
    """Planning options (``FastMarchingLearner.set_planning(**options)``) for a map that
    changes before most plans, as among moving or perceived obstacles: the station plans so.

    - ``region_budget`` 0: no experience region. Its wave is marched once per goal and map and
      then serves every start near the experience in milliseconds, which pays when one map
      serves many plans; when the map changes before most plans, each start's corridor costs less.
    - ``coarsening`` for about :data:`REPLANNING_COARSE_CELLS` coarse cells (3 at 150³, against
      5 by default): a corridor of narrower blocks holds fewer fine cells, and a block as wide
      as a thin wall no longer bridges it, so the corridor connects where the default one fell
      back to the whole grid.
    - ``exact_budget`` :data:`REPLANNING_EXACT_BUDGET`: only starts near the goal take the exact
      wave, whose repair after a change re-marches it from the change on; the others take their
      corridor.

    What it costs and how far its paths lie from the whole grid's: docs/replanning.md.
    """
    return {"region_budget": 0, "coarsening": default_coarsening(shape, REPLANNING_COARSE_CELLS),
            "exact_budget": REPLANNING_EXACT_BUDGET}


def coarse_speed_map(speed: np.ndarray, factor: int) -> np.ndarray:
    """Speed of blocks of ``factor^d`` cells: the largest speed of their cells (0 if all are blocked).

    The largest speed keeps a fast tube a few cells wide as fast on the coarse grid as on
    its spine (a harmonic or arithmetic mean prices it too dear, and the coarse route then
    misses it: measured in ``docs/fast_planning.md``). A block with any free cell is free,
    so two face-connected free cells lie in the same or face-adjacent free blocks: the
    coarse grid never disconnects what the fine one connects.
    """
    speed = np.ascontiguousarray(speed, dtype=float)
    c = int(factor)
    coarse = tuple(-(-n // c) for n in speed.shape)
    out = np.zeros(coarse)
    # one pass in memory order, the innermost loop along the array's last axis (numpy's max
    # over the blocks' strided axes took 5x as long at 150³)
    _block_max(speed.reshape(-1), last_axis_inner(speed.shape), c, out.reshape(-1), last_axis_inner(coarse))
    return out


@njit(cache=True)
def _block_max(speed, shape3, c, out, coarse3):
    """``out`` (flat over ``coarse3``, zeros) := the largest ``speed`` (flat over ``shape3``,
    values >= 0) of each block of c^d cells."""
    n1, n2 = shape3[1], shape3[2]
    o1, o2 = coarse3[1], coarse3[2]
    for i in range(shape3[0]):
        for j in range(n1):
            base = (i * n1 + j) * n2
            row = ((i // c) * o1 + j // c) * o2
            for kb in range(o2):
                best = out[row + kb]
                for k in range(kb * c, min(kb * c + c, n2)):
                    v = speed[base + k]
                    if v > best:
                        best = v
                out[row + kb] = best


@njit(cache=True, inline="always")
def _block_of(i, j, k, c, coarse3):
    """The flat coarse block (over ``coarse3``) of the cell at (i, j, k), blocks of c cells a side."""
    return ((i // c) * coarse3[1] + j // c) * coarse3[2] + k // c


@njit(cache=True)
def _remake_blocks(old, speed, shape3, c, out, coarse3):
    """``out`` (flat over ``coarse3``) := the largest ``speed`` (flat over ``shape3``) of each
    block of c^d cells that holds a cell whose speed differs from ``old``'s; the other blocks
    stay. One pass over the cells, in memory order."""
    n0, n1, n2 = shape3[0], shape3[1], shape3[2]
    last = -1
    for x in range(speed.shape[0]):
        if old[x] == speed[x]:
            continue
        i, j, k = coords(x, shape3)
        b = _block_of(i, j, k, c, coarse3)
        if b == last:
            continue
        last = b
        best = 0.0
        for ii in range((i // c) * c, min((i // c) * c + c, n0)):
            for jj in range((j // c) * c, min((j // c) * c + c, n1)):
                base = (ii * n1 + jj) * n2
                for kk in range((k // c) * c, min((k // c) * c + c, n2)):
                    v = speed[base + kk]
                    if v > best:
                        best = v
        out[b] = best


@njit(cache=True)
def _raise_blocks(out, cells, values, shape3, c, coarse3):
    """``out`` (flat over ``coarse3``) := the larger of it and ``values`` of the flat ``cells``
    (over ``shape3``) in each block of c^d cells."""
    for r in range(cells.shape[0]):
        i, j, k = coords(cells[r], shape3)
        b = _block_of(i, j, k, c, coarse3)
        if values[r] > out[b]:
            out[b] = values[r]


class PlanningMap:
    """What every query on one speed map shares, whatever its goal: the fine cell map and the coarse guide.

    Args:
        speed: F per cell (d = 2 or 3), 0 on blocked cells.
        resolution: cell edge ``h``.
        aniso_cells: optional flat indices of direction-aware cells (the tube's free cells).
        aniso_dual: their dual metrics ``D = M^-1``, shape (n, d, d)
            (:func:`fml_drake.eikonal.direction_metric_dual`).
        coarsening: edge of a coarse block in cells; default :func:`default_coarsening`.
        experience: optional bool mask of the grid's shape, the experience's cells (the
            tube); with it the planner has an experience region (see the module docstring).
        region_margin: dilation of the experience's blocks into the region, in blocks.
        previous: optionally the map of the same grid, metric directions and experience
            before F changed by obstacles: its unchanged stencil rows are reused
            (:func:`fml_drake.eikonal.cell_map`; the same map, less work).
    """

    def __init__(self, speed, resolution, *, aniso_cells=None, aniso_dual=None, coarsening: int | None = None,
                 experience=None, region_margin: int = 2, previous: "PlanningMap | None" = None):
        speed = np.ascontiguousarray(speed, dtype=np.float64)
        if speed.ndim not in (2, 3):
            raise ValueError(f"the planner works on 2-D and 3-D grids, got {speed.ndim}-D")
        self.shape = speed.shape
        self.ndim = speed.ndim
        self.h = float(resolution)
        lender = None if previous is None else previous.cells
        self.cells, self._reach = eikonal._cell_map(speed, resolution, aniso_cells, aniso_dual, lender,
                                                    None if previous is None else previous.stencil_reach)
        self.coarsening = default_coarsening(self.shape) if coarsening is None else int(coarsening)
        if self.coarsening < 1:
            raise ValueError(f"coarsening must be a positive whole number of cells, got {coarsening}")
        # a path of time T is at most fastest * T long
        self.fastest = max(1.0, float(speed.max()) if speed.size else 1.0)
        # the coarse guide is isotropic: a direction-aware cell enters it at its largest
        # speed (along the demonstrations), so the guide never prices the tube too dear
        coarse = self._block_speeds(speed, previous)
        self._blocks = coarse.copy()  # the blocks' largest speeds, before the direction-aware cells raise them
        self._along = None  # the direction-aware cells' largest speeds (their order)
        if aniso_cells is not None and len(aniso_cells):
            cells = np.asarray(aniso_cells, dtype=np.int64)
            dual = np.asarray(aniso_dual, dtype=float)
            along = np.empty(len(cells))
            fresh = np.ones(len(cells), dtype=bool)
            if previous is not None and previous._along is not None and previous.cells.speed.size == speed.size:
                # a cell direction-aware before at the same speed has the same metric (its
                # direction is its own): its largest speed is the one computed then
                rows = previous.cells.aniso_of[cells]
                fresh = rows < 0
                fresh[~fresh] = previous.cells.speed[cells[~fresh]] != self.cells.speed[cells[~fresh]]
                along[~fresh] = previous._along[rows[~fresh]]
            if fresh.any():
                along[fresh] = np.sqrt(np.linalg.eigvalsh(dual[fresh])[:, -1])
            self._along = along
            self.fastest = max(self.fastest, float(along.max()))
            # the block of a direction-aware cell at its largest speed: the same blocks as the
            # largest of a guide map holding it (the maximum is exact), without copying F
            _raise_blocks(coarse.reshape(-1), cells, along, last_axis_inner(self.shape), self.coarsening,
                          last_axis_inner(coarse.shape))
        self.coarse = eikonal.cell_map(coarse, self.h * self.coarsening)
        self.coarse_shape = coarse.shape
        self._closed = None  # the fine state template: CLOSED on blocked cells
        self._labels = None  # the free cells' face-connected components (flat), made on first use
        self.region = None  # coarse blocks of the experience region (bool, coarse shape), or None
        self.region_cells = 0  # fine cells in its blocks
        if experience is not None:
            self._set_region(np.asarray(experience, dtype=bool), int(region_margin))

    def _block_speeds(self, speed: np.ndarray, previous: "PlanningMap | None") -> np.ndarray:
        """:func:`coarse_speed_map` of ``speed``; from a previous map of the grid, only the blocks
        holding a cell whose speed changed are made again (the same values: each is a maximum)."""
        # (a previous map over the same memory, changed in place, would hide the changes)
        usable = (previous is not None and previous.shape == self.shape and previous.coarsening == self.coarsening
                  and not np.may_share_memory(previous.cells.speed, self.cells.speed))
        if not usable:
            return coarse_speed_map(speed, self.coarsening)
        coarse = previous._blocks.copy()
        _remake_blocks(previous.cells.speed, self.cells.speed, last_axis_inner(self.shape), self.coarsening,
                       coarse.reshape(-1), last_axis_inner(coarse.shape))
        return coarse

    @property
    def stencil_reach(self) -> int:
        """A bound on the fine map's :func:`~fml_drake.eikonal.stencil_reach`: exact for a map made
        anew, and for one that reused a previous map's rows the larger of that map's bound and
        its new rows' reach (what the repair and the next map's reuse need: a larger bound only
        widens the boxes they scan)."""
        if self._reach is None:
            self._reach = eikonal.stencil_reach(self.cells)
        return self._reach

    def _set_region(self, experience: np.ndarray, margin: int) -> None:
        """The experience region: coarse blocks holding a free experience cell, dilated by ``margin`` blocks."""
        if experience.shape != self.shape:
            raise ValueError(f"experience must have the grid's shape {self.shape}, got {experience.shape}")
        cells = np.flatnonzero(experience.reshape(-1) & ~self.cells.blocked)
        if cells.size == 0:
            return
        region = np.zeros(self.coarse_shape, dtype=bool)
        region[tuple(np.stack(np.unravel_index(cells, self.shape)) // self.coarsening)] = True
        region = _dilated(region, margin)
        self.region = region
        self.region_cells = int(np.count_nonzero(region)) * self.coarsening ** self.ndim

    def fresh_state(self) -> np.ndarray:
        """A wave state over the whole grid: ``CLOSED`` on blocked cells, ``FAR`` elsewhere."""
        if self._closed is None:
            self._closed = np.where(self.cells.blocked, np.int8(CLOSED), np.int8(FAR))
        return self._closed.copy()

    def blocked_at(self, index) -> bool:
        return bool(self.cells.blocked[self._flat_cell(index)])

    def connected(self, a, b) -> bool:
        """Whether the free cells holding continuous indices ``a`` and ``b`` are face-connected
        through free cells: exactly when a plan between them exists (the stencils join only
        face-connected cells). The labels of the free cells are made on first use (40-80 ms at
        150³), so a query that would find no path need not march the goal's whole component."""
        if self._labels is None:
            self._labels = ndimage.label(~self.cells.blocked.reshape(self.shape))[0].reshape(-1)
        first, second = self._labels[self._flat_cell(a)], self._labels[self._flat_cell(b)]
        return bool(first != 0 and first == second)

    def _flat_cell(self, index) -> int:
        cell = np.clip(np.floor(np.asarray(index, dtype=float) + 0.5).astype(int), 0, np.asarray(self.shape) - 1)
        return int(np.ravel_multi_index(tuple(cell), self.shape))

    def to_coarse(self, index) -> np.ndarray:
        """A fine continuous index in coarse continuous-index units."""
        return (np.asarray(index, dtype=float) + 0.5) / self.coarsening - 0.5

    def coarse_cell(self, index) -> tuple:
        """The coarse cell holding a fine continuous index."""
        cell = np.floor(self.to_coarse(index) + 0.5).astype(int)
        return tuple(np.clip(cell, 0, np.asarray(self.coarse_shape) - 1))


class BoundedPlanner:
    """Paths from any start to one goal at a cost bounded by the query's corridor, not the grid.

    A planner keeps its waves between queries and works on them during one (the exact wave
    resumes, a continuation opens cells on the region wave and closes them again), so a
    planner serves one thread at a time.

    Args:
        space: the :class:`PlanningMap`.
        goal_index: continuous index of the goal, shape (d,), in a free cell.
        budget: cells the exact wave from the goal may accept; a query whose estimate
            exceeds it takes the corridor.
        epsilon: relative slack of the near-optimal coarse set.
        margin: dilation of that set, in coarse blocks.
        sources_slack: absolute slack of that set, in coarse blocks' travel time at the
            end points' speed (the coarse wave's error near its point sources).
        step: arc-length step of the descent, cells.
        region_budget: the experience region serves only if its blocks hold at most this
            many cells (its wave is marched whole).
    """

    def __init__(self, space: PlanningMap, goal_index, *, budget: int = 300_000, epsilon: float = 0.02,
                 margin: int = 1, sources_slack: float = 1.0, step: float = 0.25, region_budget: int = 600_000):
        self.space = space
        self.goal = np.asarray(goal_index, dtype=float).reshape(-1)
        if self.goal.shape != (space.ndim,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f"goal must be a finite continuous index of shape ({space.ndim},), got {goal_index!r}")
        if space.blocked_at(self.goal):
            raise ValueError(f"goal {self.goal.tolist()} lies in a blocked cell")
        self.budget = int(budget)
        self.epsilon = float(epsilon)
        self.margin = int(margin)
        self.sources_slack = float(sources_slack)
        self.step = float(step)
        self.region_budget = int(region_budget)
        # the coarse start wave goes on only from cells with T_goal + T_start below the
        # band's bound plus this many blocks' travel time (None: over the whole grid). At
        # 4 its band equalled the whole wave's on 590 random starts of the benchmark's maps
        # and 400 on random mazes (at 1 on 532 of the 590; a test compares them), in
        # 40-46 % of the time
        self._prune_slack: float | None = 4.0
        self._exact_wave = None  # the budgeted wave from the goal, made on first use
        self._exact_stale = False  # a kept exact wave still on the map before a change (repaired on use)
        self._region_wave = None  # the goal's wave over the experience region, made on first use
        self._region_partial = False  # a repaired region wave not yet marched to its end
        self._coarse_wave = None  # the coarse goal wave, made on first use, marched as far as read
        self._opened_mask = None  # cells a continuation of the region wave opened (False between queries)
        self.last_repair: dict = {}  # RepairStats of the waves repaired since :meth:`repaired`, by wave

    def repaired(self, space: PlanningMap) -> "BoundedPlanner":
        """This goal's planner on a changed map ``space`` (same grid), its kept waves repaired.

        The exact wave and the experience region's wave are repaired where the change reaches
        (:func:`fml_drake.repair.repair_wave`) instead of being marched again (the exact wave by
        the first query that takes the exact branch, from the map it was marched on); the repaired
        region wave is marched on by the queries, each only until its start is known (to the
        end before a continuation off the region needs the whole of it), so a plan from the
        arm's place after a change between it and the goal marches only the cells between the
        change and the arm. The coarse goal wave is repaired the same way (made anew only when
        the change reaches its seed block).
        Every plan of the repaired planner is the plan of a new planner on ``space``, bit for
        bit. This planner's waves are taken over (changed in place): use only the planner
        returned.

        Raises:
            ValueError: the goal lies in a blocked cell of ``space``.
        """
        if tuple(space.shape) != tuple(self.space.shape):
            raise ValueError(f"the changed map must have the grid's shape {self.space.shape}, got {space.shape}")
        new = BoundedPlanner(space, self.goal, budget=self.budget, epsilon=self.epsilon, margin=self.margin,
                             sources_slack=self.sources_slack, step=self.step, region_budget=self.region_budget)
        new._prune_slack = self._prune_slack
        changed = None
        if self._exact_wave is not None:
            # repaired by the first query that takes the exact branch (:attr:`_exact`), from the
            # map it was marched on: a query the region or the corridor serves never pays for it
            new._exact_wave, new._exact_stale = self._exact_wave, True
        if self._region_wave is not None and new._region_serves():
            if changed is None:
                changed = changed_cells(self.space.cells, space.cells)
            template = new._state_over(space.region, (self.goal,))
            if not np.array_equal(self.space.region, space.region):
                old_template = self._state_over(self.space.region, (self.goal,))
                changed = np.union1d(changed, np.flatnonzero(old_template != template))
            wave = self._region_wave
            stats = repair_wave(wave, space.cells, template, changed, space.stencil_reach)
            if stats is not None:
                # marched on only as far as the queries need: the region's first query after
                # a change often needs only the cells up to its start, not the whole region
                new._region_wave, new._region_partial = wave, True
                new.last_repair["region"] = stats
        if self._coarse_wave is not None:
            # the coarse goal wave too: the corridors' bands and the estimates read it, and a
            # march of it anew was about half of a replanned corridor's cost (isotropic, 150³,
            # coarse blocks of 3 cells)
            coarse = space.coarse
            template = np.where(coarse.blocked, np.int8(CLOSED), np.int8(FAR))
            stats = repair_wave(self._coarse_wave, coarse, template, changed_cells(self.space.coarse, coarse))
            if stats is not None:
                new._coarse_wave = self._coarse_wave
                new.last_repair["coarse"] = stats
        self._exact_wave = self._region_wave = self._coarse_wave = None  # taken over
        return new

    # -- queries ------------------------------------------------------------------------------
    def plan(self, start_index) -> Plan:
        """Path from ``start_index`` (continuous index, (d,)) to the goal.

        Raises:
            ValueError: the start is not a finite index inside the grid, or lies in a blocked cell.
            NoPath: the start is not connected to the goal.
        """
        space = self.space
        start = np.asarray(start_index, dtype=float).reshape(-1)
        if start.shape != (space.ndim,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start must be a finite continuous index of shape ({space.ndim},), got {start_index!r}")
        if np.any(start < -0.5) or np.any(start > np.asarray(space.shape) - 0.5):
            raise ValueError(f"start {start.tolist()} lies outside the grid")
        if space.blocked_at(start):
            raise ValueError(f"start {start.tolist()} lies in a blocked cell")
        wanted = self._neighbourhood(start)
        # a goal the experience region serves has its region wave marched by its first query,
        # whichever branch serves that query, so every later start near or off the
        # experience finds it kept
        region_cells = 0
        region_serves = self._region_serves()
        band = outside = None
        if region_serves:
            if self._region_wave is None:
                region_cells = self._region.accepted
            # a start whose corridor lies in the region: its wave is marched already (by
            # this query if it is the goal's first), so the exact wave is not marched too
            band = self._band(start)
            outside = band & ~space.region
            if not outside.any():
                before = self._region.accepted
                theta = self._region_up_to(wanted)
                region_cells += self._region.accepted - before
                if self._known(self._region, start):
                    return self._finish(self._region, theta, start, "experience", region_cells)
        if self.exact_estimate(start) <= self.budget:
            wave = self._exact
            before = wave.accepted
            reason, theta = wave.march(wanted, budget=self.budget)
            if reason != "budget" and self._known(wave, start) and self._within_budget(wave, theta):
                return self._finish(wave, theta, start, "exact", region_cells + wave.accepted - before)
            if reason == "empty":
                raise NoPath("the start is not connected to the goal through free cells")
        if band is None:
            band = self._band(start)
        if region_serves:
            before = self._region.accepted
            self._region_up_to(None)  # a continuation holds the whole region's values fixed
            region_cells += self._region.accepted - before
            plan = self._extended(self._region, outside, start, wanted, region_cells)
            if plan is not None:
                return plan
        wave = Wave(space.cells, self.goal, self._state_over(band, (start, self.goal)))
        reason, theta = wave.march(wanted)
        if self._known(wave, start):
            return self._finish(wave, theta, start, "corridor", region_cells + wave.accepted)
        # no path at all: said at once, instead of marching the goal's whole component to find it
        if not space.connected(start, self.goal):
            raise NoPath("the start is not connected to the goal through free cells")
        # the march over the whole grid is the exact wave's, resumed past its budget (and kept:
        # it serves a later start only as it would within the budget, :meth:`_within_budget`)
        wave = self._exact
        before = wave.accepted
        reason, theta = wave.march(wanted)
        if not self._known(wave, start):
            raise NoPath("the start is not connected to the goal through free cells")
        return self._finish(wave, theta, start, "full", region_cells + wave.accepted - before)

    def arrival_time(self) -> np.ndarray:
        """T over the whole grid (the exact wave marched to its end); inf where unreachable."""
        wave = self._exact
        wave.march()
        return wave.known_time().reshape(self.space.shape)

    def corridor(self, start_index) -> np.ndarray:
        """Fine cells of a start's corridor (bool, grid shape; blocked cells excluded)."""
        return (self.corridor_state(np.asarray(start_index, dtype=float)) != CLOSED).reshape(self.space.shape)

    def corridor_state(self, start) -> np.ndarray:
        """The initial state of a start's corridor wave: ``FAR`` inside the corridor, ``CLOSED`` outside.

        The corridor is the union of (a) the coarse chain from the start down the coarse
        goal wave to the goal (face neighbours of decreasing T, so it is connected) and (b)
        the coarse blocks on near-optimal routes, ``T_goal + T_start <= (1 + epsilon) T* +
        slack``, dilated by ``margin`` blocks (together: :meth:`_band`), plus the cell
        blocks round the start and the goal.
        """
        start = np.asarray(start, dtype=float)
        return self._state_over(self._band(start), (start, self.goal))

    def _state_over(self, blocks, points) -> np.ndarray:
        """A wave state ``FAR`` on the free cells of the coarse ``blocks`` (bool, coarse shape) and
        of the cell blocks round ``points`` (and their rings), ``CLOSED`` elsewhere."""
        space = self.space
        state = np.full(space.cells.speed.size, np.int8(CLOSED))
        ends = np.stack([_block_round(p, space.shape) for p in points])
        _open_blocks(np.argwhere(blocks).astype(np.int64), space.coarsening, ends.astype(np.int64),
                     space.cells.blocked, space.cells.shape3, state, np.empty(0, dtype=np.int64))
        return state

    def _band(self, start) -> np.ndarray:
        """The corridor's coarse blocks (bool, coarse shape): see :meth:`corridor_state`."""
        space = self.space
        c = space.coarsening
        coarse = space.coarse
        coarse_shape = space.coarse_shape
        c_start = space.to_coarse(start)
        start_wave = Wave(coarse, c_start)
        start_flat = int(np.ravel_multi_index(space.coarse_cell(start), coarse_shape))
        goal_wave = self._coarse_goal_known(np.array([start_flat]))
        reach = float(goal_wave.known_time()[start_flat])
        slowness = 1.0 / _seed_speed(coarse, goal_wave) + 1.0 / _seed_speed(coarse, start_wave)
        block_time = space.h * c * slowness
        if np.isfinite(reach):
            # best <= reach + T_start(start cell) <= reach + h c / F_start, so every cell of
            # the band (and the minimum) has T_start, and T_goal + T_start, below this bound;
            # the start wave goes on only from cells a little above it at most
            # (Wave.march_below; the slack covers the grid's departure from the continuum)
            bound = (reach + block_time) * (1.0 + self.epsilon) + self.sources_slack * block_time
            if self._prune_slack is None:
                # the goal wave is read where T_goal <= bound (the band): marched one block's
                # time beyond, a cell it leaves unknown is one the whole wave leaves out
                goal_wave.march_below(bound + block_time)
                start_wave.march_below(bound)
            else:
                # the start wave prunes where T_goal - prune slack > bound - T_start, and the band
                # reads T_goal only where T_start is known too: the goal wave is marched on only
                # as far as those tests read it (Wave.march_below_guided). A band cell has
                # T_goal <= bound - T_start, below what its test reads, so it is known; a cell
                # left unknown is one the whole goal wave would prune and leave out alike
                start_wave.march_below_guided(bound, goal_wave, self._prune_slack * block_time)
            goal_time = goal_wave.known_time()
        else:
            goal_wave.march()  # the start's block is not reached: the whole wave, as before
            goal_time = goal_wave.known_time()
            start_wave.march()
        total = goal_time + start_wave.known_time()
        best = float(np.min(total))
        # relative slack for route choice, absolute slack for the coarse wave's error
        # near its point sources (a few blocks' travel time at the end points' speed)
        band = total <= best + self.epsilon * best + self.sources_slack * block_time
        _coarse_chain(goal_wave.time, goal_wave.state, coarse.shape3, coarse.kind, coarse.aniso_of,
                      coarse.neighbours, start_flat, band)
        band = band.reshape(coarse_shape)
        return _dilated(band, self.margin)

    def exact_estimate(self, start) -> float:
        """Fine cells an exact march to ``start`` would accept, estimated from the coarse goal wave.

        ``c^d`` times the coarse cells whose time does not exceed the largest coarse time
        round the start; infinite if the start's coarse cells are not reached. A function
        of the goal and the start alone, so the branch a query takes is too.
        """
        space = self.space
        c_start = space.to_coarse(start)
        lo = np.clip(np.floor(c_start).astype(int), 0, np.asarray(space.coarse_shape) - 1)
        hi = np.clip(lo + 2, 0, np.asarray(space.coarse_shape))
        box = tuple(slice(a, b) for a, b in zip(lo, hi))
        flat = np.arange(np.prod(space.coarse_shape)).reshape(space.coarse_shape)[box].reshape(-1)
        # the box's cells known, and with them every coarse cell up to their largest time
        times = self._coarse_goal_known(flat).known_time()
        finite = times[flat][np.isfinite(times[flat])]
        if finite.size == 0:
            return np.inf
        return float(np.count_nonzero(times <= finite.max())) * space.coarsening ** space.ndim

    # -- internals ---------------------------------------------------------------------------
    @property
    def _exact(self) -> Wave:
        """The budgeted wave from the goal: a kept one repaired onto this map on first use
        after a change (:meth:`repaired`), or a new one."""
        if self._exact_stale:
            self._exact_stale = False
            wave, cells = self._exact_wave, self.space.cells
            stats = repair_wave(wave, cells, self.space.fresh_state(), changed_cells(wave.cells, cells),
                                self.space.stencil_reach)
            if stats is None:  # the change reached the goal's seed block: marched anew
                self._exact_wave = None
            else:
                self.last_repair["exact"] = stats
        if self._exact_wave is None:
            self._exact_wave = Wave(self.space.cells, self.goal, self.space.fresh_state())
        return self._exact_wave

    def _within_budget(self, wave: Wave, theta: float) -> bool:
        """Whether a march of the exact wave to ``theta`` accepts at most ``budget`` cells: a
        fresh wave would serve the query within its budget. (The kept wave may have been marched
        past the budget by a query that fell back to the whole grid, or by :meth:`arrival_time`;
        its cells with ``T <= theta`` are those such a march accepts, the seed block aside.)"""
        if wave.accepted <= self.budget:
            return True
        arrays = wave._arrays
        below = np.count_nonzero((arrays.state == KNOWN) & (arrays.time <= theta))
        seeds = wave.seeds()
        below -= np.count_nonzero(arrays.time[seeds] <= theta)
        return below <= self.budget

    def _region_serves(self) -> bool:
        """Whether the experience region's wave may serve this goal: the region exists, is within
        ``region_budget`` cells and holds the goal's block. A function of the map and the goal."""
        space = self.space
        if space.region is None or space.region_cells > self.region_budget:
            return False
        return bool(space.region[space.coarse_cell(self.goal)])

    def _extended(self, wave, outside, start, wanted, region_cells):
        """The kept region wave continued into the corridor's blocks ``outside`` the region (and
        the cell block round the start), the region's values held fixed; None if that does not
        serve the query.

        The new cells are opened on the kept wave, marched from the region's known cells until
        the start is known, the path descended, and the wave put back as it was (the new cells
        closed, the heap emptied, the count restored), so the kept wave stays the goal's wave
        over the region. The continuation serves only if none of its known cells would give a
        region cell a lower value ``<= theta`` (the values the descent may read, and any region
        value that would drop to them, :func:`_lowers_a_known_value`): then the values up to
        theta solve the discrete eikonal equation on the region and the new cells together,
        the march over that union, whose domain holds the corridor's.
        """
        space = self.space
        cells = space.cells
        arrays = wave._arrays
        c, d = space.coarsening, space.ndim
        blocks = np.argwhere(outside).astype(np.int64)
        ends = _block_round(start, space.shape)[None].astype(np.int64)
        opened = np.empty(blocks.shape[0] * c ** d + int(np.prod(ends[0, 1] - ends[0, 0])), dtype=np.int64)
        n = _open_blocks(blocks, c, ends, cells.blocked, cells.shape3, arrays.state, opened)
        if n == 0:
            return None
        opened = opened[:n]
        if self._opened_mask is None:
            self._opened_mask = np.zeros(cells.speed.size, dtype=bool)
        mask = self._opened_mask
        before = wave.accepted
        try:
            mask[opened] = True
            _enter_from_known(*cells, *arrays, opened)
            reason, theta = wave.march(wanted)
            if not self._known(wave, start):
                return None
            if _lowers_a_known_value(*cells, arrays.time, arrays.state, opened, mask, theta, wave.seeds(),
                                     space.region.reshape(-1), space.coarse.shape3, c):
                return None
            return self._finish(wave, theta, start, "extended", region_cells + wave.accepted - before)
        finally:
            mask[opened] = False
            arrays.state[opened] = CLOSED
            arrays.heap_size[0] = 0
            arrays.counter[0] = before

    @property
    def _region(self) -> Wave:
        """The goal's wave over the experience region (and the goal's block), marched to its end."""
        if self._region_wave is None:
            wave = Wave(self.space.cells, self.goal, self._state_over(self.space.region, (self.goal,)))
            wave.march()
            # the region's cells the wave cannot reach are outside its domain: a continuation
            # (:meth:`_extended`) then changes only the cells it opens
            wave.state[wave.state == FAR] = CLOSED
            self._region_wave = wave
        return self._region_wave

    def _region_up_to(self, wanted) -> float:
        """The region wave marched until the ``wanted`` flat cells are known (None: to its end),
        and the largest ``T`` among them, ``theta``, up to which the descent reads it.

        The wave is the region's whole march, or one a repair left part of the way (a march is
        the same accepted sequence wherever it stops), so every cell with ``T <= theta`` holds
        its value in the whole march either way and a descent that reads only those cells
        gives one path, as the exact branch's does.
        """
        wave = self._region
        reason, theta = wave.march(wanted) if wanted is not None else wave.march()
        if self._region_partial and (wanted is None or reason == "empty"):
            wave.march()
            wave.state[wave.state == FAR] = CLOSED  # as the region's own march leaves it
            self._region_partial = False
        return np.inf if wanted is None else theta

    def _coarse_goal_known(self, wanted) -> Wave:
        """The coarse goal wave, marched until the ``wanted`` flat coarse cells are known (those
        it can reach) and every cell up to their largest time with them.

        The wave is marched only as far as the queries read it, and resumed by a later query
        that reads farther (at 150³ the whole coarse wave took about a quarter of a corridor
        plan); its known values are the whole march's, whatever point it stopped at.
        """
        if self._coarse_wave is None:
            self._coarse_wave = Wave(self.space.coarse, self.space.to_coarse(self.goal))
        wave = self._coarse_wave
        wanted = np.asarray(wanted, dtype=np.int64)
        wanted = wanted[~self.space.coarse.blocked[wanted]]
        if wanted.size:  # (an empty list would march the whole wave)
            wave.march(wanted)
        return wave

    def _neighbourhood(self, index):
        """Free flat cells the descent's first steps read: the 2^d block round the point and its ring."""
        space = self.space
        shape = np.asarray(space.shape)
        base = np.clip(np.floor(index).astype(int), 0, np.maximum(shape - 2, 0))
        lo = np.maximum(base - 1, 0)
        hi = np.minimum(base + 3, shape)
        cells = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij"), -1)
        cells = cells.reshape(-1, space.ndim)
        flat = np.ravel_multi_index(tuple(cells.T), space.shape)
        return flat[~space.cells.blocked[flat]]

    def _known(self, wave, start) -> bool:
        cell = np.clip(np.floor(start + 0.5).astype(int), 0, np.asarray(self.space.shape) - 1)
        return wave.state[np.ravel_multi_index(tuple(cell), self.space.shape)] == KNOWN

    def _finish(self, wave, theta, start, mode, cells) -> Plan:
        space = self.space
        path, status = descend(space.cells, wave.time, wave.state, theta, wave.seeds(), start, self.goal, self.step,
                               space.fastest)
        if status == UNREACHABLE:
            raise NoPath("the start is not connected to the goal through free cells")
        if status != REACHED:
            raise NoPath(f"the descent from {start.tolist()} did not reach the goal ({mode} wave)")
        start3 = np.zeros(3)
        start3[: space.ndim] = start
        arrival = interpolate_usable(wave.time, wave.state, theta, space.cells.shape3, start3)
        return Plan(path=path, mode=mode, arrival_time=float(arrival), cells=int(cells))


def _dilated(blocks: np.ndarray, margin: int) -> np.ndarray:
    """``blocks`` (bool) dilated by ``margin`` steps of the full 3^d neighbourhood; the
    dilation runs over the blocks' bounding box widened by ``margin`` only (the same result)."""

    box = widened_box(blocks, margin) if margin > 0 else None
    if box is None:
        return blocks
    out = np.zeros_like(blocks)
    out[box] = ndimage.binary_dilation(blocks[box], iterations=margin,
                                       structure=np.ones((3,) * blocks.ndim, dtype=bool))
    return out


def _block_round(point, shape) -> np.ndarray:
    """(2, d) lower and upper (exclusive) cell of the block round a point and its ring."""
    base = np.floor(np.asarray(point, dtype=float)).astype(int)
    return np.stack([np.maximum(base - 1, 0), np.minimum(base + 3, shape)])


@njit(cache=True)
def _open_blocks(blocks, c, ends, blocked, shape3, state, opened):
    """Mark FAR every free ``CLOSED`` cell of the coarse ``blocks`` (k, d) of edge c and of the
    boxes ``ends`` (e, 2, d); write those cells to ``opened`` (unless it is empty: a new
    wave's state needs no list); return their number."""
    d = blocks.shape[1]
    lo = np.zeros(3, dtype=np.int64)
    hi = np.ones(3, dtype=np.int64)
    n = 0
    for b in range(blocks.shape[0] + ends.shape[0]):
        for a in range(d):
            if b < blocks.shape[0]:
                lo[a] = blocks[b, a] * c
                hi[a] = min(lo[a] + c, shape3[a])
            else:
                lo[a] = ends[b - blocks.shape[0], 0, a]
                hi[a] = ends[b - blocks.shape[0], 1, a]
        for i in range(lo[0], hi[0]):
            for j in range(lo[1], hi[1]):
                base = (i * shape3[1] + j) * shape3[2]
                for k in range(lo[2], hi[2]):
                    x = base + k
                    if state[x] == CLOSED and not blocked[x]:
                        state[x] = FAR
                        if opened.size > 0:
                            opened[n] = x
                        n += 1
    return n


@njit(cache=True)
def _enter_from_known(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours,
                      inverse_metric, rev_ptr, rev, m, time, state, hc, hk, hp, hs, counter, opened):
    """Put the ``opened`` (FAR) cells that have a known neighbour on the heap, at their update's value."""
    s1 = shape3[2]
    s0 = shape3[1] * s1
    for x in opened:
        # whether x has a known face neighbour or a known cell in its stencil, written out
        # (most opened cells have none, and a call per cell cost more than the test)
        i, j, k = coords(x, shape3)
        touches = ((i > 0 and state[x - s0] == KNOWN) or (i < shape3[0] - 1 and state[x + s0] == KNOWN)
                   or (j > 0 and state[x - s1] == KNOWN) or (j < shape3[1] - 1 and state[x + s1] == KNOWN)
                   or (k > 0 and state[x - 1] == KNOWN) or (k < shape3[2] - 1 and state[x + 1] == KNOWN))
        if not touches and has_stencils and kind[x] & _DIRECTION_AWARE:
            q = aniso_of[x]
            for r in range(2 * m):
                nb = neighbours[q, r]
                if nb >= 0 and state[nb] == KNOWN:
                    touches = True
                    break
        if not touches:
            continue
        t = cell_update(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time, state, x, i, j, k)
        if t < np.inf:
            time[x] = t
            state[x] = TRIAL
            _push(hc, hk, hp, hs, x, t)


@njit(cache=True)
def _lowers_a_known_value(speed, blocked, shape3, h, has_stencils, kind, aniso_of, weights, neighbours,
                          inverse_metric, rev_ptr, rev, m, time, state, opened, is_opened, theta, seeds,
                          region, coarse_shape3, c):
    """Whether the known cells of ``opened`` (``is_opened``: their mask) would give a cell of
    the region a value ``<= theta`` lower (by more than rounding) than the one it holds: a
    known region cell whose update from its neighbours now drops to ``<= theta``, or a free
    region cell the region's own march could not reach (closed) whose update is ``<= theta``;
    the cells checked are the face neighbours of the known opened cells and the cells whose
    stencils hold them. ``region``: the region's coarse blocks, flat over ``coarse_shape3``
    (blocks of ``c`` cells a side).

    The test is on the new value, not the old: a region cell above theta lowered below it
    would carry the lower value on to the cells the descent reads. If no such cell exists,
    every value ``<= theta`` is the march's over the region and the opened cells together (the
    first cell, in the order of that march, whose value differed would be one of them)."""
    strides = (shape3[1] * shape3[2], shape3[2], 1)
    for y in opened:
        if state[y] != KNOWN:
            continue
        cy = coords(y, shape3)
        first, last = holders_of(has_stencils, kind, rev_ptr, y)
        # the six face neighbours, then the cells whose stencils hold y (as the march relaxes)
        for d in range(6 + last - first):
            if d < 6:
                a = d // 2
                direction = 2 * (d % 2) - 1
                n = cy[a] + direction
                if not 0 <= n < shape3[a]:
                    continue
                z = y + direction * strides[a]
            else:
                z = rev[first + d - 6]
            # the cheap tests first, written out: most neighbours of an opened cell are
            # opened too, and a call per neighbour (each array argument counted in and
            # out) cost 17x the whole check
            if is_opened[z] or blocked[z] or (state[z] != KNOWN and state[z] != CLOSED):
                continue
            if _would_drop(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time, state, z,
                           theta, seeds, region, coarse_shape3, c):
                return True
    return False


@njit(cache=True)
def _would_drop(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time, state, z, theta, seeds,
                region, coarse_shape3, c):
    """Whether the free, not opened cell z (known or closed), if a region cell and not a seed,
    would now take a value ``<= theta`` below its own (by more than rounding; a closed cell's
    own is infinite)."""
    i, j, k = coords(z, shape3)
    block = ((i // c) * coarse_shape3[1] + j // c) * coarse_shape3[2] + k // c
    if not region[block]:
        return False  # outside the region and the opened blocks: outside the continuation's domain
    for s in seeds:
        if s == z:
            return False
    t = cell_update(speed, shape3, h, has_stencils, kind, aniso_of, weights, neighbours, m, time, state, z, i, j, k)
    if t > theta:
        return False
    if state[z] != KNOWN:
        return True
    return t < time[z] * (1.0 - _LOWERING_TOLERANCE)


@njit(cache=True)
def _coarse_chain(time, state, shape3, kind, aniso_of, neighbours, start, out):
    """Mark in ``out`` the walk from ``start`` to the face neighbour of lowest T, down to a seed cell."""
    x = start
    for _ in range(time.shape[0]):
        out[x] = True
        if state[x] != KNOWN:
            return
        x = lower_neighbour(time, state, np.inf, shape3, False, kind, aniso_of, neighbours, 0, x)
        if x < 0:
            return  # a seed cell


def _seed_speed(cells: CellMap, wave: Wave) -> float:
    seeds = wave.seeds()
    return max(float(cells.speed[seeds].min()), 1e-12) if seeds.size else 1e-12
