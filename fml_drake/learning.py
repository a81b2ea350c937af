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
6. planning: a wave from the goal under F gives T; the path is the descent on T.

Direction-aware FML (``anisotropy=a > 1``, an extension of the paper): inside the tube
travel along the demonstrations is ``a`` times cheaper than across them, through the
Riemannian metric ``M = (t t^T / a^2 + I - t t^T) / F^2`` (``t`` the local direction of
the demonstrations); T solves the anisotropic eikonal equation and the path follows the
geodesic direction ``-M^-1 grad T`` (:mod:`fml_drake.anisotropic`). κ, auto-learning and
obstacles work as in the isotropic learner; ``a = 1`` is the paper's method.

Adding one path (auto-learning) recomputes the tube and ``D`` only in the box the new
tube can influence, and gives the same map, bit for bit, as learning everything again.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field

import numpy as np

from fml_drake.fm2 import apply_obstacles, fm2_velocity_map
from fml_drake.grid import Grid, as_points
from fml_drake.paths import NoPathError, arrival_time_at, descend, interpolate, time_parametrize
from fml_drake.waves import ArrivalTimeSolver, distance_from

FILE_FORMAT = "fml_drake.experience"
FILE_VERSION = 1


@dataclass
class Experience:
    """The paths a learner has learned from.

    Attributes:
        paths: list of (n_i, d) arrays, world units.
        auto_learned: one flag per path; False for a demonstration.
        times: one (n_i,) array of sample times in seconds per path, or None where unknown.
    """

    paths: list = field(default_factory=list)
    auto_learned: list = field(default_factory=list)
    times: list = field(default_factory=list)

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
        sat: speed of cells without experience, in (0, 1).
        aoi: radius in cells of the tube around each path.
        kappa_threshold: a planned path with κ below it is auto-learned.
        auto_learning: whether :meth:`plan` auto-learns by default.
        obstacles: bool array of ``grid.shape``, obstacles known at teaching time.
        obstacle_aoi: area of influence of the obstacles in cells (default ``aoi``, or 1
            when ``aoi`` is 0): Eq. 7
            slows F within it, from 0 on the obstacle to ``sat`` at this distance.
        step: arc-length step of the path descent, in cells.
        depth_scale: ``"tube"`` or ``"max"``, how the depth inside the tubes is rescaled
            to [sat, 1] (see the module docstring).
        anisotropy: along/across speed ratio ``a >= 1`` of direction-aware FML; 1 (the
            default) is the paper's isotropic FML.
        tangent_neighbours: demonstration samples averaged into each tube cell's direction
            (direction-aware FML only).
        stencil_radius: neighbourhood of the anisotropic solver (2-D: 1, 2 or 3; 3-D: 1);
            None takes 1, which keeps a step from pricing slow cells at a tube's speed.
    """

    def __init__(
        self,
        grid: Grid,
        sat: float = 0.25,
        aoi: float = 5,
        kappa_threshold: float = 0.6,
        auto_learning: bool = True,
        obstacles: np.ndarray | None = None,
        obstacle_aoi: float | None = None,
        step: float = 0.25,
        depth_scale: str = "tube",
        anisotropy: float = 1.0,
        tangent_neighbours: int = 8,
        stencil_radius: int | None = None,
    ):
        if not isinstance(grid, Grid):
            raise TypeError(f"grid must be a fml_drake.Grid, got {type(grid).__name__}")
        if not (np.isfinite(sat) and 0.0 < sat < 1.0):
            raise ValueError(f"sat must lie in (0, 1), got {sat}")
        if not (np.isfinite(aoi) and aoi >= 0):
            raise ValueError(f"aoi must be a non-negative number of cells, got {aoi}")
        if not np.isfinite(kappa_threshold):
            raise ValueError(f"kappa_threshold must be a number, got {kappa_threshold}")
        if not (np.isfinite(step) and 0.0 < step <= 1.0):
            raise ValueError(f"step must lie in (0, 1] cells, got {step}")
        self.grid = grid
        self.sat = float(sat)
        self.aoi = float(aoi)
        self.kappa_threshold = float(kappa_threshold)
        self.auto_learning = bool(auto_learning)
        self.obstacle_aoi = float((aoi if aoi > 0 else 1.0) if obstacle_aoi is None else obstacle_aoi)
        if not self.obstacle_aoi > 0:
            raise ValueError(f"obstacle_aoi must be positive, got {self.obstacle_aoi}")
        self.step = float(step)
        if depth_scale not in ("tube", "max"):
            raise ValueError(f"depth_scale must be 'tube' or 'max', got {depth_scale!r}")
        self.depth_scale = depth_scale
        if not (np.isfinite(anisotropy) and anisotropy >= 1.0):
            raise ValueError(f"anisotropy must be a number >= 1, got {anisotropy}")
        if int(tangent_neighbours) < 1:
            raise ValueError(f"tangent_neighbours must be at least 1, got {tangent_neighbours}")
        self.anisotropy = float(anisotropy)
        self.tangent_neighbours = int(tangent_neighbours)
        self.stencil_radius = 1 if stencil_radius is None else int(stencil_radius)
        self.experience = Experience()
        self._painted = np.zeros(grid.shape, dtype=bool)
        self._tube = np.zeros(grid.shape, dtype=bool)
        self._depth = np.zeros(grid.shape, dtype=np.float32)  # D, cells
        self._obstacles = np.zeros(grid.shape, dtype=bool)
        self._obstacle_speed = None  # FM² map of the obstacles; None while there are none
        if obstacles is not None:
            self._obstacles = self._check_mask(obstacles, "obstacles").copy()
            self._obstacle_speed = self._obstacle_map()
        self._teaching_obstacles = self._obstacles.copy()
        self._speed = None
        self._speed_scale = None
        self._metric = None
        self._solvers: dict = {}
        self._rescale()

    # -- public state -------------------------------------------------------------------
    @property
    def velocity_map(self) -> np.ndarray:
        """F, float array of ``grid.shape`` in [0, 1] (read-only view)."""
        view = self._speed.view()
        view.flags.writeable = False
        return view

    @property
    def tube(self) -> np.ndarray:
        """Cells within ``aoi`` of a learned path (bool, ``grid.shape``)."""
        view = self._tube.view()
        view.flags.writeable = False
        return view

    @property
    def metric(self) -> np.ndarray | None:
        """The direction-aware metric tensors, ``grid.shape + (d, d)``, or None for isotropic FML.

        Built on first use from F, the tube and the experience's directions.
        """
        if self.anisotropy <= 1.0:
            return None
        view = self._direction_metric().view()
        view.flags.writeable = False
        return view

    @property
    def obstacles(self) -> np.ndarray:
        """All obstacle cells, known at teaching time and added later (bool, ``grid.shape``)."""
        view = self._obstacles.view()
        view.flags.writeable = False
        return view

    @property
    def default_goal(self) -> np.ndarray:
        """Centroid of the demonstrations' last points (world, (d,))."""
        demos = self.experience.demonstrations
        if not demos:
            raise ValueError("no demonstration has been learned, so there is no default goal: pass goal=")
        return np.mean([d[-1] for d in demos], axis=0)

    # -- learning -------------------------------------------------------------------------
    def learn(self, demonstrations, times=None) -> "FastMarchingLearner":
        """Learn from demonstrations, replacing any previous experience (Algorithm 1).

        Args:
            demonstrations: sequence of (n_i, d) arrays, world units, n_i >= 2.
            times: optional sequence of (n_i,) sample times in seconds, one per
                demonstration (used to follow the demonstrations' speed).

        Returns:
            self.
        """
        demos = self._check_paths(demonstrations)
        times = self._check_times(times, demos)
        self.experience = Experience(list(demos), [False] * len(demos), list(times))
        self._painted = np.zeros(self.grid.shape, dtype=bool)
        for demo in demos:
            self.grid.rasterize(demo, out=self._painted)
        self._relearn()
        return self

    def add_path(self, path, auto_learned: bool = False, times=None) -> None:
        """Add one path to the experience, updating the map incrementally.

        Args:
            path: (n, d) world points, n >= 2.
            auto_learned: mark the path as learned by the planner, not taught.
            times: optional (n,) sample times in seconds.
        """
        (path,) = self._check_paths([path])
        (times,) = self._check_times(None if times is None else [times], [path])
        new_cells = self.grid.segment_cells(path)
        self.experience.paths.append(path)
        self.experience.auto_learned.append(bool(auto_learned))
        self.experience.times.append(times)
        self._update_incrementally(new_cells)
        if self.anisotropy > 1.0:
            # the new path's directions enter the metric even where the tube did not grow
            self._metric = None
            self._solvers.clear()

    def add_obstacles(self, mask) -> None:
        """Add obstacles after teaching (Eq. 7): later plans avoid them.

        Args:
            mask: bool array of ``grid.shape``, True on the new obstacle cells.
        """
        mask = self._check_mask(mask, "obstacle mask")
        self._obstacles = self._obstacles | mask
        self._obstacle_speed = self._obstacle_map()
        self._rescale()

    # -- planning -------------------------------------------------------------------------
    def plan(self, start, goal=None, auto_learn: bool | None = None) -> PlanResult:
        """Plan a path from ``start`` to ``goal`` by descent on the arrival time.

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
        start = self._check_free_point(start, "start")
        goal = self.default_goal if goal is None else goal
        goal = self._check_free_point(goal, "goal")
        if self.anisotropy > 1.0:
            path, arrival = self._plan_geodesic(start, goal)
        else:
            path, arrival = self._plan_isotropic(start, goal)
        kappa = self.kappa(path)
        learn = self.auto_learning if auto_learn is None else bool(auto_learn)
        added = learn and kappa < self.kappa_threshold
        if added:
            self.add_path(path, auto_learned=True)
        return PlanResult(
            path=path,
            kappa=kappa,
            auto_learned=added,
            start=start,
            goal=goal,
            arrival_time=arrival,
            length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
        )

    def _plan_isotropic(self, start: np.ndarray, goal: np.ndarray):
        start_index = self.grid.to_index(start)[0]
        goal_index = self.grid.to_index(goal)[0]
        solver = self._solver(goal_index)
        reached = solver.march(until_cells=self._neighbourhood(start_index))
        if not reached and not solver.known[tuple(self.grid.cell_of(start)[0])]:
            raise self._unreachable(start, goal)
        index_path = descend(solver, start_index, goal_index, step=self.step)
        path = self.grid.to_world(index_path)
        path[0], path[-1] = start, goal
        return path, arrival_time_at(solver, start_index)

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

        key = ("geodesic",) + tuple(np.asarray(goal, dtype=float).tolist())
        cached = self._solvers.get(key)
        if cached is not None:
            return cached
        metric = self._direction_metric()
        blocked = self._speed <= 0
        radius = self.stencil_radius
        time = anisotropic.riemannian_travel_time(metric, self.grid, goal, blocked=blocked, stencil_radius=radius)
        tracer = anisotropic.GeodesicTracer(time, metric, self.grid, goal, stencil_radius=radius, blocked=blocked)
        self._solvers = {key: (time, tracer)}
        return time, tracer

    def _direction_metric(self) -> np.ndarray:
        from fml_drake import anisotropic

        if self._metric is None:
            if len(self.experience):
                tangents = anisotropic.tangent_field(self.grid, self.experience.paths, self._tube,
                                                     k=self.tangent_neighbours)
            else:
                tangents = np.zeros(self.grid.shape + (self.grid.ndim,))
            self._metric = anisotropic.riemannian_metric(self._speed, tangents, self.anisotropy, self._tube)
        return self._metric

    @staticmethod
    def _unreachable(start, goal) -> NoPathError:
        return NoPathError(
            f"the goal {np.asarray(goal).tolist()} cannot be reached from the start {np.asarray(start).tolist()}: "
            "obstacles enclose one of them"
        )

    def kappa(self, path) -> float:
        """κ of a path: the mean of F at its points (Eq. 6), F interpolated multilinearly."""
        path = self.grid.check_inside(path, "path")
        return float(np.mean(interpolate(self._speed, self.grid.to_index(path))))

    def arrival_time_field(self, goal=None) -> np.ndarray:
        """T over the whole grid for a goal (default :attr:`default_goal`); inf where unreachable."""
        goal = self._check_free_point(self.default_goal if goal is None else goal, "goal")
        if self.anisotropy > 1.0:
            return self._geodesic_solution(goal)[0].copy()
        solver = self._solver(self.grid.to_index(goal)[0])
        solver.march()
        return solver.arrival_time.copy()

    def trajectory(self, path, max_speed: float, follow: str = "velocity_map") -> np.ndarray:
        """Times along a path, turning it into a trajectory.

        Args:
            path: (m, d) world points (e.g. ``PlanResult.path``).
            max_speed: world units per second at F = 1 (``velocity_map``), or a cap on the
                demonstrations' speed (``demonstrations``).
            follow: ``"velocity_map"`` — speed ``max_speed * F`` at each point;
                ``"demonstrations"`` — the speed of the nearest demonstration sample
                (needs demonstrations learned with ``times``), capped at ``max_speed``.

        Returns:
            (m,) times in seconds from 0.
        """
        path = self.grid.check_inside(path, "path")
        if not (np.isfinite(max_speed) and max_speed > 0):
            raise ValueError(f"max_speed must be positive, got {max_speed}")
        if follow == "velocity_map":
            speeds = max_speed * np.maximum(interpolate(self._speed, self.grid.to_index(path)), 1e-6)
        elif follow == "demonstrations":
            speeds = np.minimum(self._demonstration_speed(path), max_speed)
        else:
            raise ValueError(f"follow must be 'velocity_map' or 'demonstrations', got {follow!r}")
        return time_parametrize(path, speeds)

    # -- persistence ------------------------------------------------------------------------
    def save(self, file) -> None:
        """Save the experience, parameters, grid and obstacles to ``file`` (``.npz``).

        The file is written next to its destination and moved into place in one
        step, so an interrupted save leaves any previous file intact.

        Format (numpy ``.npz``): ``format`` = "fml_drake.experience", ``version`` = 1,
        ``params`` (JSON: grid lower/upper/resolution, sat, aoi, kappa_threshold,
        auto_learning, obstacle_aoi, step, depth_scale, anisotropy, tangent_neighbours,
        stencil_radius), ``auto_learned`` (bool, one per path),
        ``path_<i>`` ((n_i, d) float, world units), ``times_<i>`` ((n_i,) seconds, only where
        known), ``teaching_obstacles`` and ``obstacles`` (bool, grid shape).
        """
        file = os.fspath(file)
        params = {
            "grid": {"lower": self.grid.lower.tolist(), "upper": self.grid.upper.tolist(),
                     "resolution": self.grid.resolution},
            "sat": self.sat, "aoi": self.aoi, "kappa_threshold": self.kappa_threshold,
            "auto_learning": self.auto_learning, "obstacle_aoi": self.obstacle_aoi, "step": self.step,
            "depth_scale": self.depth_scale, "anisotropy": self.anisotropy,
            "tangent_neighbours": self.tangent_neighbours, "stencil_radius": self.stencil_radius,
        }
        arrays = {
            "format": np.array(FILE_FORMAT),
            "version": np.array(FILE_VERSION),
            "params": np.array(json.dumps(params)),
            "auto_learned": np.array(self.experience.auto_learned, dtype=bool),
            "teaching_obstacles": self._teaching_obstacles,
            "obstacles": self._obstacles,
        }
        for i, (path, times) in enumerate(zip(self.experience.paths, self.experience.times)):
            arrays[f"path_{i}"] = path
            if times is not None:
                arrays[f"times_{i}"] = times
        directory = os.path.dirname(os.path.abspath(file))
        handle, temporary = tempfile.mkstemp(prefix=".fml_drake-", suffix=".npz.tmp", dir=directory)
        try:
            with os.fdopen(handle, "wb") as stream:
                np.savez_compressed(stream, **arrays)
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temporary, file)
        except BaseException:
            if os.path.exists(temporary):
                os.unlink(temporary)
            raise

    @classmethod
    def load(cls, file) -> "FastMarchingLearner":
        """Load a learner saved by :meth:`save`; it plans the same paths bit for bit.

        Raises:
            ValueError: the file is truncated, not an fml_drake experience file, or of an
                unknown version.
        """
        file = os.fspath(file)
        try:
            with np.load(file, allow_pickle=False) as data:
                contents = {key: data[key] for key in data.files}
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as error:
            if isinstance(error, FileNotFoundError):
                raise
            raise ValueError(f"{file} is not a readable fml_drake experience file ({error})") from error
        if contents.get("format") is None or str(contents["format"]) != FILE_FORMAT:
            raise ValueError(f"{file} is not an fml_drake experience file (no '{FILE_FORMAT}' header)")
        if int(contents["version"]) != FILE_VERSION:
            raise ValueError(f"{file} has format version {int(contents['version'])}; this build reads {FILE_VERSION}")
        try:
            params = json.loads(str(contents["params"]))
            grid = Grid(**params["grid"])
            learner = cls(grid, sat=params["sat"], aoi=params["aoi"], kappa_threshold=params["kappa_threshold"],
                          auto_learning=params["auto_learning"], obstacles=contents["teaching_obstacles"],
                          obstacle_aoi=params["obstacle_aoi"], step=params["step"],
                          depth_scale=params["depth_scale"], anisotropy=params["anisotropy"],
                          tangent_neighbours=params["tangent_neighbours"],
                          stencil_radius=params["stencil_radius"])
            flags = contents["auto_learned"].astype(bool).tolist()
            paths = [contents[f"path_{i}"] for i in range(len(flags))]
            times = [contents.get(f"times_{i}") for i in range(len(flags))]
        except (KeyError, TypeError, json.JSONDecodeError) as error:
            raise ValueError(f"{file} is an incomplete fml_drake experience file (missing {error})") from error
        learner.experience = Experience(
            [learner._check_paths([p])[0] for p in paths], flags, times)
        learner._painted = np.zeros(grid.shape, dtype=bool)
        for path in paths:
            grid.rasterize(path, out=learner._painted)
        learner._obstacles = learner._check_mask(contents["obstacles"], "obstacles").astype(bool)
        learner._obstacle_speed = learner._obstacle_map()
        learner._relearn()
        return learner

    # -- internals ---------------------------------------------------------------------------
    def _relearn(self) -> None:
        """Tube and depth from the painted cells over the whole grid."""
        if self._painted.any():
            self._tube = distance_from(self._painted) <= self.aoi
        else:
            self._tube = np.zeros(self.grid.shape, dtype=bool)
        self._depth = _depth(self._tube)
        self._rescale()

    def _update_incrementally(self, new_cells: np.ndarray) -> None:
        """Add painted cells and recompute tube and depth only where they can change."""
        shape = np.asarray(self.grid.shape)
        reach = int(np.ceil(self.aoi)) + 1
        lo = np.maximum(new_cells.min(axis=0) - reach, 0)
        hi = np.minimum(new_cells.max(axis=0) + reach + 1, shape)
        box = tuple(slice(a, b) for a, b in zip(lo, hi))
        fresh = np.zeros(tuple(hi - lo), dtype=bool)
        fresh[tuple((new_cells - lo).T)] = True
        self._painted[tuple(new_cells.T)] = True
        grown = (distance_from(fresh) <= self.aoi) & ~self._tube[box]
        if not grown.any():
            return
        self._tube[box] |= grown
        grown_cells = np.argwhere(grown) + lo
        # D changes only within (old max D) of a cell that joined the tube
        margin = int(np.ceil(float(self._depth.max()))) + 1
        inner_lo = np.maximum(grown_cells.min(axis=0) - margin, 0)
        inner_hi = np.minimum(grown_cells.max(axis=0) + margin + 1, shape)
        pad = margin + 1  # enough unless the new tube is deeper than the old; then it grows
        while True:
            outer_lo = np.maximum(inner_lo - pad, 0)
            outer_hi = np.minimum(inner_hi + pad, shape)
            outer = tuple(slice(a, b) for a, b in zip(outer_lo, outer_hi))
            cropped = bool(np.any(outer_lo > 0) or np.any(outer_hi < shape))
            tube = self._tube[outer]
            # inf where the crop holds no cell outside the tube: then the crop must grow
            depth = distance_from(~tube).astype(np.float32) if cropped else _depth(tube)
            inner_in_outer = tuple(slice(a - o, b - o) for a, b, o in zip(inner_lo, inner_hi, outer_lo))
            local = depth[inner_in_outer]
            # exact once every inner cell is nearer its nearest non-tube cell than the crop's edge
            if not cropped or float(local.max()) < pad - 1:
                break
            pad *= 2
        inner = tuple(slice(a, b) for a, b in zip(inner_lo, inner_hi))
        self._depth[inner] = local
        self._rescale(region=inner)

    def _obstacle_map(self):
        return fm2_velocity_map(self._obstacles, aoi=self.obstacle_aoi) if self._obstacles.any() else None

    def _rescale(self, region: tuple | None = None) -> None:
        """F from the depth (and obstacles), over the grid or only over ``region`` (slices).

        A region is enough when F elsewhere cannot change: with ``depth_scale="tube"``
        always, with ``"max"`` only while the largest depth stays the same.
        """
        depth_max = float(self._depth.max()) if self._depth.size else 0.0
        scale = depth_max if self.depth_scale == "max" else self.aoi + 1.0
        if region is not None and (self._speed is None or scale != self._speed_scale):
            region = None
        self._speed_scale = scale
        box = region if region is not None else tuple(slice(None) for _ in self.grid.shape)
        depth = self._depth[box]
        if depth_max > 0:
            learned = self.sat + (1.0 - self.sat) * np.minimum(depth.astype(np.float64) / scale, 1.0)
        else:
            learned = np.full(depth.shape, self.sat)
        if self._obstacle_speed is not None:
            learned = apply_obstacles(learned, self._obstacle_speed[box], self.sat)
        if region is None:
            self._speed = learned
        else:
            # a new array, so that a velocity_map a caller holds does not change under it
            self._speed = self._speed.copy()
            self._speed[box] = learned
        self._solvers.clear()
        self._metric = None  # the direction-aware metric follows F, the tube and the paths

    def _solver(self, goal_index: np.ndarray) -> ArrivalTimeSolver:
        key = tuple(np.asarray(goal_index, dtype=float).tolist())
        solver = self._solvers.get(key)
        if solver is None:
            solver = ArrivalTimeSolver(self._speed, self.grid.resolution, goal_index)
            self._solvers = {key: solver}  # one goal at a time keeps memory bounded
        return solver

    def _neighbourhood(self, index: np.ndarray) -> np.ndarray:
        """Free cells the descent's first gradient needs: the 2^d block around the point and its ring."""
        shape = np.asarray(self.grid.shape)
        base = np.clip(np.floor(index).astype(int), 0, np.maximum(shape - 2, 0))
        lo = np.maximum(base - 1, 0)
        hi = np.minimum(base + 3, shape)
        cells = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij"), -1)
        cells = cells.reshape(-1, self.grid.ndim)
        return cells[self._speed[tuple(cells.T)] > 0]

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
        mask = self.grid.check_shape(mask, name)
        if mask.dtype != bool:
            if not np.all(np.isin(mask, (0, 1))):
                raise ValueError(f"{name} must be boolean (or 0/1), got values outside {{0, 1}}")
            mask = mask.astype(bool)
        return mask

    def _check_paths(self, paths) -> list:
        if isinstance(paths, np.ndarray) and paths.ndim == 2:
            raise ValueError("demonstrations must be a list of (n, d) arrays; wrap a single one in a list")
        checked = []
        for i, path in enumerate(paths):
            name = f"demonstration {i}"
            array = np.asarray(path, dtype=float)
            if array.size == 0:
                raise ValueError(f"{name} is empty")
            array = as_points(array, self.grid.ndim, name)
            if len(array) < 2:
                raise ValueError(f"{name} has a single point; a path needs at least two")
            checked.append(self.grid.check_inside(array, name).copy())
        return checked

    def _check_times(self, times, paths) -> list:
        if times is None:
            return [None] * len(paths)
        if len(times) != len(paths):
            raise ValueError(f"times has {len(times)} entries for {len(paths)} demonstrations")
        checked = []
        for i, (t, path) in enumerate(zip(times, paths)):
            if t is None:
                checked.append(None)
                continue
            t = np.asarray(t, dtype=float).reshape(-1)
            if t.shape != (len(path),):
                raise ValueError(f"times {i} has {t.size} values for {len(path)} points")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
                raise ValueError(f"times {i} must be finite and non-decreasing")
            checked.append(t.copy())
        return checked

    def _check_free_point(self, point, name: str) -> np.ndarray:
        point = np.asarray(point, dtype=float)
        if point.shape != (self.grid.ndim,):
            raise ValueError(f"{name} must have shape ({self.grid.ndim},), got {point.shape}")
        point = self.grid.check_inside(point, name)[0]
        cell = tuple(self.grid.cell_of(point)[0])
        if self._speed[cell] <= 0:
            raise ValueError(f"{name} {point.tolist()} lies inside an obstacle (cell {list(cell)})")
        return point


def _depth(tube: np.ndarray) -> np.ndarray:
    """Distance in cells from each tube cell to the nearest cell outside the tube (float32)."""
    if not tube.any():
        return np.zeros(tube.shape, dtype=np.float32)
    if tube.all():
        # no cell without experience: every cell is equally deep
        return np.ones(tube.shape, dtype=np.float32)
    return distance_from(~tube).astype(np.float32)
