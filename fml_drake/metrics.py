"""Reproduction-error metrics for learned point-to-point motions.

Every function compares one *reproduction* with the *demonstration* it is
scored against. Positions are ``(n_points, n_dims)`` arrays in world units
(millimetres for LASA), times are ``(n_points,)`` arrays in seconds starting
at 0 and non-decreasing.

Protocol of each metric
-----------------------
- **SEA** (swept error area, world units²): the reproduction, which the
  benchmark starts at the demonstration's first point, is resampled to the
  demonstration's number of points ``n``, evenly in arc length from its own
  first point to its last, and so is the demonstration. Point ``k`` of one
  is paired with point ``k`` of the other, and SEA sums the areas of the
  quadrilaterals ``d_k, d_{k+1}, r_{k+1}, r_k``. **Area rule**: a simple
  quadrilateral (convex or not) counts with its shoelace area; a *crossed*
  (bow-tie) quadrilateral is split at the point where its two crossing
  edges meet and counts as the sum of the two triangles' areas, so the two
  lobes add instead of cancelling. 2-D only. Resampling the demonstration
  too makes SEA a measure of shape alone, zero for a demonstration against
  itself.
- **SEA, demonstration as recorded** (``sea_recorded``): the same, but the
  demonstration keeps its recorded samples (the pairing of the public LASA
  evaluation code). LASA samples are dense where the hand moved slowly, so
  point ``k`` of the two sequences can lie far apart along the same curve:
  a demonstration scored against itself gets 2–125 mm² (29 mm² on average
  over the 30 shapes), not 0. Reported for comparison with figures measured
  that way.
- **Vrmse, time-aligned** (world units/s): both trajectories are sampled on
  one uniform clock from 0 to the later of the two end times, with the step
  of the demonstration's mean sample interval; a trajectory rests at its last
  position after it ends. Velocities are forward differences on that clock,
  and Vrmse is the root of the mean squared norm of their difference.
- **Vrmse, field** (world units/s): for methods with a velocity field, the
  root mean squared norm of the difference between the demonstration's
  velocity (central differences in time) and the field evaluated at the
  demonstration's positions.
- **DTW** (world units): dynamic time warping between the two arc-length
  resampled sequences used for SEA (both with the demonstration's number of
  points), with Euclidean point distance; the value is the accumulated cost
  of the optimal alignment (the sum of the paired distances), the
  convention of ``similaritymeasures.dtw``.
- **Fréchet** (world units): the discrete Fréchet distance between the same
  two sequences.
- **final distance to goal**, **path length** (polyline length) and
  **duration** (last time) of the reproduction, in world units and seconds.

The quadratic-cost kernels (DTW, Fréchet) are compiled with numba; the test
suite checks them against ``similaritymeasures`` on small inputs.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from fml_drake._checks import real_array
from fml_drake._jit import njit
from fml_drake.orientation import slerp_at

__all__ = [
    "TimedPath",
    "arc_length",
    "path_length",
    "resample_evenly",
    "resample_by_arc_length",
    "resample_for_sea",
    "quadrilateral_areas",
    "swept_error_area",
    "sea",
    "sea_recorded",
    "uniform_clock_velocities",
    "vrmse_time_aligned",
    "vrmse_field",
    "dtw_distance",
    "frechet_distance",
    "final_distance",
    "reproduction_metrics",
    "METRIC_NAMES",
]

MAX_POINTS = 10_000_000
"""Most points a resampling or a velocity clock may produce (a cap on memory)."""

# Coordinates beyond 2**±500 are rescaled by a power of two (exact) before squares or
# cross products are formed, so that they neither overflow nor underflow; inputs in
# between are used as they are, bit for bit.
_SAFE_EXPONENT = 500


@dataclass(frozen=True)
class TimedPath:
    """A trajectory: ``positions`` (n, d) world units at ``times`` (n,) seconds."""

    times: np.ndarray
    positions: np.ndarray

    def __post_init__(self):
        times = np.asarray(self.times, dtype=float).reshape(-1)
        positions = _as_points(self.positions, "positions")
        if times.shape[0] != positions.shape[0]:
            raise ValueError(
                f"times has {times.shape[0]} samples but positions has {positions.shape[0]}"
            )
        if not np.all(np.isfinite(times)):
            raise ValueError("times contains NaN or infinite values")
        if times.size > 1 and np.any(np.diff(times) < 0):
            raise ValueError("times must be non-decreasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])


def _as_points(points, name: str, min_points: int = 1) -> np.ndarray:
    array = real_array(points, name, "an array of real numbers")
    if array.ndim != 2 or array.shape[0] < min_points:
        raise ValueError(f"{name} must have shape (n >= {min_points}, d), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return array


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not float(value).is_integer():
        raise ValueError(f"{name} must be a whole number, got {value!r}")
    value = int(value)
    if not minimum <= value <= MAX_POINTS:
        raise ValueError(f"{name} must lie in [{minimum}, {MAX_POINTS:,}], got {value}")
    return value


def _power_of_two_scale(*arrays) -> float:
    """A power of two ``s`` such that ``arrays * s`` have magnitudes near 1, or 1.0 when
    the largest magnitude is already within 2**±_SAFE_EXPONENT (then nothing changes)."""
    largest = max((float(np.max(np.abs(a))) if np.size(a) else 0.0) for a in arrays)
    if largest == 0.0:
        return 1.0
    exponent = int(np.frexp(largest)[1])
    if -_SAFE_EXPONENT <= exponent <= _SAFE_EXPONENT:
        return 1.0
    return float(np.ldexp(1.0, -exponent))


def _finite_result(value: float, what: str) -> float:
    if not np.isfinite(value):
        raise ValueError(f"{what} is too large for float64 (the coordinates are too far apart)")
    return value


# -- geometry of polylines -----------------------------------------------------
def arc_length(points) -> np.ndarray:
    """Cumulative arc length at each vertex of a polyline, shape (n,), from 0."""
    points = _as_points(points, "points")
    scale = _power_of_two_scale(points)
    steps = np.linalg.norm(np.diff(points * scale if scale != 1.0 else points, axis=0), axis=1)
    with np.errstate(over="ignore"):
        return np.concatenate([[0.0], np.cumsum(steps)]) / scale


def path_length(points) -> float:
    """Length of the polyline ``points`` (n, d), world units."""
    return float(arc_length(points)[-1])


def resample_evenly(points, n_points: int) -> np.ndarray:
    """``n_points`` points evenly spaced in arc length along a polyline.

    Args:
        points: polyline vertices, shape (m, d).
        n_points: number of output points (>= 2); the first and last vertices
            are kept exactly.

    Returns:
        array, shape (n_points, d). A polyline of zero length gives its first
        point repeated.
    """
    points = _as_points(points, "points")
    n_points = _count(n_points, "n_points", 2)
    scale = _power_of_two_scale(points)
    # arc length in units where the coordinates are near 1 when they are huge or tiny
    s = arc_length(points * scale) if scale != 1.0 else arc_length(points)
    if s[-1] <= 0:
        return np.repeat(points[:1], n_points, axis=0)
    # Repeated vertices give flat stretches of s; drop them so that s is
    # strictly increasing for np.interp.
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, points = s[keep], points[keep]
    targets = np.linspace(0.0, s[-1], n_points)
    out = np.stack([np.interp(targets, s, points[:, a]) for a in range(points.shape[1])], axis=1)
    out[0], out[-1] = points[0], points[-1]
    return out


def resample_by_arc_length(path, spacing: float, orientations=None):
    """Points (k, 3) every ``spacing`` metres of arc length along ``path`` (m, 3), ends included.

    By spacing; :func:`resample_evenly` gives a number of points instead.

    With ``orientations`` ((m, 4) unit quaternions w, x, y, z at the path's points), returns
    ``(points, orientations (k, 4))``, the orientations slerped at the same arc lengths."""
    path = np.asarray(path, dtype=float)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    moving = np.concatenate([[True], steps > 1e-12])
    path = path[moving]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    samples = np.zeros(1)
    if s[-1] > 0:
        samples = np.linspace(0.0, s[-1], max(int(np.floor(s[-1] / spacing)) + 1, 2))
    points = np.stack([np.interp(samples, s, path[:, a]) for a in range(path.shape[1])], axis=1) if s[-1] > 0 else path[:1]
    if orientations is None:
        return points
    return points, slerp_at(s, np.asarray(orientations, dtype=float)[moving], samples)


def resample_for_sea(demonstration, reproduction) -> tuple[np.ndarray, np.ndarray]:
    """The two sequences SEA pairs: both resampled evenly in arc length to the
    demonstration's number of points (first and last points kept).

    Args:
        demonstration: shape (n, d).
        reproduction: shape (m, d).

    Returns:
        (demonstration, reproduction) resampled, each shape (n, d).
    """
    demonstration = _as_points(demonstration, "demonstration", 2)
    reproduction = _as_points(reproduction, "reproduction")
    if demonstration.shape[1] != reproduction.shape[1]:
        raise ValueError(
            f"demonstration is {demonstration.shape[1]}-D but reproduction is {reproduction.shape[1]}-D"
        )
    n = demonstration.shape[0]
    return resample_evenly(demonstration, n), resample_evenly(reproduction, n)


# -- swept error area --------------------------------------------------------------
def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _triangle_area(a, b, c) -> np.ndarray:
    return 0.5 * np.abs(_cross(b - a, c - a))


def _proper_crossing(p, q, r, s):
    """Whether segments p-q and r-s cross at one interior point, and where.

    Returns (mask (k,), point (k, 2)); point is meaningful where mask is true.
    """
    d1, d2 = q - p, s - r
    denominator = _cross(d1, d2)
    safe = np.where(denominator == 0, 1.0, denominator)
    t = _cross(r - p, d2) / safe
    u = _cross(r - p, d1) / safe
    mask = (denominator != 0) & (t > 0) & (t < 1) & (u > 0) & (u < 1)
    return mask, p + t[:, None] * d1


def quadrilateral_areas(a, b, c, d) -> np.ndarray:
    """Area of each quadrilateral ``a -> b -> c -> d`` under the SEA area rule.

    A simple quadrilateral counts with its shoelace area. A crossed one
    (edges a-b and c-d cross, or edges b-c and d-a cross) is split at the
    crossing point X into two triangles whose areas add.

    Args:
        a, b, c, d: vertices, each shape (k, 2), in order around the quadrilateral.

    Returns:
        array, shape (k,), world units².
    """
    a, b, c, d = (np.asarray(v, dtype=float) for v in (a, b, c, d))
    if a.ndim != 2 or a.shape[1] != 2 or not (a.shape == b.shape == c.shape == d.shape):
        raise ValueError(f"quadrilateral vertices must be four (k, 2) arrays of one shape, got "
                         f"{a.shape}, {b.shape}, {c.shape}, {d.shape}")
    scale = _power_of_two_scale(a, b, c, d)
    if scale != 1.0:
        # two divisions: scale**2 may underflow where scale does not; an area beyond
        # float64 becomes inf here and is refused by the caller
        with np.errstate(over="ignore"):
            return quadrilateral_areas(a * scale, b * scale, c * scale, d * scale) / scale / scale
    shoelace = 0.5 * np.abs(_cross(a, b) + _cross(b, c) + _cross(c, d) + _cross(d, a))
    area = shoelace.copy()
    # a-b crossing c-d: the lobes are (a, X, d) and (X, b, c).
    crossed, x = _proper_crossing(a, b, c, d)
    if np.any(crossed):
        area[crossed] = _triangle_area(a[crossed], x[crossed], d[crossed]) + _triangle_area(
            x[crossed], b[crossed], c[crossed]
        )
    # b-c crossing d-a: the lobes are (a, b, X) and (X, c, d).
    crossed2, x2 = _proper_crossing(b, c, d, a)
    crossed2 &= ~crossed
    if np.any(crossed2):
        area[crossed2] = _triangle_area(a[crossed2], b[crossed2], x2[crossed2]) + _triangle_area(
            x2[crossed2], c[crossed2], d[crossed2]
        )
    return area


def swept_error_area(demonstration, paired_reproduction) -> float:
    """SEA between two 2-D point sequences already paired index by index.

    Args:
        demonstration: shape (n, 2).
        paired_reproduction: shape (n, 2); point k is paired with demonstration point k.

    Returns:
        Sum over k of the area of quadrilateral (d_k, d_{k+1}, r_{k+1}, r_k), world units².
    """
    demo = _as_points(demonstration, "demonstration", 2)
    repro = _as_points(paired_reproduction, "paired_reproduction", 2)
    if demo.shape != repro.shape or demo.shape[1] != 2:
        raise ValueError(
            f"SEA needs two (n, 2) arrays of one shape, got {demo.shape} and {repro.shape}"
        )
    area = float(np.sum(quadrilateral_areas(demo[:-1], demo[1:], repro[1:], repro[:-1])))
    return _finite_result(area, "the swept error area")


def sea(demonstration, reproduction) -> float:
    """Swept error area of a reproduction against a demonstration (module protocol).

    Args:
        demonstration: shape (n, 2), world units.
        reproduction: shape (m, 2), world units; any number of points.

    Returns:
        SEA, world units² (mm² for LASA); 0 for a demonstration against itself.
    """
    return swept_error_area(*resample_for_sea(demonstration, reproduction))


def sea_recorded(demonstration, reproduction) -> float:
    """SEA pairing the demonstration's recorded samples with the reproduction
    resampled evenly in arc length to their number (public LASA code's pairing).

    Args:
        demonstration: shape (n, 2), world units, in time order.
        reproduction: shape (m, 2), world units.

    Returns:
        world units²; not 0 for a demonstration against itself unless its
        samples are evenly spaced in arc length.
    """
    demonstration = _as_points(demonstration, "demonstration", 2)
    _, paired = resample_for_sea(demonstration, reproduction)
    return swept_error_area(demonstration, paired)


# -- velocity errors -------------------------------------------------------------------
def _positions_at(path: TimedPath, clock: np.ndarray) -> np.ndarray:
    """Positions of ``path`` at ``clock`` (relative to its start), held at the end."""
    t = path.times - path.times[0]
    if t[-1] <= 0:
        return np.repeat(path.positions[:1], clock.size, axis=0)
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, p = t[keep], path.positions[keep]
    return np.stack([np.interp(clock, t, p[:, a]) for a in range(p.shape[1])], axis=1)


def uniform_clock_velocities(path: TimedPath, step: float, end_time: float) -> np.ndarray:
    """Forward-difference velocities of ``path`` on the clock ``0, step, ..., >= end_time``.

    The path rests at its last position after it ends.

    Returns:
        array, shape (n_steps, d), world units/s.
    """
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"clock step must be positive, got {step}")
    steps = np.ceil(end_time / step - 1e-9)
    if not steps <= MAX_POINTS:
        raise ValueError(
            f"a clock of step {step:g} s to {end_time:g} s would have {steps:.3g} samples; at most "
            f"{MAX_POINTS:,} are allowed (the two durations are too far apart)"
        )
    n_steps = max(int(steps), 1)
    clock = np.arange(n_steps + 1) * step
    return np.diff(_positions_at(path, clock), axis=0) / step


def vrmse_time_aligned(demonstration: TimedPath, reproduction: TimedPath) -> float:
    """Time-aligned velocity RMS error (module protocol), world units/s."""
    if demonstration.positions.shape[1] != reproduction.positions.shape[1]:
        raise ValueError("demonstration and reproduction have different dimensions")
    if demonstration.times.size < 2 or demonstration.duration <= 0:
        raise ValueError("the demonstration needs at least two samples spanning positive time")
    step = demonstration.duration / (demonstration.times.size - 1)
    end_time = max(demonstration.duration, reproduction.duration)
    v_demo = uniform_clock_velocities(demonstration, step, end_time)
    v_repro = uniform_clock_velocities(reproduction, step, end_time)
    return float(np.sqrt(np.mean(np.sum((v_demo - v_repro) ** 2, axis=1))))


def vrmse_field(demonstration: TimedPath, field_velocities) -> float:
    """Velocity RMS error of a learned field at the demonstration's positions.

    Args:
        demonstration: the demonstration; its velocity is the central
            difference of positions over time (``np.gradient``).
        field_velocities: the method's velocity at each demonstration
            position, shape (n, d), world units/s.

    Returns:
        world units/s.
    """
    field_velocities = _as_points(field_velocities, "field_velocities")
    if demonstration.times.size < 2 or np.any(np.diff(demonstration.times) <= 0):
        raise ValueError("the demonstration needs at least two samples at increasing times for its velocity")
    if field_velocities.shape != demonstration.positions.shape:
        raise ValueError(
            f"field_velocities must have the demonstration's shape {demonstration.positions.shape}, "
            f"got {field_velocities.shape}"
        )
    v_demo = np.gradient(demonstration.positions, demonstration.times, axis=0)
    return float(np.sqrt(np.mean(np.sum((v_demo - field_velocities) ** 2, axis=1))))


# -- alignment distances ---------------------------------------------------------------
@njit(cache=True, inline="always")
def _point_distance(a, i, b, j):
    """Euclidean distance between a[i] and b[j]."""
    d = 0.0
    for k in range(a.shape[1]):
        diff = a[i, k] - b[j, k]
        d += diff * diff
    return np.sqrt(d)


@njit(cache=True)
def _dtw_kernel(a, b):
    n, m = a.shape[0], b.shape[0]
    previous = np.full(m + 1, np.inf)
    current = np.full(m + 1, np.inf)
    previous[0] = 0.0
    for i in range(n):
        current[0] = np.inf
        for j in range(m):
            d = _point_distance(a, i, b, j)
            best = previous[j]  # diagonal
            if previous[j + 1] < best:
                best = previous[j + 1]
            if current[j] < best:
                best = current[j]
            current[j + 1] = d + best
        previous, current = current, previous
    return previous[m]


@njit(cache=True)
def _frechet_kernel(a, b):
    n, m = a.shape[0], b.shape[0]
    previous = np.empty(m)
    current = np.empty(m)
    for i in range(n):
        for j in range(m):
            d = _point_distance(a, i, b, j)
            if i == 0 and j == 0:
                reach = d
            elif i == 0:
                reach = max(current[j - 1], d)
            elif j == 0:
                reach = max(previous[0], d)
            else:
                best = min(previous[j - 1], previous[j], current[j - 1])
                reach = max(best, d)
            current[j] = reach
        previous, current = current, previous
    return previous[m - 1]


def _pair(a, b, name_a: str, name_b: str):
    a = np.ascontiguousarray(_as_points(a, name_a))
    b = np.ascontiguousarray(_as_points(b, name_b))
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"{name_a} is {a.shape[1]}-D but {name_b} is {b.shape[1]}-D")
    return a, b


def _scaled_pair_measure(kernel, a, b, what: str) -> float:
    """``kernel(a, b)`` for a length measure, on coordinates scaled by a power of two when
    they are huge or tiny (exact in floating point), the result scaled back."""
    a, b = _pair(a, b, "a", "b")
    scale = _power_of_two_scale(a, b)
    if scale != 1.0:
        with np.errstate(over="ignore"):
            return _finite_result(float(kernel(a * scale, b * scale)) / scale, what)
    return float(kernel(a, b))


def dtw_distance(a, b) -> float:
    """Dynamic-time-warping cost between point sequences a (n, d) and b (m, d).

    Steps (i+1, j), (i, j+1), (i+1, j+1); cost is the Euclidean point
    distance; the result is the accumulated cost of the best alignment from
    (0, 0) to (n-1, m-1), world units.
    """
    return _scaled_pair_measure(_dtw_kernel, a, b, "the DTW cost")


def frechet_distance(a, b) -> float:
    """Discrete Fréchet distance between point sequences a (n, d) and b (m, d), world units."""
    return _scaled_pair_measure(_frechet_kernel, a, b, "the Fréchet distance")


def final_distance(positions, goal) -> float:
    """Distance from the last point of ``positions`` (n, d) to ``goal`` (d,)."""
    positions = _as_points(positions, "positions")
    goal = np.asarray(goal, dtype=float).reshape(-1)
    if goal.shape[0] != positions.shape[1]:
        raise ValueError(f"goal has {goal.shape[0]} coordinates, positions have {positions.shape[1]}")
    return float(np.linalg.norm(positions[-1] - goal))


# -- one row of the benchmark table ------------------------------------------------------
METRIC_NAMES = (
    "sea",
    "sea_recorded",
    "vrmse",
    "vrmse_field",
    "dtw",
    "frechet",
    "final_distance",
    "path_length",
    "duration",
    "demo_path_length",
    "demo_duration",
    "kappa",
)
"""Columns written by :func:`reproduction_metrics`, in order."""


def reproduction_metrics(
    demonstration: TimedPath,
    reproduction: TimedPath,
    goal,
    field_velocities=None,
    kappa: float | None = None,
) -> dict[str, float]:
    """Every metric of one reproduction against one demonstration.

    Args:
        demonstration: the demonstration (2-D).
        reproduction: the method's trajectory from the demonstration's start.
        goal: the goal the reproduction should reach, shape (2,).
        field_velocities: the method's field at the demonstration positions,
            shape (n, 2) world units/s, or None for methods without a field
            (``vrmse_field`` is then NaN).
        kappa: κ of the path (FML), passed through; NaN when None.

    Returns:
        dict keyed by :data:`METRIC_NAMES`: sea and sea_recorded (units²), vrmse and
        vrmse_field (units/s), dtw, frechet, final_distance, path_length,
        demo_path_length (units), duration, demo_duration (s), kappa.
    """
    demo_even, paired = resample_for_sea(demonstration.positions, reproduction.positions)
    return {
        "sea": swept_error_area(demo_even, paired),
        "sea_recorded": swept_error_area(demonstration.positions, paired),
        "vrmse": vrmse_time_aligned(demonstration, reproduction),
        "vrmse_field": (
            float("nan") if field_velocities is None else vrmse_field(demonstration, field_velocities)
        ),
        "dtw": dtw_distance(demo_even, paired),
        "frechet": frechet_distance(demo_even, paired),
        "final_distance": final_distance(reproduction.positions, goal),
        "path_length": path_length(reproduction.positions),
        "duration": reproduction.duration,
        "demo_path_length": path_length(demonstration.positions),
        "demo_duration": demonstration.duration,
        "kappa": float("nan") if kappa is None else float(kappa),
    }
