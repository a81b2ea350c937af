r"""Tool orientation along a planned path, from the orientations of the experience near it.

FML as the paper writes it learns positions only: the speed map, and so every path, is a
function of where the demonstrations went. A demonstration recorded with the tool's full
pose also says how the tool was turned at each of its positions, and this module carries
that over to a planned path, position by position (an extension of the paper's method):

1. :func:`experienced_orientations` — each path point takes the ``neighbours`` experience
   samples nearest to it (a :class:`scipy.spatial.cKDTree` query, as the direction-aware
   learner's tangent field does) that lie within ``radius``, and averages their orientations
   on SO(3) with Gaussian weights of their distance (:meth:`Rotation.mean
   <scipy.spatial.transform.Rotation.mean>`, the weighted quaternion mean of Markley et al.:
   the principal eigenvector of :math:`\sum_k w_k q_k q_k^\top`, which does not depend on the
   sign of any :math:`q_k`).
2. :func:`fill_outside_experience` — a point with no sample within ``radius`` lies outside all
   experience; there the orientation is interpolated (slerp, by arc length) between the
   nearest experienced orientations along the path before and after it, or the start and goal
   orientations where the path begins or ends outside experience.
3. :func:`smooth_along` — a Gaussian window over arc length (weighted means again), so the
   orientation does not jitter where the set of nearest samples changes.
4. :func:`blend_ends` — within ``blend`` of the path's ends the orientation turns (slerp, with
   a smooth ramp) to the start orientation (the tool's, if given) and to the goal orientation
   (given, or the mean of the demonstrations' final orientations), which it takes exactly at
   the ends.

:func:`orientations_along` runs the four steps.

Conventions: orientations are unit quaternions ``(w, x, y, z)`` (Drake's order, and the
demonstration files'), arrays ``(n, 4)``; a quaternion and its negative are the same
orientation and are treated alike everywhere (the results do not change when any input
quaternion's sign is flipped). Outputs are normalised with consistent signs: the first has
``w >= 0`` and each has a non-negative dot product with the one before. Positions are
``(n, d)`` in world units, arc lengths and lengths in world units. A path point's orientation
depends on positions only: a tool turning on the spot (a demonstration's samples at one
position with several orientations) averages to one orientation there.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation, Slerp

from fml_drake._checks import real_array

__all__ = [
    "angles_between",
    "as_quaternions",
    "blend_ends",
    "check_orientations",
    "consistent_signs",
    "experienced_orientations",
    "fill_outside_experience",
    "mean_orientation",
    "orientations_along",
    "sample_set",
    "slerp_at",
    "smooth_along",
]

# (rows x window) elements per chunk of the smoothing window, so memory stays bounded
_WINDOW_CHUNK_ELEMENTS = 1 << 20


def as_quaternions(values, name: str = "orientations", count: int | None = None) -> np.ndarray:
    """Validate unit quaternions ``(w, x, y, z)``: returns a normalised ``(n, 4)`` float copy.

    One quaternion may be given as ``(4,)``. Raises ValueError for another shape, ``count``
    rows expected and not given, non-finite values or a zero quaternion.
    """
    array = real_array(values, name, "an array of quaternions (w, x, y, z)", copy=True)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 4 or len(array) == 0:
        raise ValueError(f"{name} must have shape (n >= 1, 4), quaternions (w, x, y, z), got {np.shape(values)}")
    if count is not None and len(array) != count:
        raise ValueError(f"{name} has {len(array)} quaternions for {count} points")
    norms = np.linalg.norm(array, axis=1)
    if not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
        bad = np.flatnonzero(~(np.isfinite(norms) & (norms >= 1e-12)))
        raise ValueError(f"{name} holds non-finite or zero quaternions (rows {bad[:5].tolist()})")
    return array / norms[:, None]


def check_orientations(orientations, paths, kind: str = "orientations") -> list:
    """Validate one ``(n_i, 4)`` quaternion array (or None) per path; returns normalised copies.

    Args:
        orientations: None (no path has orientations), or a sequence with one entry per path.
        paths: the (n_i, d) paths they belong to.

    Raises:
        TypeError: ``orientations`` is not a sequence.
        ValueError: another count, or an entry that is not ``(n_i, 4)`` valid quaternions.
    """
    if orientations is None:
        return [None] * len(paths)
    if isinstance(orientations, (str, bytes)) or not hasattr(orientations, "__len__"):
        raise TypeError(f"{kind} must be a sequence of (n_i, 4) arrays, got {type(orientations).__name__}")
    if len(orientations) != len(paths):
        raise ValueError(f"{kind} has {len(orientations)} entries for {len(paths)} paths")
    return [None if q is None else as_quaternions(q, f"{kind} {i}", count=len(path))
            for i, (q, path) in enumerate(zip(orientations, paths))]


def _rotations(quaternions) -> Rotation:
    return Rotation.from_quat(np.asarray(quaternions, dtype=float), scalar_first=True)


def consistent_signs(quaternions) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) of the same orientations, the first with ``w >= 0``
    and each with a non-negative dot product with the one before (no sign jumps along a sequence)."""
    return _consistent(_rotations(as_quaternions(quaternions)))


