"""The methods of the LASA benchmark: FML variants and its peers (DMP, ProMP, GMR).

Every method learns a :class:`~fml_drake.bench.data.Shape` from its 7 demonstrations
and returns one :class:`Reproduction` per demonstration, started at its first point
(the protocol is in :mod:`fml_drake.bench`).

- FML: :class:`FmlVariant` names a :class:`~fml_drake.FmlConfig` together with its
  grid's cell edge in millimetres; :func:`fml_variants` lists them and
  :class:`FmlMethod` runs one.
- Peers: :class:`DmpMethod` (``movement_primitives.dmp``), :class:`PrompMethod`
  (``movement_primitives.promp``) and :class:`GmrDsMethod` (``gmr``), imported only
  when built, so the data and the reports work without them.

Units: millimetres and seconds; the learner's ``aoi`` is in cells, converted once by
:func:`aoi_cells`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fml_drake import metrics as _metrics
from fml_drake.anisotropic import descent_directions
from fml_drake.config import FmlConfig
from fml_drake.grid import Grid
from fml_drake.learning import FastMarchingLearner
from fml_drake.paths import interpolate

from .data import Demonstration, Shape

@dataclass
class Reproduction:
    """One method's trajectory from one demonstration's start.

    Attributes:
        times: shape (m,), seconds from 0.
        positions: shape (m, 2), mm.
        field_velocities: the method's field at the scored demonstration's
            positions, shape (1000, 2) mm/s, or None.
        kappa: κ of an FML path, else None.
        auto_learned: whether FML learned this path automatically.
    """

    times: np.ndarray
    positions: np.ndarray
    field_velocities: np.ndarray | None = None
    kappa: float | None = None
    auto_learned: bool = False


def time_like_demonstration(path: np.ndarray, demonstration: Demonstration) -> np.ndarray:
    """Times for a geometric path, with the demonstration's speed profile.

    At the fraction ``u`` of its arc length the path gets the time
    ``(L_path / L_demo) * t_demo(u)``, where ``t_demo(u)`` is the time at which
    the demonstration had covered the fraction ``u`` of its own length.

    Args:
        path: shape (m, 2), mm.
        demonstration: the demonstration the path starts from.

    Returns:
        times, shape (m,), seconds, from 0, non-decreasing; the last is
        ``(L_path / L_demo) * duration_demo``.
    """
    s_path = _metrics.arc_length(path)
    s_demo = _metrics.arc_length(demonstration.positions)
    if s_demo[-1] <= 0:
        raise ValueError("the demonstration has zero length")
    ratio = s_path[-1] / s_demo[-1]
    keep = np.concatenate([[True], np.diff(s_demo) > 0])
    u_demo = s_demo[keep] / s_demo[-1]
    t_demo = demonstration.times[keep]
    u_path = s_path / s_path[-1] if s_path[-1] > 0 else np.zeros_like(s_path)
    times = ratio * np.interp(u_path, u_demo, t_demo)
    times[0] = 0.0
    times[-1] = ratio * demonstration.duration
    return np.maximum.accumulate(times)


class Method:
    """A method of the benchmark: learns a shape, reproduces from each start.

    Subclasses set ``name`` and implement :meth:`reproduce`.
    """

    name: str = ""
    has_field = False

    def reproduce(self, shape: Shape) -> list[Reproduction]:  # pragma: no cover - interface
        raise NotImplementedError

    def figure_field(self):
        """After :meth:`reproduce`: (grid, F, -∇T unit field) for figures, or None."""
        return None


# -- FML ------------------------------------------------------------------------------------------
GRID_RESOLUTION_MM = 0.5
"""Cell edge of the FML grid (one *pixel*), mm; a variant may set its own."""
GRID_MARGIN_MM = 10.0
"""Margin of the FML grid around the demonstrations' box, mm."""
PAPER_SAT = 0.1
PAPER_AOI_MM = 5.0
KAPPA_THRESHOLD = 0.6


