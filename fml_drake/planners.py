"""The planners of a learner's map: one interface, one class per way of solving for T.

A :class:`Planner` answers queries on one state of a learner's maps (F, the tube, the
experience's paths, the configuration): :meth:`Planner.plan` gives the path from a start to a
goal and its arrival time, :meth:`Planner.arrival_time_field` the goal's whole T. It keeps what
it derives (waves, planning structures, the direction-aware metric) for the next query; the
learner makes a new one whenever its maps change, so a planner never sees a map change under it.

The configuration's ``planner`` field chooses the class (:func:`make_planner`):

- :class:`BoundedPlanner` (``"bounded"``) — the bounded fast-marching planner of
  :mod:`fml_drake.planning`: isotropic FML and, in 3-D with tubes two cells or more in
  radius, direction-aware FML through the causal Selling scheme on the tube's cells;
- :class:`SemiLagrangianPlanner` (``"semi-lagrangian"``) — direction-aware FML by the
  semi-Lagrangian solver and geodesic tracer of :mod:`fml_drake.anisotropic` over the whole
  grid (2-D, thin tubes).

A new variant is a subclass with a ``name``, registered in :data:`PLANNERS`, and that name
among :data:`fml_drake.config.PLANNERS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from fml_drake import anisotropic
from fml_drake import planning
from fml_drake.config import PLANNING_OPTIONS, FmlConfig
from fml_drake.eikonal import direction_metric_dual
from fml_drake.grid import Grid
from fml_drake.paths import NoPathError, interpolate

__all__ = ["Planner", "BoundedPlanner", "SemiLagrangianPlanner", "PLANNERS", "make_planner", "replanning_options",
           "unreachable"]

replanning_options = planning.replanning_options


def unreachable(start, goal) -> NoPathError:
    """The error of a goal the start cannot reach."""
    return NoPathError(
        f"the goal {np.asarray(goal).tolist()} cannot be reached from the start {np.asarray(start).tolist()}: "
        "obstacles enclose one of them"
    )


class Planner(ABC):
    """Plans on one state of a learner's maps.

    Args:
        grid: the learner's grid.
        config: its configuration.
        speed: F, float array of ``grid.shape`` (not copied: the learner replaces the planner
            before it changes F).
        tube: bool array of ``grid.shape``, the cells within ``aoi`` of a learned path.
        paths: the experience's paths ((n_i, d) world points), for the directions of
            direction-aware FML.
    """

    name: ClassVar[str]

    def __init__(self, grid: Grid, config: FmlConfig, speed: np.ndarray, tube: np.ndarray, paths: list):
        self.grid, self.config = grid, config
        self._speed, self._tube, self._paths = speed, tube, list(paths)
        self._metric = None

    @abstractmethod
    def plan(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, float]:
        """The path ((m, d) world points, ``start`` first, ``goal`` last) and T at the start.

        Raises:
            NoPathError: the goal cannot be reached from the start.
        """

    @abstractmethod
    def arrival_time_field(self, goal: np.ndarray) -> np.ndarray:
        """T over the whole grid for ``goal`` (a new array; inf where unreachable)."""

    def goals(self) -> list:
        """The goals whose solutions this planner keeps ((d,) world points)."""
        return []

    def repaired(self, speed: np.ndarray) -> "Planner | None":
        """A planner of the same maps with F changed to ``speed`` by obstacles (the tube and the
        experience unchanged) that reuses this one's work, or None if this kind cannot (the
        learner then makes a new one). This planner must not be used afterwards."""
        return None

    def seeded(self, config: FmlConfig, speed: np.ndarray) -> "Planner | None":
        """A planner of ``config`` for a copy of these maps whose F is ``speed`` (obstacles added or
        none; the tube and the experience the same), that takes from this one's map what did
        not change (the same plans as a new planner's, less work), or None if this kind cannot.
        This planner stays usable; it may make its own map first."""
        return None

    def dense_metric(self) -> np.ndarray | None:
        """The direction-aware metric tensors, ``grid.shape + (d, d)``, or None for isotropic FML."""
        if self.config.anisotropy <= 1.0:
            return None
        return self._metric_field()

    def _metric_field(self) -> np.ndarray:
        """The metric tensors of F and the experience's directions (``I / F²`` with anisotropy 1), kept."""
        if self._metric is None:
            if self._paths:
                tangents = anisotropic.tangent_field(self.grid, self._paths, self._tube,
                                                     k=self.config.tangent_neighbours)
            else:
                tangents = np.zeros(self.grid.shape + (self.grid.ndim,))
            self._metric = anisotropic.riemannian_metric(self._speed, tangents, self.config.anisotropy, self._tube)
        return self._metric


class BoundedPlanner(Planner):
    """The bounded fast-marching planner (:class:`fml_drake.planning.BoundedPlanner`) of each goal.

    Direction-aware (``anisotropy > 1``): the tube's cells carry their dual metric and the
    march there uses the causal Selling scheme; the rest of the grid is isotropic.
    """

    name = "bounded"

    def __init__(self, *args):
        super().__init__(*args)
        self._space = None
        self._goals: dict = {}
        self._tube_tangents = None  # the experience's tangents at every tube cell, made on first use
        self._previous: dict = {}  # goal planners of the map before an obstacle change, to repair
        self._previous_space = None  # that map's planning map, whose stencil rows the new one reuses

    def goals(self):
        return [np.array(key) for key in list(self._goals) + list(self._previous)]

    def repaired(self, speed):
        """The planner of the changed F: a goal's kept waves are repaired by its next query
        (:meth:`fml_drake.planning.BoundedPlanner.repaired`), so every plan is a new planner's, bit for bit."""
        new = BoundedPlanner(self.grid, self.config, speed, self._tube, self._paths)
        new._tube_tangents = self._tube_tangents
        if self._space is not None:
            new._previous = {key: (self._space, planner) for key, planner in self._goals.items()}
            new._previous_space = self._space
        else:  # changed again before a plan: the kept waves are still on the map before the first change
            new._previous, new._previous_space = self._previous, self._previous_space
        return new

    def seeded(self, config, speed):
        same_map = config.replace(**{name: getattr(self.config, name) for name in PLANNING_OPTIONS}) == self.config
        if not same_map or config.planner_for(self.grid.ndim) != self.name:
            return None  # another metric (its stencil rows differ), or another kind of planner
        lender = self._space if self._space is not None else self._previous_space
        if lender is None:
            lender = self._space = self._planning_map()
        new = BoundedPlanner(self.grid, config, speed, self._tube, self._paths)
        new._tube_tangents = self._tube_tangents  # each tube cell's tangent depends on the cell and the paths only
        new._previous_space = lender
        return new

    def plan(self, start, goal):
        try:
            plan = self._goal_planner(goal).plan(self.grid.to_index(start)[0])
        except planning.NoPath:
            raise unreachable(start, goal) from None
        path = self.grid.to_world(plan.path)
        path[0], path[-1] = start, goal
        return path, plan.arrival_time

    def arrival_time_field(self, goal):
        return self._goal_planner(goal).arrival_time()

    def _goal_planner(self, goal: np.ndarray) -> planning.BoundedPlanner:
        key = tuple(np.asarray(goal, dtype=float).tolist())
        planner = self._goals.get(key)
        if planner is None:
            if self._space is None:
                self._space = self._planning_map()
            previous = self._previous.pop(key, None)
            if previous is not None:
                planner = previous[1].repaired(self._space)
            else:
                planner = planning.BoundedPlanner(self._space, self.grid.to_index(goal)[0],
                                                  budget=self.config.exact_budget, step=self.config.step,
                                                  region_budget=self.config.region_budget)
            self._goals = {key: planner}  # one goal at a time keeps memory bounded
            self._previous = {}
        return planner

    def _planning_map(self) -> planning.PlanningMap:
        """The fine and coarse cell maps of F; direction-aware tube cells carry their dual metric."""
        coarsening, resolution = self.config.coarsening, self.grid.resolution
        # with the region off (region_budget 0) no query reads it: the map is made without it
        experience = self._tube if self.config.region_budget > 0 else None
        # the map before the obstacles changed, if any: what did not change is taken from it
        previous, self._previous_space = self._previous_space, None
        if self.config.anisotropy <= 1.0 or not self._paths:
            return planning.PlanningMap(self._speed, resolution, coarsening=coarsening, experience=experience,
                                        previous=previous)
        cells = np.flatnonzero((self._tube & (self._speed > 0)).reshape(-1))
        if self._tube_tangents is None:
            # at every tube cell, blocked or not, so a planner repaired after an obstacle change
            # takes its cells' rows (each cell's tangent depends on the cell alone)
            tube_cells = np.flatnonzero(self._tube.reshape(-1))
            index = np.stack(np.unravel_index(tube_cells, self.grid.shape), axis=1)
            self._tube_tangents = (tube_cells, anisotropic.tangents_at(self.grid, self._paths, index,
                                                                       k=self.config.tangent_neighbours))
        tube_cells, tube_tangents = self._tube_tangents
        tangents = tube_tangents[np.searchsorted(tube_cells, cells)]
        dual = direction_metric_dual(self._speed.reshape(-1)[cells], tangents, self.config.anisotropy)
        return planning.PlanningMap(self._speed, resolution, aniso_cells=cells, aniso_dual=dual,
                                    coarsening=coarsening, experience=experience, previous=previous)


class SemiLagrangianPlanner(Planner):
    """Direction-aware FML over the whole grid: T by the semi-Lagrangian solver, the path by the
    geodesic tracer (:mod:`fml_drake.anisotropic`), the goal's solution kept for its next queries."""

    name = "semi-lagrangian"

    def __init__(self, *args):
        super().__init__(*args)
        self._solutions: dict = {}

    def plan(self, start, goal):
        time, tracer = self._solution(goal)
        arrival = float(interpolate(np.where(np.isfinite(time), time, 1e300), self.grid.to_index(start))[0])
        if not np.isfinite(time[tuple(self.grid.cell_of(start)[0])]):
            raise unreachable(start, goal)
        path = tracer.path(start, step=self.config.step * self.grid.resolution)
        path[0] = start
        return path, arrival

    def arrival_time_field(self, goal):
        return self._solution(goal)[0].copy()

    def goals(self):
        return [np.array(key) for key in self._solutions]

    def _solution(self, goal: np.ndarray):
        key = tuple(np.asarray(goal, dtype=float).tolist())
        cached = self._solutions.get(key)
        if cached is None:
            metric = self._metric_field()
            blocked = self._speed <= 0
            radius = self.config.stencil_radius
            time = anisotropic.riemannian_travel_time(metric, self.grid, goal, blocked=blocked,
                                                      stencil_radius=radius)
            tracer = anisotropic.GeodesicTracer(time, metric, self.grid, goal, stencil_radius=radius,
                                                blocked=blocked)
            cached = (time, tracer)
            self._solutions = {key: cached}  # one goal at a time keeps memory bounded
        return cached


PLANNERS: dict[str, type[Planner]] = {cls.name: cls for cls in (BoundedPlanner, SemiLagrangianPlanner)}
"""Planner classes by the name the configuration's ``planner`` field gives them."""


def make_planner(grid: Grid, config: FmlConfig, speed: np.ndarray, tube: np.ndarray, paths: list) -> Planner:
    """The planner ``config.planner`` names (``"auto"`` resolved for the grid's dimension)."""
    return PLANNERS[config.planner_for(grid.ndim)](grid, config, speed, tube, paths)