def _consistent(rotations: Rotation) -> np.ndarray:
    q = np.atleast_2d(rotations.as_quat(canonical=True, scalar_first=True))
    flips = np.concatenate([[1.0], np.where(np.sum(q[1:] * q[:-1], axis=1) < 0.0, -1.0, 1.0)])
    return q * np.cumprod(flips)[:, None]


def angles_between(a, b) -> np.ndarray:
    """Angles (rad, in [0, pi]) between orientations ``a`` and ``b`` ((n, 4) each, or one (4,))."""
    relative = _rotations(as_quaternions(a, "a")).inv() * _rotations(as_quaternions(b, "b"))
    return np.atleast_1d(relative.magnitude())


def mean_orientation(quaternions, weights=None) -> np.ndarray:
    """(4,) the weighted mean orientation of ``quaternions`` (n, 4) on SO(3), ``w >= 0``."""
    rotations = _rotations(as_quaternions(quaternions))
    return _consistent(rotations.mean(weights=weights))[0]


def _arc_length(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def experienced_orientations(points, samples, sample_orientations, *, radius: float, neighbours: int = 16):
    """The experience's orientation at each point, and whether the point lies in experience.

    Args:
        points: (m, d) query points.
        samples: (n, d) positions of the experience samples that carry an orientation.
        sample_orientations: (n, 4) their quaternions.
        radius: samples further than this (world units) do not count; the Gaussian weight of a
            sample at distance r is ``exp(-2 (r / radius)^2)`` (standard deviation radius / 2).
        neighbours: most samples averaged per point.

    Returns:
        ``(quaternions (m, 4), inside (m,) bool)``: where ``inside``, the weighted mean of the
        samples within ``radius``; elsewhere the orientation of the nearest sample.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    samples = np.asarray(samples, dtype=float)
    quaternions = as_quaternions(sample_orientations, "sample_orientations", count=len(samples))
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive and finite, got {radius}")
    k = int(min(max(int(neighbours), 1), len(samples)))
    tree = cKDTree(samples)
    distances, nearest = tree.query(points, k=k, distance_upper_bound=radius)
    distances, nearest = distances.reshape(len(points), k), nearest.reshape(len(points), k)
    found = nearest < len(samples)
    inside = found[:, 0]
    weights = np.where(found, np.exp(-2.0 * (np.where(found, distances, 0.0) / radius) ** 2), 0.0)
    out = np.zeros((len(points), 4))
    if inside.any():
        neighbourhood = _rotations(quaternions[np.where(found, nearest, 0)[inside]])
        out[inside] = neighbourhood.mean(weights=weights[inside], axis=1).as_quat(scalar_first=True)
    if not inside.all():
        _, closest = tree.query(points[~inside], k=1)
        out[~inside] = quaternions[closest]
    return _consistent(_rotations(out)), inside


def slerp_at(arc, quaternions, at) -> np.ndarray:
    """Orientations (k, 4) at arc lengths ``at`` (k,), slerped between the key orientations
    ``quaternions`` (m, 4) at non-decreasing arc lengths ``arc`` (m,); a key at the same arc
    length as the one before it is dropped, and ``at`` is clipped to the keys' range."""
    arc = np.asarray(arc, dtype=float)
    quaternions = as_quaternions(quaternions, "quaternions", count=len(arc))
    at = np.atleast_1d(np.asarray(at, dtype=float))
    distinct = np.concatenate([[True], np.diff(arc) > 0])
    arc, quaternions = arc[distinct], quaternions[distinct]
    if len(arc) == 1:
        return _consistent(_rotations(np.repeat(quaternions, len(at), axis=0)))
    return _consistent(Slerp(arc, _rotations(quaternions))(np.clip(at, arc[0], arc[-1])))


def fill_outside_experience(arc, quaternions, inside, *, start=None, goal=None) -> np.ndarray:
    """Orientations (m, 4) with the points outside experience interpolated along the path.

    A point outside experience takes the slerp (by arc length ``arc``, (m,)) between the nearest
    points in experience before and after it on the path; before the first one, from ``start``
    (given, (4,)) at the path's first point, and after the last one, to ``goal`` at its last
    point. Without ``start`` / ``goal`` (or with no point in experience at all) the path's
    own first / last ``quaternions`` stand in for them.
    """
    arc = np.asarray(arc, dtype=float)
    quaternions = as_quaternions(quaternions, "quaternions", count=len(arc))
    inside = np.asarray(inside, dtype=bool)
    if inside.all():
        return _consistent(_rotations(quaternions))
    keys, values = list(np.flatnonzero(inside)), [quaternions[i] for i in np.flatnonzero(inside)]
    if not inside[0]:
        keys.insert(0, 0)
        values.insert(0, quaternions[0] if start is None else as_quaternions(start, "start")[0])
    if not inside[-1] and len(arc) > 1:
        keys.append(len(arc) - 1)
        values.append(quaternions[-1] if goal is None else as_quaternions(goal, "goal")[0])
    out = quaternions.copy()
    out[~inside] = slerp_at(arc[keys], values, arc[~inside])
    return _consistent(_rotations(out))


def smooth_along(arc, quaternions, sigma: float) -> np.ndarray:
    """Orientations (m, 4) averaged over a Gaussian window of standard deviation ``sigma``
    (world units of arc length, (m,) ``arc``), cut at 3 sigma; ``sigma = 0`` returns them as they are."""
    arc = np.asarray(arc, dtype=float)
    quaternions = as_quaternions(quaternions, "quaternions", count=len(arc))
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite length >= 0, got {sigma}")
    if sigma == 0 or len(arc) < 2:
        return _consistent(_rotations(quaternions))
    lo = np.searchsorted(arc, arc - 3 * sigma, side="left")
    hi = np.searchsorted(arc, arc + 3 * sigma, side="right")
    width = int(np.max(hi - lo))
    out = np.zeros_like(quaternions)
    rows = max(1, _WINDOW_CHUNK_ELEMENTS // width)
    for first in range(0, len(arc), rows):
        part = np.arange(first, min(first + rows, len(arc)))
        window = lo[part, None] + np.arange(width)[None, :]
        valid = window < hi[part, None]
        window = np.where(valid, window, part[:, None])
        weights = np.where(valid, np.exp(-0.5 * ((arc[window] - arc[part, None]) / sigma) ** 2), 0.0)
        out[part] = _rotations(quaternions[window]).mean(weights=weights, axis=1).as_quat(scalar_first=True)
    return _consistent(_rotations(out))


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _turn_towards(rotations: Rotation, target: Rotation, fraction: np.ndarray) -> Rotation:
    """Each rotation turned ``fraction`` (0..1) of the way to ``target`` along the shortest arc (slerp)."""
    return rotations * Rotation.from_rotvec((rotations.inv() * target).as_rotvec() * fraction[:, None])


def blend_ends(arc, quaternions, *, blend: float, start=None, goal=None) -> np.ndarray:
    """Orientations (m, 4) turned to ``start`` over the first ``blend`` of arc length and to ``goal``
    over the last (a smooth ramp, 3u² - 2u³, of the slerp fraction); ``start`` / ``goal`` ((4,) or
    None: no blend at that end) are taken exactly at the ends (a path of one point keeps
    ``start``). On a path shorter than ``2 blend`` each end blends over half the path."""
    arc = np.asarray(arc, dtype=float)
    rotations = _rotations(as_quaternions(quaternions, "quaternions", count=len(arc)))
    if not (np.isfinite(blend) and blend >= 0):
        raise ValueError(f"blend must be a finite length >= 0, got {blend}")
    length = float(arc[-1] - arc[0])
    reach = min(blend, 0.5 * length)
    first, last = np.zeros(len(arc)), np.zeros(len(arc))
    first[0], last[-1] = 1.0, 1.0
    if start is not None:
        fraction = first if reach <= 0 else 1.0 - _smoothstep((arc - arc[0]) / reach)
        rotations = _turn_towards(rotations, _rotations(as_quaternions(start, "start")), fraction)
    if goal is not None:
        fraction = last if reach <= 0 else _smoothstep((arc - (arc[-1] - reach)) / reach)
        if start is not None and len(arc) == 1:
            fraction = np.zeros(1)  # a path of one point starts, and so stays, where the tool is
        rotations = _turn_towards(rotations, _rotations(as_quaternions(goal, "goal")), fraction)
    return _consistent(rotations)


def orientations_along(path, samples, sample_orientations, *, radius: float, neighbours: int = 16,
                       smoothing: float = 0.0, blend: float = 0.0, start=None, goal=None) -> np.ndarray:
    r"""The tool orientation at each point of a path, from the experience near it (module docstring).

    Parameters
    ----------
    path : array, shape (m, d)
        The path's points in order, world units (m >= 1).
    samples : array, shape (n, d)
        Positions of the experience samples carrying an orientation.
    sample_orientations : array, shape (n, 4)
        Their quaternions (w, x, y, z).
    radius : float
        A point further than this from every sample lies outside experience (world units);
        also the width of the Gaussian distance weights (standard deviation ``radius / 2``).
    neighbours : int
        Most samples averaged per point.
    smoothing : float
        Standard deviation of the Gaussian window along the path, world units of arc length.
    blend : float
        Arc length over which the orientation turns to ``start`` / ``goal`` at the ends.
    start, goal : array, shape (4,), optional
        Orientation at the path's first / last point (None: the experience's there).

    Returns
    -------
    quaternions : array, shape (m, 4)
        Unit quaternions (w, x, y, z) with consistent signs.
    """
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if path.ndim != 2 or len(path) == 0 or not np.all(np.isfinite(path)):
        raise ValueError(f"path must be a finite (m >= 1, d) array, got shape {np.shape(path)}")
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    if samples.ndim != 2 or samples.shape[1] != path.shape[1] or len(samples) == 0:
        raise ValueError(f"samples must be a (n >= 1, {path.shape[1]}) array, got shape {np.shape(samples)}")
    start = None if start is None else as_quaternions(start, "start", count=1)
    goal = None if goal is None else as_quaternions(goal, "goal", count=1)
    arc = _arc_length(path)
    quaternions, inside = experienced_orientations(path, samples, sample_orientations, radius=radius,
                                                   neighbours=neighbours)
    quaternions = fill_outside_experience(arc, quaternions, inside, start=start, goal=goal)
    quaternions = smooth_along(arc, quaternions, smoothing)
    return blend_ends(arc, quaternions, blend=blend, start=start, goal=goal)


def sample_set(paths: Sequence[np.ndarray], orientations: Sequence) -> tuple[np.ndarray, np.ndarray]:
    """The positions (n, d) and quaternions (n, 4) of every path that carries orientations."""
    kept = [(p, q) for p, q in zip(paths, orientations) if q is not None]
    if not kept:
        raise ValueError("no learned path carries orientations: learn(..., orientations=) to reproduce them")
    return np.concatenate([p for p, _ in kept]), np.concatenate([q for _, q in kept])