def aoi_cells(aoi_mm: float, resolution_mm: float) -> int:
    """A tube radius in millimetres as whole cells of a grid of ``resolution_mm``."""
    return max(int(round(float(aoi_mm) / float(resolution_mm))), 0)


@dataclass(frozen=True)
class FmlVariant:
    """One named FML configuration of the benchmark.

    The learner works in cells; the benchmark speaks millimetres. A variant is a
    :class:`~fml_drake.FmlConfig` (``aoi`` in cells of the variant's grid) and the cell
    edge of that grid, so the tube's width in millimetres is :attr:`aoi_mm`.

    Attributes:
        name: the name in tables and figures; a name ending in ``-auto`` marks
            auto-learning (checked against ``config.auto_learning``).
        config: the learner's configuration.
        resolution_mm: cell edge of the variant's grid, mm.
    """

    name: str
    config: FmlConfig
    resolution_mm: float = GRID_RESOLUTION_MM

    def __post_init__(self):
        if not isinstance(self.config, FmlConfig):
            raise TypeError(f"variant {self.name!r}: config must be an FmlConfig, got {type(self.config).__name__}")
        if not (math.isfinite(self.resolution_mm) and self.resolution_mm > 0):
            raise ValueError(f"variant {self.name!r}: resolution_mm must be positive, got {self.resolution_mm}")
        if is_auto(self.name) != self.config.auto_learning:
            raise ValueError(f"variant {self.name!r}: a name ends in '-auto' exactly when auto_learning is on")

    @classmethod
    def in_mm(cls, name: str, aoi_mm: float, resolution_mm: float = GRID_RESOLUTION_MM, **options) -> FmlVariant:
        """A variant from its tube radius in mm (rounded to whole cells) and other learner options.

        ``auto_learning`` is off unless given (the learner's own default is on).
        """
        options.setdefault("auto_learning", False)
        return cls(name, FmlConfig(aoi=aoi_cells(aoi_mm, resolution_mm), **options), float(resolution_mm))

    @property
    def aoi_mm(self) -> float:
        """The tube radius, mm."""
        return self.config.aoi * self.resolution_mm

    def with_tube(self, sat: float | None = None, aoi_mm: float | None = None) -> FmlVariant:
        """The same variant with another ``sat`` and tube radius (mm); None keeps a value."""
        changes = {}
        if sat is not None:
            changes["sat"] = float(sat)
        if aoi_mm is not None:
            changes["aoi"] = aoi_cells(aoi_mm, self.resolution_mm)
        return FmlVariant(self.name, self.config.replace(**changes), self.resolution_mm)

    def describe(self) -> str:
        """One line for summaries: the options that differ from the learner's defaults, lengths in mm."""
        defaults = FmlConfig()
        parts = [f"grid {self.resolution_mm:g} mm", f"sat {self.config.sat:g}", f"aoi {self.aoi_mm:g} mm"]
        for key, value in self.config.to_dict().items():
            if key not in ("sat", "aoi") and value != getattr(defaults, key):
                parts.append(f"{key} {value:g}" if isinstance(value, float) else f"{key} {value}")
        return f"{self.name} ({', '.join(parts)})"


def is_auto(method: str) -> bool:
    """Whether a method name marks auto-learning (left out of the win counts)."""
    return method.endswith("-auto")


