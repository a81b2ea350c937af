"""Fast Marching Learning (Algorithm 1), auto-learning (Eq. 6) and obstacles (Eq. 7).

The learner keeps its experience (demonstrations and auto-learned paths) and the maps
derived from it:

1. every path is painted into the grid (every cell its segments cross);
2. the painted cells are dilated by a disc (2-D) or sphere (3-D) of radius ``aoi``
   cells: the *tube*;
3. a wave from the cells outside the tube gives, inside it, the distance ``D`` to the
   nearest cell without experience;
4. ``F = sat + (1 - sat) min(D / D_ref, 1)``: ``sat`` outside the tube, 1 on its spine.
   ``depth_scale="tube"`` (default) takes ``D_ref = aoi + 1``, the depth of a straight
   tube's centre line, so every path's spine runs at full speed however many tubes
   merge elsewhere; ``depth_scale="max"`` takes the largest depth on the grid, the
   literal linear rescale of Algorithm 1, under which one wide merged region slows
   every other tube (so a freshly auto-learned path can score κ below the threshold);
5. obstacles (known at teaching time or added later) slow F by Eq. 7: within
   ``obstacle_aoi`` cells of an obstacle F rises linearly from 0 to ``sat``;
6. planning: a wave from the goal under F gives T; the path is the descent on T
   (:class:`fml_drake.planning.BoundedPlanner`: the goal's wave over the blocks round
   the experience when they hold the query's corridor; else the exact wave when the
   query's estimated cost is within ``exact_budget`` cells — the full-march path bit for
   bit — and otherwise a wave marched exactly inside a coarse corridor of near-optimal
   routes; the non-exact paths lie within one cell (Hausdorff) of the full-march path
   with κ within 0.01, measured over many random queries in ``tests/test_planning.py``).

Direction-aware FML (``anisotropy=a > 1``, an extension of the paper): inside the tube
travel along the demonstrations is ``a`` times cheaper than across them, through the
Riemannian metric ``M = (t t^T / a^2 + I - t t^T) / F^2`` (``t`` the local direction of
the demonstrations); T solves the anisotropic eikonal equation and the path follows the
geodesic direction ``-M^-1 grad T``. κ, auto-learning and obstacles work as in the
isotropic learner; ``a = 1`` is the paper's method. Two solvers serve it, chosen by
:meth:`FastMarchingLearner.direction_aware_scheme`:

- ``"selling"`` — in 3-D with tubes at least two cells in radius (``aoi >= 2``): the
  causal Selling scheme of :mod:`fml_drake.eikonal` on the tube's cells only (the rest
  of the grid is isotropic, so no dense tensor field), planned by the same bounded
  planner as isotropic FML;
- ``"semi-lagrangian"`` — in 2-D, or with thinner tubes: the semi-Lagrangian solver and
  geodesic tracer of :mod:`fml_drake.anisotropic` over the whole grid. In one-cell tubes
  (LASA's) a Selling stencil's offsets, up to about ``a`` cells long, leave the curved
  tube and its traced paths cycle (SEA 400-1000 mm² against 114 on five LASA shapes).

The maps live in a :class:`fml_drake.speed_map.SpeedMap`: every distance transform runs
over the box where it can matter only, adding one path (auto-learning) recomputes the
tube and ``D`` only in the box the new tube can influence, adding obstacles recomputes
Eq. 7 only within ``obstacle_aoi`` of the new cells, and either gives the same map, bit
for bit, as learning everything again.

The parameters live in one :class:`fml_drake.config.FmlConfig`, shared by the
constructor, :meth:`FastMarchingLearner.save` and :meth:`FastMarchingLearner.load`. A
call that raises changes nothing: every update is computed first and committed last.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from fml_drake._files import ArchiveReader, remove_stale_temporaries_beside, write_atomically
from fml_drake.config import FmlConfig, option_names
from fml_drake.grid import MAX_GRID_CELLS, Grid, as_points
from fml_drake.orientation import (check_orientations, experienced_orientations, mean_orientation, orientations_along,
                                   sample_set)
from fml_drake.paths import NoPathError, interpolate, time_parametrize
from fml_drake.planning import BoundedPlanner, NoPath, PlanningMap
from fml_drake.speed_map import SpeedMap

FILE_FORMAT = "fml_drake.experience"
FILE_VERSION = 2
ORIENTATIONS_FILE_VERSION = 3
"""Version of a file whose experience carries orientations (one without is still version 2)."""
READABLE_VERSIONS = (1, 2, 3)
MAX_PATHS = 1_000_000
"""Most paths an experience file may hold."""
MAX_PATH_POINTS = 10_000_000
"""Most points one path of an experience file may hold."""


@dataclass
class Experience:
    """The paths a learner has learned from.

    Attributes:
        paths: list of (n_i, d) arrays, world units.
        auto_learned: one flag per path; False for a demonstration.
        times: one (n_i,) array of sample times in seconds per path, or None where unknown.
        orientations: one (n_i, 4) array of tool orientations per path (unit quaternions
            w, x, y, z, see :mod:`fml_drake.orientation`), or None where not recorded.
    """

    paths: list = field(default_factory=list)
    auto_learned: list = field(default_factory=list)
    times: list = field(default_factory=list)
    orientations: list = field(default_factory=list)

    def __post_init__(self):
        if not self.orientations:
            self.orientations = [None] * len(self.paths)

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def demonstrations(self) -> list:
        """The taught paths (not auto-learned)."""
        return [p for p, auto in zip(self.paths, self.auto_learned) if not auto]


@dataclass
class PlanResult:
    """The outcome of :meth:`FastMarchingLearner.plan`.

    Attributes:
        path: (m, d) world points from the start to the goal.
        kappa: mean speed F along the path before any auto-learning (Eq. 6).
        auto_learned: whether the path was added to the experience.
        start, goal: (d,) world points.
        arrival_time: T at the start (world length / speed).
        length: arc length of the path, world units.
    """

    path: np.ndarray
    kappa: float
    auto_learned: bool
    start: np.ndarray
    goal: np.ndarray
    arrival_time: float
    length: float


class FastMarchingLearner:
    """Learns point-to-point motions from demonstrations with Fast Marching Learning.

    Args:
        grid: the workspace grid.
        config: the parameters, an :class:`~fml_drake.config.FmlConfig` (default: its
            defaults). Keyword options (``sat=``, ``aoi=``, ... every field of
            ``FmlConfig``) build one, or change fields of ``config``.
        obstacles: bool array of ``grid.shape``, obstacles known at teaching time.

    Raises:
        TypeError: ``grid`` is not a :class:`~fml_drake.grid.Grid`, an option is unknown
            or of the wrong kind.
        ValueError: an option is out of range (the message names the limit), or the
            grid cannot serve it (``stencil_radius`` 2 or 3 in 3-D).

    The parameters are read through attributes of the same names (``learner.sat``,
    ...); ``auto_learning`` and ``kappa_threshold`` may be set, since they only change
    what :meth:`plan` does with a path.
    """

    def __init__(self, grid: Grid, config: FmlConfig | None = None, *, obstacles=None, **options):
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be a fml_drake.Grid, got {type(grid).__name__}")
        if config is None:
            config = FmlConfig()
        elif not isinstance(config, FmlConfig):
            raise TypeError(f"config must be an FmlConfig, got {type(config).__name__}; "
                            "pass the parameters by name (sat=..., aoi=...)")
        unknown = sorted(set(options) - set(option_names()))
        if unknown:
            raise TypeError(f"unknown learner option(s) {', '.join(map(repr, unknown))}; "
                            f"the options are {', '.join(option_names())}")
        if options:
            config = config.replace(**options)
        self.grid = grid
        self._config = config.check_for(grid.ndim)
        teaching = np.zeros(grid.shape, dtype=bool)
        if obstacles is not None:
            teaching = self._check_mask(obstacles, "obstacles").copy()
        self._teaching_obstacles = teaching
        self.experience = Experience()
        self._map = SpeedMap(grid.shape, sat=self.sat, aoi=self.aoi, depth_scale=self.depth_scale,
                             obstacle_aoi=self.obstacle_aoi, obstacles=teaching.copy())
        self._clear_caches()

    # -- parameters ---------------------------------------------------------------------
    @property
    def config(self) -> FmlConfig:
        """The parameters (frozen)."""
        return self._config

    sat = property(lambda self: self._config.sat, doc="Speed of cells without experience.")
    aoi = property(lambda self: self._config.aoi, doc="Tube radius in cells.")
    step = property(lambda self: self._config.step, doc="Descent step in cells.")
    depth_scale = property(lambda self: self._config.depth_scale, doc="'tube' or 'max'.")
    anisotropy = property(lambda self: self._config.anisotropy, doc="Along/across speed ratio.")
    tangent_neighbours = property(lambda self: self._config.tangent_neighbours,
                                  doc="Samples averaged into each tube cell's direction.")
    stencil_radius = property(lambda self: self._config.stencil_radius, doc="Direction-aware stencil.")
    obstacle_aoi = property(lambda self: self._config.effective_obstacle_aoi,
                            doc="Obstacles' area of influence in cells (resolved, see FmlConfig).")

    @property
    def kappa_threshold(self) -> float:
        """A planned path with κ below it is auto-learned."""
        return self._config.kappa_threshold

    @kappa_threshold.setter
    def kappa_threshold(self, value) -> None:
        self._config = self._config.replace(kappa_threshold=value)

    @property
    def auto_learning(self) -> bool:
        """Whether :meth:`plan` auto-learns by default."""
        return self._config.auto_learning

    @auto_learning.setter
    def auto_learning(self, value) -> None:
        self._config = self._config.replace(auto_learning=value)

    # -- public state -------------------------------------------------------------------
    @property
    def velocity_map(self) -> np.ndarray:
        """F, float array of ``grid.shape`` in [0, 1] (read-only view; later changes of the map do not change it)."""
        return self._map.view("speed")

    @property
    def tube(self) -> np.ndarray:
        """Cells within ``aoi`` of a learned path (bool, ``grid.shape``, read-only view)."""
        return self._map.view("tube")

    @property
    def metric(self) -> np.ndarray | None:
        """The direction-aware metric tensors, ``grid.shape + (d, d)``, or None for isotropic FML.

        Built on demand from F, the tube and the experience's directions (a dense field:
        at 150³ that is 245 MB; the ``"selling"`` scheme plans without it).
        """
        if self.anisotropy <= 1.0:
            return None
        view = self._direction_metric().view()
        view.flags.writeable = False
        return view

    @property
    def obstacles(self) -> np.ndarray:
        """All obstacle cells, known at teaching time and added later (bool, ``grid.shape``, read-only view)."""
        return self._map.view("obstacles")

    @property
    def default_goal(self) -> np.ndarray:
        """Centroid of the demonstrations' last points (world, (d,))."""
        demos = self.experience.demonstrations
        if not demos:
            raise ValueError("no demonstration has been learned, so there is no default goal: pass goal=")
        return np.mean([d[-1] for d in demos], axis=0)

    # -- learning -------------------------------------------------------------------------
    def learn(self, demonstrations, times=None, orientations=None) -> "FastMarchingLearner":
        """Learn from demonstrations, replacing any previous experience (Algorithm 1).

        Args:
            demonstrations: non-empty sequence of (n_i, d) arrays, world units, n_i >= 2,
                each moving (not all its points the same).
            times: optional sequence of (n_i,) sample times in seconds, one per
                demonstration (used to follow the demonstrations' speed).
            orientations: optional sequence of (n_i, 4) tool orientations (unit quaternions
                w, x, y, z; None for a demonstration without), one per demonstration: the
                experience :meth:`orientations_along` reproduces.

        Returns:
            self.

        Raises:
            ValueError: no demonstration, or one is malformed (the message names it);
                the learner is unchanged.
        """
        demos = self._check_paths(demonstrations)
        if not demos:
            raise ValueError("learn needs at least one demonstration (to forget everything, make a new learner)")
        times = self._check_times(times, demos)
        orientations = check_orientations(orientations, demos)
        self._commit_experience(Experience(list(demos), [False] * len(demos), list(times), orientations),
                                self._map.obstacles)
        return self

    def add_path(self, path, auto_learned: bool = False, times=None, orientations=None) -> None:
        """Add one path to the experience, updating the map incrementally.

        Args:
            path: (n, d) world points, n >= 2, moving.
            auto_learned: mark the path as learned by the planner, not taught.
            times: optional (n,) sample times in seconds.
            orientations: optional (n, 4) tool orientations (unit quaternions w, x, y, z).

        Raises:
            ValueError: a malformed path, times or orientations; the learner is unchanged.
        """
        (path,) = self._check_paths([path], "path")
        (times,) = self._check_times(None if times is None else [times], [path])
        (orientations,) = check_orientations(None if orientations is None else [orientations], [path])
        auto_learned = _flag(auto_learned, "auto_learned")
        update = self._map.path_update(self.grid.segment_cells(path))
        # commit: nothing below can fail
        self.experience.paths.append(path)
        self.experience.auto_learned.append(auto_learned)
        self.experience.times.append(times)
        self.experience.orientations.append(orientations)
        self._map.apply(update)
        if update is not None or self.anisotropy > 1.0:
            # F changed, or the new path's directions enter the metric where the tube did not grow
            self._clear_caches()

    def add_obstacles(self, mask) -> None:
        """Add obstacles after teaching (Eq. 7): later plans avoid them.

        Args:
            mask: bool array of ``grid.shape``, True on the new obstacle cells.

        Only the cells within ``obstacle_aoi`` of the new obstacle cells are recomputed (the
        map equals the one of learning with all the obstacles at once, bit for bit).

        Raises:
            ValueError: the mask has another shape or non-boolean values; nothing changes.
        """
        mask = self._check_mask(mask, "obstacle mask")
        update = self._map.obstacle_update(mask)
        if update is not None:
            self._map.apply(update)
            self._clear_caches()

    # -- planning -------------------------------------------------------------------------
    def plan(self, start, goal=None, auto_learn: bool | None = None) -> PlanResult:
        """Plan a path from ``start`` to ``goal`` by descent on the arrival time.

        The path is a function of the experience, the obstacles and the query alone:
        what was planned before does not change it.

        Args:
            start: (d,) world point.
            goal: (d,) world point; default :attr:`default_goal`.
            auto_learn: override :attr:`auto_learning` for this call.

        Returns:
            a :class:`PlanResult`.

        Raises:
            ValueError: a point is not finite, outside the grid, or inside an obstacle.
            NoPathError: the goal cannot be reached from the start.
        """
        learn = self.auto_learning if auto_learn is None else _flag(auto_learn, "auto_learn")
        start = self._check_free_point(start, "start")
        goal = self.default_goal if goal is None else goal
        goal = self._check_free_point(goal, "goal")
        if self.direction_aware_scheme() == "semi-lagrangian":
            path, arrival = self._plan_geodesic(start, goal)
        else:
            path, arrival = self._plan_bounded(start, goal)
        kappa = self.kappa(path)
        # a path that does not move (start on the goal) has nothing to teach
        added = learn and kappa < self.kappa_threshold and bool(np.any(path != path[0]))
        if added:
            # where the experience carries orientations, the learned path carries the ones it gives
            orientations = self.orientations_along(path) if self.carries_orientations else None
            self.add_path(path, auto_learned=True, orientations=orientations)
        return PlanResult(
            path=path,
            kappa=kappa,
            auto_learned=added,
            start=start,
            goal=goal,
            arrival_time=arrival,
            length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
        )

    def direction_aware_scheme(self) -> str | None:
        """Which solver plans: None for isotropic FML (``anisotropy`` 1); for direction-aware
        FML ``"selling"`` in 3-D with ``aoi >= 2``, ``"semi-lagrangian"`` otherwise (see
        the module docstring for why)."""
        if self.anisotropy <= 1.0:
            return None
        return "selling" if self.grid.ndim == 3 and self.aoi >= 2.0 else "semi-lagrangian"

    def _plan_bounded(self, start: np.ndarray, goal: np.ndarray):
        planner = self._planner(goal)
        try:
            plan = planner.plan(self.grid.to_index(start)[0])
        except NoPath:
            raise self._unreachable(start, goal) from None
        path = self.grid.to_world(plan.path)
        path[0], path[-1] = start, goal
        return path, plan.arrival_time

    def _planner(self, goal: np.ndarray) -> BoundedPlanner:
        """The planner of a goal, on the map's planning structures (both cached; one goal at a time)."""
        key = tuple(np.asarray(goal, dtype=float).tolist())
        planner = self._planners.get(key)
        if planner is None:
            if self._space is None:
                self._space = self._planning_map()
            planner = BoundedPlanner(self._space, self.grid.to_index(goal)[0], budget=self._config.exact_budget,
                                     step=self.step, region_budget=self._config.region_budget)
            self._planners = {key: planner}  # one goal at a time keeps memory bounded
        return planner

    def _planning_map(self) -> PlanningMap:
        """The fine and coarse cell maps of F; direction-aware tube cells carry their dual metric."""
        from fml_drake import anisotropic
        from fml_drake.eikonal import direction_metric_dual

        coarsening = self._config.coarsening
        if self.direction_aware_scheme() != "selling" or not len(self.experience):
            return PlanningMap(self._map.speed, self.grid.resolution, coarsening=coarsening,
                               experience=self._map.tube)
        cells = np.flatnonzero((self._map.tube & (self._map.speed > 0)).reshape(-1))
        index = np.stack(np.unravel_index(cells, self.grid.shape), axis=1)
        tangents = anisotropic.tangents_at(self.grid, self.experience.paths, index, k=self.tangent_neighbours)
        dual = direction_metric_dual(self._map.speed.reshape(-1)[cells], tangents, self.anisotropy)
        return PlanningMap(self._map.speed, self.grid.resolution, aniso_cells=cells, aniso_dual=dual,
                           coarsening=coarsening, experience=self._map.tube)

    def _plan_geodesic(self, start: np.ndarray, goal: np.ndarray):
        time, tracer = self._geodesic_solution(goal)
        arrival = float(interpolate(np.where(np.isfinite(time), time, 1e300), self.grid.to_index(start))[0])
        if not np.isfinite(time[tuple(self.grid.cell_of(start)[0])]):
            raise self._unreachable(start, goal)
        path = tracer.path(start, step=self.step * self.grid.resolution)
        path[0] = start
        return path, arrival

    def _geodesic_solution(self, goal: np.ndarray):
        """T under the direction-aware metric and its geodesic tracer, cached per goal."""
        from fml_drake import anisotropic

        key = tuple(np.asarray(goal, dtype=float).tolist())
        cached = self._geodesics.get(key)
        if cached is not None:
            return cached
        metric = self._direction_metric()
        blocked = self._map.speed <= 0
        radius = self.stencil_radius
        time = anisotropic.riemannian_travel_time(metric, self.grid, goal, blocked=blocked, stencil_radius=radius)
        tracer = anisotropic.GeodesicTracer(time, metric, self.grid, goal, stencil_radius=radius, blocked=blocked)
        self._geodesics = {key: (time, tracer)}
        return time, tracer

    def _direction_metric(self) -> np.ndarray:
        from fml_drake import anisotropic

        if self._metric is None:
            if len(self.experience):
                tangents = anisotropic.tangent_field(self.grid, self.experience.paths, self._map.tube,
                                                     k=self.tangent_neighbours)
            else:
                tangents = np.zeros(self.grid.shape + (self.grid.ndim,))
            self._metric = anisotropic.riemannian_metric(self._map.speed, tangents, self.anisotropy, self._map.tube)
        return self._metric

    @staticmethod
    def _unreachable(start, goal) -> NoPathError:
        return NoPathError(
            f"the goal {np.asarray(goal).tolist()} cannot be reached from the start {np.asarray(start).tolist()}: "
            "obstacles enclose one of them"
        )

    def kappa(self, path) -> float:
        """κ of a path: the mean of F at its points (Eq. 6), F interpolated multilinearly.

        Raises:
            ValueError: the path is empty, not finite, or leaves the grid.
        """
        path = self._check_path_points(path, "path")
        return float(np.mean(interpolate(self._map.speed, self.grid.to_index(path))))

    def arrival_time_field(self, goal=None) -> np.ndarray:
        """T over the whole grid for a goal (default :attr:`default_goal`); inf where unreachable."""
        goal = self._check_free_point(self.default_goal if goal is None else goal, "goal")
        if self.direction_aware_scheme() == "semi-lagrangian":
            return self._geodesic_solution(goal)[0].copy()
        return self._planner(goal).arrival_time()

    def trajectory(self, path, max_speed: float, follow: str = "velocity_map") -> np.ndarray:
        """Times along a path, turning it into a trajectory.

        Args:
            path: (m, d) world points (e.g. ``PlanResult.path``), m >= 1.
            max_speed: world units per second at F = 1 (``velocity_map``), or a cap on the
                demonstrations' speed (``demonstrations``).
            follow: ``"velocity_map"`` — speed ``max_speed * F`` at each point;
                ``"demonstrations"`` — the speed of the nearest demonstration sample
                (needs demonstrations learned with ``times``), capped at ``max_speed``.

        Returns:
            (m,) times in seconds from 0.
        """
        path = self._check_path_points(path, "path")
        max_speed = _positive(max_speed, "max_speed")
        if follow == "velocity_map":
            speeds = max_speed * np.maximum(interpolate(self._map.speed, self.grid.to_index(path)), 1e-6)
        elif follow == "demonstrations":
            speeds = np.minimum(self._demonstration_speed(path), max_speed)
        else:
            raise ValueError(f"follow must be 'velocity_map' or 'demonstrations', got {follow!r}")
        return time_parametrize(path, speeds)

    # -- orientation (an extension of the paper: see fml_drake.orientation) -----------------
    @property
    def carries_orientations(self) -> bool:
        """Whether any learned path carries tool orientations."""
        return any(q is not None for q in self.experience.orientations)

    @property
    def default_goal_orientation(self) -> np.ndarray:
        """(4,) the mean orientation (quaternion w, x, y, z) of the demonstrations' last samples."""
        ends = self._demonstration_end_orientations()
        if not ends:
            raise ValueError("no demonstration carries orientations, so there is no default goal orientation")
        return mean_orientation(ends)

    def _demonstration_end_orientations(self) -> list:
        return [q[-1] for q, auto in zip(self.experience.orientations, self.experience.auto_learned)
                if q is not None and not auto]

    def orientation_at(self, points, *, neighbours: int | None = None, radius_cells: float | None = None) -> np.ndarray:
        """(n, 4) the experience's orientation at each point (n, d): the weighted mean of the
        ``neighbours`` nearest samples (default :attr:`tangent_neighbours`) within ``radius_cells``
        (default ``aoi + 1``), or the nearest sample's where none is that close
        (:func:`fml_drake.orientation.experienced_orientations`)."""
        points = self._check_path_points(points, "points")
        samples, quaternions = sample_set(self.experience.paths, self.experience.orientations)
        return experienced_orientations(points, samples, quaternions, radius=self._cells(radius_cells),
                                        neighbours=self.tangent_neighbours if neighbours is None else neighbours)[0]

    def _cells(self, cells: float | None) -> float:
        """World length of ``cells`` cells (default ``aoi + 1``, a tube's reach)."""
        return (self.aoi + 1.0 if cells is None else cells) * self.grid.resolution

    def orientations_along(self, path, start=None, goal=None, *, neighbours: int | None = None,
                           radius_cells: float | None = None, smoothing_cells: float = 1.0,
                           blend_cells: float | None = None) -> np.ndarray:
        """The tool orientation at each point of a path, from the learned orientations near it.

        The experience samples carrying orientations within ``radius_cells`` of a point are
        averaged on SO(3) (weighted by distance, at most ``neighbours`` of them); points outside
        all experience are interpolated (slerp) along the path; the result is smoothed along
        the path and turned to ``start`` / ``goal`` over the first / last ``blend_cells``
        (:func:`fml_drake.orientation.orientations_along`).

        Args:
            path: (m, d) world points (e.g. ``PlanResult.path``), m >= 1.
            start: (4,) orientation at the first point (None: the experience's there).
            goal: (4,) orientation at the last point (None: :attr:`default_goal_orientation`, or
                the experience's there if no demonstration carries orientations).
            neighbours: most samples averaged per point (default :attr:`tangent_neighbours`, the
                samples the direction-aware metric averages too).
            radius_cells: experience radius in cells (default ``aoi + 1``, the tube's reach).
            smoothing_cells: standard deviation of the smoothing along the path, cells.
            blend_cells: arc length of the blends to ``start`` and ``goal``, cells (default ``aoi + 1``).

        Returns:
            (m, 4) unit quaternions (w, x, y, z), consistent in sign.

        Raises:
            ValueError: no learned path carries orientations, or a malformed input.
        """
        path = self._check_path_points(path, "path")
        samples, quaternions = sample_set(self.experience.paths, self.experience.orientations)
        if goal is None and self._demonstration_end_orientations():
            goal = self.default_goal_orientation
        neighbours = self.tangent_neighbours if neighbours is None else neighbours
        return orientations_along(path, samples, quaternions, radius=self._cells(radius_cells), neighbours=neighbours,
                                  smoothing=self._cells(smoothing_cells), blend=self._cells(blend_cells), start=start,
                                  goal=goal)

    # -- persistence ------------------------------------------------------------------------
    def save(self, file) -> None:
        """Save the experience, configuration, grid and obstacles to ``file`` (``.npz``).

        The file is written next to its destination and moved into place in one step,
        so an interrupted save leaves any previous file intact; temporary files left by
        earlier interrupted saves in that directory are removed, and the directory is
        flushed after the rename.

        Format (numpy ``.npz``), version 2: ``format`` = "fml_drake.experience",
        ``version`` = 2, ``params`` (JSON: ``{"grid": {lower, upper, resolution},
        "config": every field of FmlConfig}``), ``auto_learned`` (bool, one per path),
        ``path_<i>`` ((n_i, d) float, world units), ``times_<i>`` ((n_i,) seconds, only
        where known), ``teaching_obstacles`` and ``obstacles`` (bool, grid shape).
        Version 1 (read too) kept the configuration's fields flat beside ``grid``.
        Version 3 is version 2 with ``orientations_<i>`` ((n_i, 4) unit quaternions w, x, y, z,
        only where recorded); a learner without orientations still writes version 2.

        Raises:
            TypeError: ``file`` is not a path.
            FileNotFoundError: its directory does not exist.
        """
        file = _path(file)
        params = {
            "grid": {"lower": self.grid.lower.tolist(), "upper": self.grid.upper.tolist(),
                     "resolution": self.grid.resolution},
            "config": self._config.to_dict(),
        }
        arrays = {
            "format": np.array(FILE_FORMAT),
            "version": np.array(ORIENTATIONS_FILE_VERSION if self.carries_orientations else FILE_VERSION),
            "params": np.array(json.dumps(params)),
            "auto_learned": np.array(self.experience.auto_learned, dtype=bool),
            "teaching_obstacles": self._teaching_obstacles,
            "obstacles": self._map.obstacles,
        }
        for i, (path, times) in enumerate(zip(self.experience.paths, self.experience.times)):
            arrays[f"path_{i}"] = path
            if times is not None:
                arrays[f"times_{i}"] = times
        for i, orientations in enumerate(self.experience.orientations):
            if orientations is not None:
                arrays[f"orientations_{i}"] = orientations
        write_atomically(file, lambda stream: np.savez_compressed(stream, **arrays))

    @classmethod
    def load(cls, file) -> "FastMarchingLearner":
        """Load a learner saved by :meth:`save` (format version 1, 2 or 3).

        The loaded learner has the same configuration, experience, obstacles and map,
        so it plans the same paths bit for bit.

        Raises:
            FileNotFoundError, PermissionError: the file cannot be opened.
            ValueError: anything else — the file is damaged, truncated, not an fml_drake
                experience file, of an unknown version, or holds an invalid experience;
                the message names the file and the problem.
        """
        file = _path(file)
        with ArchiveReader(file, "fml_drake experience file") as archive:
            remove_stale_temporaries_beside(file)  # what a killed save left: the file itself is whole
            if not archive.has("format") or archive.text("format") != FILE_FORMAT:
                raise archive.error(f"is not an fml_drake experience file (no '{FILE_FORMAT}' header)")
            version = archive.integer("version")
            if version not in READABLE_VERSIONS:
                raise archive.error(f"has format version {version}; this build reads versions "
                                    f"{', '.join(map(str, READABLE_VERSIONS))}")
            try:
                params = json.loads(archive.text("params"))
                grid, config = _parse_params(params, version)
            except ValueError as error:
                if str(error).startswith(file):
                    raise
                raise archive.error(f"holds invalid parameters ({error})") from error
            except (TypeError, KeyError, AttributeError) as error:
                raise archive.error(f"holds invalid parameters ({type(error).__name__}: {error})") from error
            flags = archive.array("auto_learned", MAX_PATHS, "b")
            if flags.ndim != 1:
                raise archive.error(f"entry 'auto_learned' must be one flag per path, got shape {flags.shape}")
            points = MAX_PATH_POINTS * grid.ndim
            paths = [archive.array(f"path_{i}", points, "fiu") for i in range(len(flags))]
            times = [archive.array(f"times_{i}", MAX_PATH_POINTS, "fiu") if archive.has(f"times_{i}") else None
                     for i in range(len(flags))]
            orientations = [archive.array(f"orientations_{i}", 4 * MAX_PATH_POINTS, "fiu")
                            if archive.has(f"orientations_{i}") else None for i in range(len(flags))]
            teaching = archive.array("teaching_obstacles", grid.size, "b")
            obstacles = archive.array("obstacles", grid.size, "b")
            try:
                learner = cls(grid, config, obstacles=teaching)
                paths = learner._check_paths(paths, "path")
                times = learner._check_times(times, paths)
                orientations = check_orientations(orientations, paths)
                obstacles = learner._check_mask(obstacles, "obstacles")
                learner._commit_experience(Experience(paths, flags.tolist(), times, orientations), obstacles)
            except (ValueError, TypeError) as error:
                raise archive.error(f"holds an invalid experience ({error})") from error
        return learner

    # -- internals ---------------------------------------------------------------------------
    def _commit_experience(self, experience: Experience, obstacles: np.ndarray) -> None:
        """Replace experience and obstacles, the maps recomputed from scratch (all or nothing)."""
        painted = np.zeros(self.grid.shape, dtype=bool)
        for path in experience.paths:
            self.grid.rasterize(path, out=painted)
        new_map = self._map.relearned(painted, np.asarray(obstacles, dtype=bool))
        self.experience = experience
        self._map = new_map
        self._clear_caches()

    def _clear_caches(self) -> None:
        """Forget what was derived from F, the tube and the paths (planners, metric, waves)."""
        self._space = None  # the PlanningMap of F
        self._planners: dict = {}  # goal -> BoundedPlanner
        self._geodesics: dict = {}  # goal -> (T, GeodesicTracer), semi-Lagrangian scheme
        self._metric = None  # the dense direction-aware metric

    def __getstate__(self) -> dict:
        # copies and pickles carry the learned state, not the caches derived from it
        state = dict(self.__dict__)
        state.update(_space=None, _planners={}, _geodesics={}, _metric=None)
        return state

    def _demonstration_speed(self, path: np.ndarray) -> np.ndarray:
        from scipy.spatial import cKDTree

        samples, speeds = [], []
        for demo, times in zip(self.experience.paths, self.experience.times):
            if times is None:
                continue
            step = np.linalg.norm(np.diff(demo, axis=0), axis=1)
            dt = np.diff(times)
            segment = np.divide(step, dt, out=np.zeros_like(step), where=dt > 0)
            speed = np.concatenate([segment[:1], 0.5 * (segment[1:] + segment[:-1]), segment[-1:]])
            samples.append(demo)
            speeds.append(speed)
        if not samples:
            raise ValueError("no learned path has sample times: learn(..., times=) to follow the demonstrations' speed")
        samples = np.concatenate(samples)
        speeds = np.concatenate(speeds)
        moving = speeds > 0
        if not moving.any():
            raise ValueError("the demonstrations never move, so their speed cannot be followed")
        _, nearest = cKDTree(samples[moving]).query(path)
        return speeds[moving][nearest]

    # -- validation ----------------------------------------------------------------------------
    def _check_mask(self, mask, name: str) -> np.ndarray:
        if isinstance(mask, (str, bytes)) or mask is None:
            raise TypeError(f"{name} must be a bool array of the grid's shape {self.grid.shape}, "
                            f"got {type(mask).__name__}")
        mask = self.grid.check_shape(mask, name)
        if mask.dtype != bool:
            if mask.dtype.kind not in "biuf":
                raise ValueError(f"{name} must be boolean (or 0/1), got dtype {mask.dtype}")
            if not np.all(np.isin(mask, (0, 1))):
                raise ValueError(f"{name} must be boolean (or 0/1), got values outside {{0, 1}}")
            mask = mask.astype(bool)
        return mask

    def _check_path_points(self, path, name: str) -> np.ndarray:
        points = as_points(path, self.grid.ndim, name)
        if len(points) == 0:
            raise ValueError(f"{name} is empty")
        return self.grid.check_inside(points, name)

    def _check_paths(self, paths, kind: str = "demonstration") -> list:
        if isinstance(paths, np.ndarray) and paths.ndim == 2:
            raise ValueError("demonstrations must be a list of (n, d) arrays; wrap a single one in a list")
        if isinstance(paths, (str, bytes)) or not hasattr(paths, "__iter__"):
            raise TypeError(f"{kind}s must be a sequence of (n, {self.grid.ndim}) arrays, "
                            f"got {type(paths).__name__}")
        checked = []
        for i, path in enumerate(paths):
            name = f"{kind} {i}"
            array = as_points(path, self.grid.ndim, name, allow_empty=True)
            if array.size == 0:
                raise ValueError(f"{name} is empty")
            if len(array) < 2:
                raise ValueError(f"{name} has a single point; a path needs at least two")
            if np.all(array == array[0]):
                raise ValueError(f"{name} does not move: all its {len(array)} points are {array[0].tolist()}")
            checked.append(self.grid.check_inside(array, name).copy())
        return checked

    def _check_times(self, times, paths) -> list:
        if times is None:
            return [None] * len(paths)
        if isinstance(times, (str, bytes)) or not hasattr(times, "__len__"):
            raise TypeError(f"times must be a sequence of (n_i,) arrays, got {type(times).__name__}")
        if len(times) != len(paths):
            raise ValueError(f"times has {len(times)} entries for {len(paths)} demonstrations")
        checked = []
        for i, (t, path) in enumerate(zip(times, paths)):
            if t is None:
                checked.append(None)
                continue
            try:
                if isinstance(t, (str, bytes)) or np.iscomplexobj(t):
                    raise TypeError(f"got {type(t).__name__}")
                t = np.asarray(t, dtype=float).reshape(-1)
            except (TypeError, ValueError) as error:
                raise ValueError(f"times {i} must be an array of numbers ({error})") from None
            if t.shape != (len(path),):
                raise ValueError(f"times {i} has {t.size} values for {len(path)} points")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
                raise ValueError(f"times {i} must be finite and non-decreasing")
            checked.append(t.copy())
        return checked

    def _check_free_point(self, point, name: str) -> np.ndarray:
        try:
            if isinstance(point, (str, bytes)) or np.iscomplexobj(point):
                raise TypeError(f"got {type(point).__name__}")
            point = np.asarray(point, dtype=float)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{name} must be a point of {self.grid.ndim} real numbers ({error})") from None
        if point.shape != (self.grid.ndim,):
            raise ValueError(f"{name} must have shape ({self.grid.ndim},), got {point.shape}")
        point = self.grid.check_inside(point, name)[0]
        cell = tuple(int(c) for c in self.grid.cell_of(point)[0])
        if self._map.speed[cell] <= 0:
            raise ValueError(f"{name} {point.tolist()} lies inside an obstacle (cell {list(cell)})")
        return point


def _parse_params(params, version: int) -> tuple[Grid, FmlConfig]:
    if not isinstance(params, dict) or not isinstance(params.get("grid"), dict):
        raise ValueError("the parameters must be a JSON object with a 'grid' entry")
    grid_values = params["grid"]
    unknown = sorted(set(grid_values) - {"lower", "upper", "resolution"})
    if unknown:
        raise ValueError(f"unknown grid entries {unknown}")
    grid = Grid(**grid_values)
    if version == 1:
        values = {key: value for key, value in params.items() if key != "grid"}
    else:
        values = params.get("config")
    return grid, FmlConfig.from_dict(values)


def _path(file) -> str:
    try:
        return os.fsdecode(os.fspath(file))
    except TypeError:
        raise TypeError(f"file must be a path (str, bytes or os.PathLike), got {type(file).__name__}") from None


def _flag(value, name: str) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)) and int(value) in (0, 1):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")


def _positive(value, name: str) -> float:
    if isinstance(value, (bool, str, bytes)) or not np.isscalar(value) and not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a positive number, got {type(value).__name__} {value!r}")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive number, got {type(value).__name__} {value!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return value
