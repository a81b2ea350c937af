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
isotropic learner; ``a = 1`` is the paper's method. Two planners of
:mod:`fml_drake.planners` serve it, chosen by the configuration's ``planner`` (``"auto"``:
:meth:`fml_drake.config.FmlConfig.planner_for`):

- ``"bounded"`` — in 3-D with tubes at least two cells in radius (``aoi >= 2``): the
  causal Selling scheme of :mod:`fml_drake.eikonal` on the tube's cells only (the rest
  of the grid is isotropic, so no dense tensor field), planned by the same bounded
  planner as isotropic FML;
- ``"semi-lagrangian"`` — in 2-D, or with thinner tubes: the semi-Lagrangian solver and
  geodesic tracer of :mod:`fml_drake.anisotropic` over the whole grid. In one-cell tubes
  (LASA's) a Selling stencil's offsets, up to about ``a`` cells long, leave the curved
  tube and its traced paths cycle (SEA 400-1000 mm² against 114 on five LASA shapes).

Planning is a query: :meth:`FastMarchingLearner.plan` returns a :class:`PlanResult` and
changes nothing; auto-learning (Eq. 6) is the caller's explicit step,
:meth:`FastMarchingLearner.auto_learn`. One learner serves several threads: plans and
updates take its lock one at a time, so planning from two threads gives what planning one
after the other gives, and the map after concurrent updates is the map of a relearn.

The maps live in a :class:`fml_drake.speed_map.SpeedMap`: every distance transform runs
over the box where it can matter only, adding one path (auto-learning) recomputes the
tube and ``D`` only in the box the new tube can influence, adding obstacles recomputes
Eq. 7 only within ``obstacle_aoi`` of the new cells, and either gives the same map, bit
for bit, as learning everything again.

The parameters live in one :class:`fml_drake.config.FmlConfig`, shared by the
constructor, :meth:`FastMarchingLearner.save` and :meth:`FastMarchingLearner.load` (the file
format: :mod:`fml_drake.persistence`). A call that raises changes nothing: every update is
computed first and committed last.
"""

from __future__ import annotations

import copy as copy_module
import dataclasses
import threading
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from fml_drake import persistence
from fml_drake._deprecation import warn_deprecated
from fml_drake.config import PLANNING_OPTIONS, FmlConfig, option_names
from fml_drake.grid import Grid, as_points
from fml_drake.orientation import (check_orientations, experienced_orientations, mean_orientation, orientations_along,
                                   sample_set)
from fml_drake.paths import interpolate, time_parametrize
from fml_drake.planners import Planner, make_planner
from fml_drake.speed_map import SpeedMap

# the file format's names, where 0.2.0 had them
from fml_drake.persistence import FILE_FORMAT, FILE_VERSION, ORIENTATIONS_FILE_VERSION  # noqa: F401,E402
from fml_drake.persistence import MAX_PATH_POINTS, MAX_PATHS, READABLE_VERSIONS  # noqa: F401,E402

_CONFIG_FIELDS = ("sat", "aoi", "step", "depth_scale", "anisotropy", "tangent_neighbours", "stencil_radius")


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


@dataclass(frozen=True)
class PlanResult:
    """The outcome of :meth:`FastMarchingLearner.plan`.

    Attributes:
        path: (m, d) world points from the start to the goal.
        kappa: mean speed F along the path on the map it was planned on (Eq. 6).
        auto_learned: whether the path was added to the experience: False from
            :meth:`~FastMarchingLearner.plan`; the result :meth:`~FastMarchingLearner.auto_learn`
            returns says what it did.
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

    The parameters are read from :attr:`config` (``learner.config.sat``, ...);
    ``auto_learning`` and ``kappa_threshold`` may be set, since they only change what
    :meth:`auto_learn` does with a result. Plans and updates from several threads take the
    learner's lock one at a time.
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
        self._map = SpeedMap(grid.shape, sat=config.sat, aoi=config.aoi, depth_scale=config.depth_scale,
                             obstacle_aoi=config.effective_obstacle_aoi, obstacles=teaching.copy())
        self._lock = threading.RLock()
        self._planner = None

    # -- parameters ---------------------------------------------------------------------
    @property
    def config(self) -> FmlConfig:
        """The parameters (frozen)."""
        return self._config

    @property
    def kappa_threshold(self) -> float:
        """A result with κ below it is auto-learned by :meth:`auto_learn`."""
        return self._config.kappa_threshold

    @kappa_threshold.setter
    def kappa_threshold(self, value) -> None:
        self._config = self._config.replace(kappa_threshold=value)

    @property
    def auto_learning(self) -> bool:
        """Whether :meth:`auto_learn` learns (its κ rule applies) or leaves the experience as it is."""
        return self._config.auto_learning

    @auto_learning.setter
    def auto_learning(self, value) -> None:
        self._config = self._config.replace(auto_learning=value)

    def set_planning(self, **options) -> None:
        """Replace parameters of how plans are made on the map: ``exact_budget``,
        ``region_budget``, ``coarsening``, ``step`` or ``planner`` (the fields of
        :class:`~fml_drake.FmlConfig`, checked as it checks them). The experience and the maps
        stay; the planner and its kept waves are dropped, and the next plan makes them anew.

        ``set_planning(region_budget=0)`` turns the experience region off, so every start far
        from the goal is served by its corridor (:mod:`fml_drake.planning`): the region's wave
        pays for itself over many starts on one map, the corridor costs each start less, which
        suits a map that changes between plans (moving obstacles).
        ``set_planning(**fml_drake.planners.replanning_options(learner.grid.shape))`` is the
        station's setting for such maps: the region off, finer coarse blocks and a smaller
        exact budget.

        Raises:
            TypeError: an option that is not one of these, or a value of the wrong kind.
            ValueError: a value out of its range; nothing changes.
        """
        unknown = sorted(set(options) - set(PLANNING_OPTIONS))
        if unknown:
            raise TypeError(f"set_planning takes {', '.join(PLANNING_OPTIONS)}; got {', '.join(unknown)} "
                            f"(the other parameters shape the map: make a new learner)")
        with self._lock:
            config = self._config.replace(**options).check_for(self.grid.ndim)
            self._config, self._planner = config, None

    def __getattr__(self, name: str):
        # 0.2.0 read the parameters as attributes of the learner, and chose the solver by
        # direction_aware_scheme(); both moved to the configuration (removed in 0.4.0)
        if name in _CONFIG_FIELDS or name == "obstacle_aoi":
            new = "effective_obstacle_aoi" if name == "obstacle_aoi" else name
            if "_config" not in self.__dict__:  # an object being unpickled or copied
                raise AttributeError(name)
            warn_deprecated(f"FastMarchingLearner.{name}", f"FastMarchingLearner.config.{new}", since="0.3.0",
                            removed_in="0.4.0")
            return getattr(self.__dict__["_config"], new)
        if name == "direction_aware_scheme":
            warn_deprecated("FastMarchingLearner.direction_aware_scheme()",
                            "FastMarchingLearner.config.planner_for(grid.ndim) (the planner's name)",
                            since="0.3.0", removed_in="0.4.0")
            return self._direction_aware_scheme
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _direction_aware_scheme(self) -> str | None:
        if self._config.anisotropy <= 1.0:
            return None
        return "selling" if self._config.planner_for(self.grid.ndim) == "bounded" else "semi-lagrangian"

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
        at 150³ that is 245 MB; the ``"bounded"`` planner plans without it).
        """
        with self._lock:
            metric = self._current_planner().dense_metric()
        if metric is None:
            return None
        view = metric.view()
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
        with self._lock:
            self._commit_experience(Experience(list(demos), [False] * len(demos), list(times), orientations),
                                    self._map.static_obstacles, self._map.dynamic)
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
        with self._lock:
            update = self._map.path_update(self.grid.segment_cells(path))
            # commit: nothing below can fail
            self.experience.paths.append(path)
            self.experience.auto_learned.append(auto_learned)
            self.experience.times.append(times)
            self.experience.orientations.append(orientations)
            self._map.apply(update)
            if update is not None or self._config.anisotropy > 1.0:
                # F changed, or the new path's directions enter the metric where the tube did not grow
                self._planner = None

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
        with self._lock:
            update = self._map.obstacle_update(mask)
            if update is not None:
                self._map.apply(update)
                self._planner = None

    def derived(self, *, obstacles=None, **planning) -> "FastMarchingLearner":
        """A copy of this learner, with ``obstacles`` added (:meth:`add_obstacles`) and the
        planning options ``planning`` set (:meth:`set_planning`); this learner is unchanged.

        The copy plans as a copy made by ``copy.deepcopy`` and changed so would, bit for bit,
        but its planner starts from this learner's planning map (made now if it is not made
        yet): the cells, stencil rows and coarse blocks the obstacles did not change are taken
        from it, and the experience's directions are not worked out again. A station makes one
        such copy per set of obstacles.

        Args:
            obstacles: optional bool array of ``grid.shape``, True on the obstacle cells to add.
            planning: as :meth:`set_planning` takes them.

        Raises:
            TypeError, ValueError: as :meth:`add_obstacles` and :meth:`set_planning` raise them;
                this learner is unchanged either way.
        """
        mask = None if obstacles is None else self._check_mask(obstacles, "obstacle mask")
        with self._lock:
            copy = copy_module.deepcopy(self)
            if planning:
                copy.set_planning(**planning)
            if mask is not None:
                copy.add_obstacles(mask)
            # the map lent to the copy's planner reads this learner's F: its next change copies F first
            self._map.detach("speed")
            copy._planner = self._current_planner().seeded(copy._config, copy._map.speed)
        return copy

    @property
    def dynamic_obstacles(self) -> np.ndarray:
        """The obstacle cells set after teaching by :meth:`set_dynamic_obstacles` (bool,
        ``grid.shape``, read-only view; all False until it is called)."""
        return self._map.view("dynamic")

    def set_dynamic_obstacles(self, mask) -> None:
        """State the obstacles that may move (Eq. 7): ``mask`` replaces the previous dynamic set.

        A block added, moved or removed is one call with the cells it covers now (an all-False
        mask removes every dynamic obstacle). The taught experience, the obstacles known at
        teaching time and those of :meth:`add_obstacles` stay. F is recomputed only within
        ``obstacle_aoi`` of the old and the new dynamic cells; the map equals the one of
        learning with all these obstacles at once, bit for bit. The next plan to a goal
        planned for before repairs that goal's kept waves where the change reaches instead of
        marching them again (:mod:`fml_drake.repair`), and gives the path a new learner with
        the same experience and obstacles gives, bit for bit.

        Args:
            mask: bool (or 0/1) array of ``grid.shape``, True on the dynamic obstacle cells now.

        Raises:
            TypeError: ``mask`` is not an array.
            ValueError: it has another shape, values other than 0/1, or covers the default
                goal or the goal last planned for; nothing changes.
        """
        mask = self._check_mask(mask, "dynamic obstacle mask")
        with self._lock:
            for name, goal in self._kept_goals():
                cell = tuple(int(c) for c in self.grid.cell_of(goal)[0])
                if mask[cell]:
                    raise ValueError(f"the dynamic obstacle mask covers the {name} {np.asarray(goal).tolist()} "
                                     f"(cell {list(cell)}); a goal must stay free")
            update = self._map.dynamic_update(mask)
            if update is None:
                return
            planner = self._planner
            if planner is not None:
                self._map.detach("speed")  # the planner repairs from the F it was made on
            self._map.apply(update)
            self._planner = None if planner is None else planner.repaired(self._map.speed)

    def _kept_goals(self) -> list:
        """(name, goal) pairs a dynamic obstacle must leave free: the default goal and the goals planned for."""
        goals = [("default goal", self.default_goal)] if self.experience.demonstrations else []
        if self._planner is not None:
            goals += [("goal planned for", np.asarray(g)) for g in self._planner.goals()]
        return goals

    # -- planning -------------------------------------------------------------------------
    def plan(self, start, goal=None, auto_learn=None) -> PlanResult:
        """Plan a path from ``start`` to ``goal`` by descent on the arrival time.

        A query: the learner is not changed (auto-learning is :meth:`auto_learn`). The path
        is a function of the experience, the obstacles and the query alone: what was planned
        before does not change it.

        Args:
            start: (d,) world point.
            goal: (d,) world point; default :attr:`default_goal`.
            auto_learn: deprecated (0.2.0 auto-learned inside ``plan``): True passes the result
                to :meth:`auto_learn` and returns what it returns.

        Returns:
            a :class:`PlanResult` (``auto_learned`` False).

        Raises:
            ValueError: a point is not finite, outside the grid, or inside an obstacle.
            NoPathError: the goal cannot be reached from the start.
        """
        if auto_learn is not None:
            learn = _flag(auto_learn, "auto_learn")
            warn_deprecated("FastMarchingLearner.plan(..., auto_learn=)", "learner.auto_learn(learner.plan(...))",
                            since="0.3.0", removed_in="0.4.0")
            if learn:
                with self._lock:
                    return self.auto_learn(self.plan(start, goal))
        with self._lock:
            start = self._check_free_point(start, "start")
            goal = self._check_free_point(self.default_goal if goal is None else goal, "goal")
            path, arrival = self._current_planner().plan(start, goal)
            return PlanResult(path=path, kappa=self.kappa(path), auto_learned=False, start=start, goal=goal,
                              arrival_time=arrival,
                              length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))))

    def auto_learn(self, result: PlanResult, orientations="learned") -> PlanResult:
        """Auto-learning (Eq. 6): add a planned path to the experience when the map does not know it.

        The rule, with :attr:`auto_learning` on: the path joins the experience when its κ on
        the map as it is now is below :attr:`kappa_threshold` (on the map the result was planned
        on that is ``result.kappa``; a path learned since, by another thread, may have raised
        it) and the path moves.

        Args:
            result: a :class:`PlanResult` of this learner's :meth:`plan` (or of a copy of it).
            orientations: the tool orientations the path is learned with: ``"learned"`` (the
                default) the ones :meth:`orientations_along` gives where the experience carries
                orientations (none where it does not); None none; or (m, 4) unit quaternions
                (w, x, y, z), one per point of the path (e.g. what the arm was commanded).

        Returns:
            ``result`` with ``auto_learned`` saying whether the path was added.

        Raises:
            TypeError: ``result`` is not a PlanResult.
            ValueError: its path leaves the grid.
        """
        if not isinstance(result, PlanResult):
            raise TypeError(f"auto_learn takes the PlanResult of plan(), got {type(result).__name__}")
        learned = isinstance(orientations, str)
        if learned and orientations != "learned":  # refused whether or not the rule takes the path
            raise ValueError(f"orientations must be 'learned', None or (m, 4) quaternions, got {orientations!r}")
        with self._lock:
            path = result.path
            added = (self.auto_learning and self.kappa(path) < self.kappa_threshold
                     and bool(np.any(path != path[0])))  # a path that does not move has nothing to teach
            if added:
                if learned:
                    orientations = self.orientations_along(path) if self.carries_orientations else None
                self.add_path(path, auto_learned=True, orientations=orientations)
        return dataclasses.replace(result, auto_learned=added)

    def _current_planner(self) -> Planner:
        """The planner of the maps as they are (made when they changed; the caller holds the lock)."""
        if self._planner is None:
            self._planner = make_planner(self.grid, self._config, self._map.speed, self._map.tube,
                                         self.experience.paths)
        return self._planner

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
        with self._lock:
            return self._current_planner().arrival_time_field(goal)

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
                                        neighbours=self._config.tangent_neighbours if neighbours is None else neighbours)[0]

    def _cells(self, cells: float | None) -> float:
        """World length of ``cells`` cells (default ``aoi + 1``, a tube's reach)."""
        return (self._config.aoi + 1.0 if cells is None else cells) * self.grid.resolution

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
        neighbours = self._config.tangent_neighbours if neighbours is None else neighbours
        return orientations_along(path, samples, quaternions, radius=self._cells(radius_cells), neighbours=neighbours,
                                  smoothing=self._cells(smoothing_cells), blend=self._cells(blend_cells), start=start,
                                  goal=goal)

    # -- persistence ------------------------------------------------------------------------
    def save(self, file) -> None:
        """Save the experience, configuration, grid and obstacles to ``file`` (``.npz``).

        The file is written next to its destination and moved into place in one step, so an
        interrupted save leaves any previous file intact (the format and its guarantees:
        :mod:`fml_drake.persistence`).

        Raises:
            TypeError: ``file`` is not a path.
            FileNotFoundError: its directory does not exist.
        """
        with self._lock:
            persistence.save_learner(self, file)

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
        return persistence.load_learner(cls, file)

    # -- internals ---------------------------------------------------------------------------
    def _restore(self, paths, auto_learned, times, orientations, obstacles) -> None:
        """Take a saved experience and obstacle mask (checked like new ones; all or nothing)."""
        paths = self._check_paths(paths, "path")
        times = self._check_times(times, paths)
        orientations = check_orientations(orientations, paths)
        obstacles = self._check_mask(obstacles, "obstacles")
        with self._lock:
            self._commit_experience(Experience(paths, list(auto_learned), times, orientations), obstacles)

    def _commit_experience(self, experience: Experience, obstacles: np.ndarray, dynamic=None) -> None:
        """Replace experience and obstacles (static, and optionally the dynamic set), the maps
        recomputed from scratch (all or nothing)."""
        painted = np.zeros(self.grid.shape, dtype=bool)
        for path in experience.paths:
            self.grid.rasterize(path, out=painted)
        new_map = self._map.relearned(painted, np.asarray(obstacles, dtype=bool))
        if dynamic is not None:
            new_map.apply(new_map.dynamic_update(dynamic))
        self.experience = experience
        self._map = new_map
        self._planner = None

    def __getstate__(self) -> dict:
        # copies and pickles carry the learned state, not the planner derived from it nor the lock
        with self._lock:
            state = dict(self.__dict__)
        state.update(_planner=None, _lock=None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, _lock=threading.RLock())

    def _demonstration_speed(self, path: np.ndarray) -> np.ndarray:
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