IMPROVED_VARIANTS: dict[str, FmlVariant] = {
    variant.name: variant
    for variant in (
        # Narrow tube and a slow outside: a tube of two cells keeps each path on
        # the demonstrations' lines instead of the inner edge of a wide plateau,
        # and sat 0.005 makes a short-cut across free space cost 200 times its
        # length, far more than the detours of the LASA shapes. Chosen from the
        # sweep (``--sweep``): sat 0.002-0.02 with aoi 0.5-1 mm is one plateau
        # (151-178 mm² on its five shapes), sat >= 0.05 leaves it; this is its
        # middle, not its lowest cell.
        FmlVariant.in_mm("fml-narrow", aoi_mm=1.0, sat=0.005, depth_scale="max"),
        # Direction-aware metric inside a one-cell tube (learner option
        # ``anisotropy``): travel along the demonstrations' tangent is 25 times
        # cheaper than across it, so a path follows a demonstration's bends instead
        # of cutting across the tube; the isotropic outside keeps sat 0.005, and
        # paths follow -M⁻¹∇T, on a 0.25 mm grid. Settings fixed on the sweep's five
        # shapes only (``benchmarks/lasa_direction_study.py``: grid 0.5 / 0.25 mm,
        # a 10 / 25, tube 0 / 1 / 2 cells, 8 / 16 tangent neighbours), then used
        # unchanged on all 30: a one-cell tube is best at both grid sizes, the finer
        # grid takes 0.5 mm's best 121.8 mm² to 113.6 mm², and a 15-50 stays within
        # 3 % of it; tangent neighbours and stencil are the learner's defaults.
        FmlVariant.in_mm("fml-aniso", aoi_mm=0.25, resolution_mm=0.25, sat=0.005, depth_scale="max",
                         anisotropy=25.0),
        # The same with the paper's auto-learning (κ < 0.6), planned in
        # demonstration order on one learner like fml-paper-auto.
        FmlVariant.in_mm("fml-aniso-auto", aoi_mm=0.25, resolution_mm=0.25, sat=0.005, depth_scale="max",
                         anisotropy=25.0, auto_learning=True, kappa_threshold=KAPPA_THRESHOLD),
    )
}
"""Improved FML variants by name; one entry adds a variant."""


def fml_variants(sat: float | None = None, aoi_mm: float | None = None) -> dict[str, FmlVariant]:
    """Every FML configuration of the benchmark by name, paper-faithful first.

    Args:
        sat, aoi_mm: override the paper-faithful variants' parameters
            (defaults 0.1 and 5 mm); the improved variants keep their own.
    """
    sat = PAPER_SAT if sat is None else float(sat)
    aoi_mm = PAPER_AOI_MM if aoi_mm is None else float(aoi_mm)
    paper = {"sat": sat, "depth_scale": "max", "kappa_threshold": KAPPA_THRESHOLD}
    variants = {
        "fml-paper": FmlVariant.in_mm("fml-paper", aoi_mm, auto_learning=False, **paper),
        "fml-paper-auto": FmlVariant.in_mm("fml-paper-auto", aoi_mm, auto_learning=True, **paper),
    }
    variants.update(IMPROVED_VARIANTS)
    return variants


def lasa_grid(shape: Shape, resolution: float = GRID_RESOLUTION_MM, margin: float = GRID_MARGIN_MM) -> Grid:
    """The FML grid of a shape: its demonstrations' box plus ``margin`` mm, cells of ``resolution`` mm."""
    low, high = shape.bounds()
    return Grid(lower=low - margin, upper=high + margin, resolution=resolution)


def cell_values_at(grid: Grid, values: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a cell array, or of each channel of ``grid.shape + (c,)``, at world points."""
    index = grid.to_index(points)
    if values.ndim == grid.ndim:
        return interpolate(values, index)
    return np.stack([interpolate(values[..., c], index) for c in range(values.shape[-1])], axis=-1)


class FmlMethod(Method):
    """FML with one named configuration.

    Args:
        variant: the configuration and its grid's cell edge.
    """

    has_field = True

    def __init__(self, variant: FmlVariant):
        if not isinstance(variant, FmlVariant):
            raise TypeError(f"an FML method is built from an FmlVariant, got {type(variant).__name__}")
        self.variant = variant
        self.name = variant.name
        self.resolution = variant.resolution_mm
        self._figure = None

    def planner(self, grid, demonstrations, goal, obstacles=None):
        """Learn the demonstrations and return a planner to ``goal``.

        Args:
            grid: the grid.
            demonstrations: list of (n_i, 2) arrays, mm.
            goal: (2,) mm.
            obstacles: optional bool array of ``grid.shape``.

        Returns:
            an object with ``plan(start)`` (a result with ``path``, ``kappa``,
            ``auto_learned``), ``learner`` and ``field()`` -> (T, metric or None).
        """
        learner = FastMarchingLearner(grid, self.variant.config, obstacles=obstacles)
        learner.learn(demonstrations)
        return _LearnerPlanner(learner, goal)

    def reproduce(self, shape: Shape) -> list[Reproduction]:
        grid = lasa_grid(shape, self.resolution)
        goal = shape.goal
        planner = self.planner(grid, [d.positions for d in shape.demonstrations], goal)
        learner = planner.learner
        out = []
        for index, demo in enumerate(shape.demonstrations):
            try:
                result = planner.plan(demo.positions[0])
            except Exception as error:
                raise RuntimeError(
                    f"planning from the start of demonstration {index} {demo.positions[0].round(3).tolist()}: {error}"
                ) from error
            path = np.asarray(result.path, dtype=float)
            out.append(
                Reproduction(
                    times=time_like_demonstration(path, demo),
                    positions=path,
                    kappa=float(result.kappa),
                    auto_learned=bool(result.auto_learned),
                )
            )
        # The field (for field Vrmse and figures) is the learner's final one:
        # with auto-learning it includes the paths learned on the way.
        speed_map = np.asarray(learner.velocity_map, dtype=float)
        arrival, metric = planner.field()
        directions = descent_directions(arrival, grid.resolution, metric)
        demo_points = np.concatenate([d.positions for d in shape.demonstrations])
        mean_speed = np.mean([np.mean(np.linalg.norm(d.velocities, axis=1)) for d in shape.demonstrations])
        v_ref = mean_speed / max(float(np.mean(cell_values_at(grid, speed_map, demo_points))), 1e-12)
        for demo, reproduction in zip(shape.demonstrations, out):
            unit = cell_values_at(grid, directions, demo.positions)
            unit /= np.maximum(np.linalg.norm(unit, axis=1, keepdims=True), 1e-12)
            speed = v_ref * cell_values_at(grid, speed_map, demo.positions)
            reproduction.field_velocities = unit * speed[:, None]
        self._figure = (grid, speed_map, directions)
        return out

    def figure_field(self):
        return self._figure


class _LearnerPlanner:
    """The learner's own planning (isotropic, or its own anisotropy option)."""

    def __init__(self, learner, goal):
        self.learner = learner
        self.goal = np.asarray(goal, dtype=float)

    def plan(self, start):
        # the '-auto' variants learn as they go (the κ rule; the others' configuration turns it off)
        return self.learner.auto_learn(self.learner.plan(start, self.goal))

    def field(self):
        """(T, Riemannian metric or None) after planning, for the descent directions."""
        arrival = np.asarray(self.learner.arrival_time_field(self.goal), dtype=float)
        metric = self.learner.metric  # None for isotropic FML
        return arrival, None if metric is None else np.asarray(metric, dtype=float)


# -- peers ----------------------------------------------------------------------------------------
class DmpMethod(Method):
    """Discrete DMP of all demonstrations (mean of per-demonstration weights).

    Args:
        n_weights_per_dim: basis functions per dimension.
    """

    name = "dmp"

    def __init__(self, n_weights_per_dim: int = 50):
        # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs
        from movement_primitives.dmp import DMP  # noqa: F401  (fail early if missing)

        self.n_weights_per_dim = int(n_weights_per_dim)

    def reproduce(self, shape: Shape) -> list[Reproduction]:
        # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs
        from movement_primitives.dmp import DMP

        n_dims = shape.demonstrations[0].positions.shape[1]
        weights = []
        for demo in shape.demonstrations:
            dmp = DMP(n_dims=n_dims, execution_time=1.0, dt=1.0 / (demo.times.size - 1),
                      n_weights_per_dim=self.n_weights_per_dim)  # fmt: skip
            dmp.imitate(demo.times / demo.duration, demo.positions)
            weights.append(dmp.get_weights())
        mean_weights = np.mean(weights, axis=0)
        out = []
        for demo in shape.demonstrations:
            n = demo.times.size
            dmp = DMP(n_dims=n_dims, execution_time=1.0, dt=1.0 / (n - 1), n_weights_per_dim=self.n_weights_per_dim)
            dmp.set_weights(mean_weights)
            dmp.execution_time_ = demo.duration
            dmp.dt_ = demo.duration / (n - 1)
            dmp.configure(start_y=demo.positions[0], goal_y=shape.goal)
            times, positions = dmp.open_loop()
            out.append(Reproduction(times=np.asarray(times) - times[0], positions=np.asarray(positions)))
        return out


class PrompMethod(Method):
    """ProMP of all demonstrations, conditioned on each start and the goal.

    Args:
        n_weights_per_dim: basis functions per dimension.
        subsample: fit on every ``subsample``-th sample (EM cost grows with the square
            of the sample count).
    """

    name = "promp"

    def __init__(self, n_weights_per_dim: int = 30, subsample: int = 10):
        # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs
        from movement_primitives.promp import ProMP  # noqa: F401

        self.n_weights_per_dim = int(n_weights_per_dim)
        self.subsample = int(subsample)

    def reproduce(self, shape: Shape) -> list[Reproduction]:
        # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs
        from movement_primitives.promp import ProMP

        phases = np.array([d.times[:: self.subsample] / d.duration for d in shape.demonstrations])
        positions = np.array([d.positions[:: self.subsample] for d in shape.demonstrations])
        n_dims = positions.shape[2]
        promp = ProMP(n_dims=n_dims, n_weights_per_dim=self.n_weights_per_dim)
        promp.imitate(phases, positions)
        tight = np.eye(n_dims) * 1e-6
        out = []
        for demo in shape.demonstrations:
            conditioned = promp.condition_position(demo.positions[0], y_cov=tight, t=0.0, t_max=1.0)
            conditioned = conditioned.condition_position(shape.goal, y_cov=tight, t=1.0, t_max=1.0)
            phase = np.linspace(0.0, 1.0, demo.times.size)
            out.append(Reproduction(times=phase * demo.duration, positions=conditioned.mean_trajectory(phase)))
        return out


class GaussianMixtureRegression:
    """Closed-form conditional mean ``E[y | x]`` of a fitted ``gmr.GMM``, vectorised.

    Equivalent to ``gmm.predict(input_indices, X)`` for a batch of inputs.

    Args:
        gmm: a fitted ``gmr.GMM`` over (x, y).
        n_inputs: the first ``n_inputs`` dimensions are x.
    """

    def __init__(self, gmm, n_inputs: int):
        n = int(n_inputs)
        self.log_priors = np.log(np.asarray(gmm.priors, dtype=float))
        means = np.asarray(gmm.means, dtype=float)
        covariances = np.asarray(gmm.covariances, dtype=float)
        self.mean_x, self.mean_y = means[:, :n], means[:, n:]
        cov_xx = covariances[:, :n, :n]
        cov_yx = covariances[:, n:, :n]
        self.precision_xx = np.linalg.inv(cov_xx)
        self.gain = np.einsum("kij,kjl->kil", cov_yx, self.precision_xx)
        self.log_norm = -0.5 * (np.linalg.slogdet(cov_xx)[1] + n * np.log(2 * np.pi))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Conditional means, x (b, n_inputs) -> (b, n_outputs)."""
        diff = x[:, None, :] - self.mean_x[None, :, :]  # (b, k, n)
        mahalanobis = np.einsum("bki,kij,bkj->bk", diff, self.precision_xx, diff)
        log_w = self.log_priors + self.log_norm - 0.5 * mahalanobis
        log_w -= log_w.max(axis=1, keepdims=True)
        weights = np.exp(log_w)
        weights /= weights.sum(axis=1, keepdims=True)
        local = self.mean_y[None] + np.einsum("kij,bkj->bki", self.gain, diff)  # (b, k, m)
        return np.einsum("bk,bki->bi", weights, local)


class GmrDsMethod(Method):
    """First-order dynamical system from Gaussian mixture regression of ẋ on x.

    Args:
        n_components: GMM components.
        subsample: fit on every ``subsample``-th sample.
        seed: seed of the GMM's initialisation.
        goal_tolerance: stop within this distance of the goal, mm.
        time_factor: integrate at most this many times the longest demonstration's duration.
    """

    name = "gmr-ds"
    has_field = True

    def __init__(self, n_components: int = 10, subsample: int = 10, seed: int = 0,
                 goal_tolerance: float = 0.5, time_factor: float = 2.0):  # fmt: skip
        # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs
        import gmr  # noqa: F401

        self.n_components = int(n_components)
        self.subsample = int(subsample)
        self.seed = int(seed)
        self.goal_tolerance = float(goal_tolerance)
        self.time_factor = float(time_factor)

    def fit(self, shape: Shape) -> GaussianMixtureRegression:
        import gmr  # lazy: an optional peer of the benchmark (the bench extra), loaded when it runs

        samples = np.concatenate(
            [
                np.hstack([d.positions, np.gradient(d.positions, d.times, axis=0)])[:: self.subsample]
                for d in shape.demonstrations
            ]
        )
        gmm = gmr.GMM(n_components=self.n_components, random_state=self.seed)
        gmm.from_samples(samples, init_params="kmeans++", n_iter=100)
        return GaussianMixtureRegression(gmm, n_inputs=2)

    def reproduce(self, shape: Shape) -> list[Reproduction]:
        regression = self.fit(shape)
        goal = shape.goal
        dt = float(shape.dt)
        max_steps = int(math.ceil(self.time_factor * max(d.duration for d in shape.demonstrations) / dt))
        x = shape.starts.copy()
        trajectories = [x.copy()]
        active = np.ones(len(x), dtype=bool)
        stop_step = np.full(len(x), max_steps)
        for step in range(1, max_steps + 1):
            if not np.any(active):
                break
            x = x.copy()
            x[active] += dt * regression(x[active])
            trajectories.append(x)
            arrived = active & (np.linalg.norm(x - goal, axis=1) <= self.goal_tolerance)
            stop_step[arrived] = step
            active &= ~arrived
        stack = np.stack(trajectories)  # (steps + 1, 7, 2)
        out = []
        for i, demo in enumerate(shape.demonstrations):
            n = int(min(stop_step[i], stack.shape[0] - 1)) + 1
            field_velocities = regression(demo.positions)
            out.append(
                Reproduction(
                    times=np.arange(n) * dt, positions=stack[:n, i].copy(), field_velocities=field_velocities
                )
            )
        return out


PEER_FACTORIES: dict[str, Callable[[], Method]] = {
    "dmp": DmpMethod,
    "promp": PrompMethod,
    "gmr-ds": GmrDsMethod,
}


def method_names(sat=None, aoi_mm=None, include_peers: bool = True) -> list[str]:
    """Names of the methods a run compares, FML variants first."""
    names = list(fml_variants(sat, aoi_mm))
    if include_peers:
        names += list(PEER_FACTORIES)
    return names


def build_method(name: str, sat=None, aoi_mm=None) -> Method:
    """Construct the method called ``name``.

    Raises:
        ValueError: unknown name.
        ImportError: a peer's library is missing (the caller reports it).
    """
    variants = fml_variants(sat, aoi_mm)
    if name in variants:
        return FmlMethod(variants[name])
    if name in PEER_FACTORIES:
        return PEER_FACTORIES[name]()
    raise ValueError(f"unknown method {name!r}; known: {', '.join(list(variants) + list(PEER_FACTORIES))}")


@dataclass
class MethodOutcome:
    """What one method produced on one shape.

    Attributes:
        name: method name.
        reproductions: one per demonstration (empty if the method failed).
        seconds: wall time of learning and reproducing.
        error: why the method could not run, or None.
        field: (grid, F, -∇T unit directions) for FML figures, or None.
    """

    name: str
    reproductions: list[Reproduction] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None
    field: tuple | None = None
