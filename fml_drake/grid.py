"""An axis-aligned box of cells in world units.

Cell ``i`` along an axis covers ``[lower + i*h, lower + (i+1)*h)`` and has its
centre at ``lower + (i + 0.5)*h`` (``h`` is ``resolution``). The *continuous
index* of a world point is ``(x - lower)/h - 0.5``: cell centres sit on whole
numbers, so multilinear interpolation of a cell array at a continuous index is
exact at the centres. Arrays of points are ``(n_points, n_dims)``; cell arrays
index as ``[i, j(, k)]`` along x, y(, z).
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from fml_drake._checks import real_array
from fml_drake._jit import njit


MAX_GRID_CELLS = 100_000_000
"""Most cells a grid may have: the learner keeps about 50 bytes per cell."""


def as_points(points, ndim: int, name: str = "points", allow_empty: bool = False) -> np.ndarray:
    """Validate ``points`` as a finite ``(n, ndim)`` float array (one point may be ``(ndim,)``).

    An empty input is refused unless ``allow_empty`` (then it gives shape ``(0, ndim)``).
    """
    array = real_array(points, name, f"an array of numbers of shape (n, {ndim})")
    if array.size == 0:
        if allow_empty:
            return np.zeros((0, ndim))
        raise ValueError(f"{name} is empty")
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != ndim:
        raise ValueError(
            f"{name} must have shape (n, {ndim}) for this {ndim}-D grid, got {np.shape(points)}"
        )
    if not np.all(np.isfinite(array)):
        bad = np.flatnonzero(~np.all(np.isfinite(array), axis=1))
        raise ValueError(f"{name} contains NaN or infinite values (rows {bad[:5].tolist()})")
    return array


@dataclass(frozen=True, eq=False)
class Grid:
    """A regular grid of cubic cells over the box ``[lower, upper]``.

    Args:
        lower: corner of the box with the smallest coordinates, world units, shape (d,).
        upper: opposite corner, shape (d,). ``upper - lower`` is rounded to a whole
            number of cells (the box grows by less than half a cell where needed).
        resolution: cell edge length in world units.
    """

    lower: np.ndarray
    upper: np.ndarray
    resolution: float

    def __init__(self, lower, upper, resolution: float):
        try:
            if np.iscomplexobj(lower) or np.iscomplexobj(upper):
                raise TypeError("complex values")
            lower = np.asarray(lower, dtype=float).reshape(-1)
            upper = np.asarray(upper, dtype=float).reshape(-1)
        except (TypeError, ValueError) as error:
            raise ValueError(f"grid bounds must be vectors of numbers ({error})") from None
        if lower.shape != upper.shape or lower.size == 0:
            raise ValueError(f"lower {lower.shape} and upper {upper.shape} must be vectors of one length")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError("grid bounds contain NaN or infinite values")
        if isinstance(resolution, (str, bytes, bool, complex)) or not np.isscalar(resolution) or np.iscomplexobj(resolution):
            raise ValueError(f"resolution must be a positive number, got {resolution!r}")
        try:
            resolution = float(resolution)
        except (TypeError, ValueError):
            raise ValueError(f"resolution must be a positive number, got {resolution!r}") from None
        if not np.isfinite(resolution) or resolution <= 0:
            raise ValueError(f"resolution must be a positive number, got {resolution}")
        if np.any(upper <= lower):
            raise ValueError(f"upper {upper.tolist()} must exceed lower {lower.tolist()} on every axis")
        narrow = np.flatnonzero(upper - lower < resolution * (1.0 - 1e-9))
        if narrow.size:
            axis = int(narrow[0])
            raise ValueError(f"the grid's box spans {upper[axis] - lower[axis]:g} along axis {axis}, less than one cell "
                             f"of {resolution:g}: it would be widened to a whole cell (use a finer resolution)")
        with np.errstate(over="ignore"):
            exact = np.maximum(np.round((upper - lower) / resolution), 1.0)
            cells = float(np.prod(exact)) if np.all(np.isfinite(exact)) else np.inf
        if not cells <= MAX_GRID_CELLS:
            raise ValueError(
                f"a grid of cells {resolution:g} wide over {(upper - lower).tolist()} would have {cells:.3g} cells; "
                f"at most {MAX_GRID_CELLS:,} are supported (use a coarser resolution)"
            )
        counts = exact.astype(int)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", lower + counts * resolution)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "_shape", tuple(int(c) for c in counts))

    # -- geometry ---------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self._shape

    @property
    def ndim(self) -> int:
        return len(self._shape)

    @property
    def size(self) -> int:
        return int(np.prod(self._shape))

    def axes(self) -> list[np.ndarray]:
        """World coordinates of the cell centres along each axis."""
        return [self.lower[a] + (np.arange(n) + 0.5) * self.resolution for a, n in enumerate(self.shape)]

    def cell_centers(self) -> np.ndarray:
        """World coordinates of every cell centre, shape ``grid.shape + (d,)``."""
        return np.stack(np.meshgrid(*self.axes(), indexing="ij"), axis=-1)

    def to_index(self, points) -> np.ndarray:
        """Continuous (sub-cell) index of world points, shape (n, d); centres are whole numbers."""
        points = as_points(points, self.ndim)
        return (points - self.lower) / self.resolution - 0.5

    def to_world(self, index) -> np.ndarray:
        """World coordinates of continuous indices, shape (n, d)."""
        index = as_points(index, self.ndim, "index")
        return self.lower + (index + 0.5) * self.resolution

    def centres_of(self, flat) -> np.ndarray:
        """World coordinates of the centres of the cells with flat (C-order) indices ``flat``, (n, d)."""
        flat = np.asarray(flat, dtype=np.int64).reshape(-1)
        return self.to_world(np.stack(np.unravel_index(flat, self.shape), axis=1).astype(float))

    def contains(self, points) -> np.ndarray:
        """Whether each point lies inside the box (bounds included), shape (n,)."""
        points = as_points(points, self.ndim)
        tolerance = 1e-9 * self.resolution
        return np.all((points >= self.lower - tolerance) & (points <= self.upper + tolerance), axis=1)

    def check_inside(self, points, name: str = "points") -> np.ndarray:
        """Validate points and raise ``ValueError`` naming any outside the box."""
        points = as_points(points, self.ndim, name)
        inside = self.contains(points)
        if not np.all(inside):
            row = int(np.flatnonzero(~inside)[0])
            raise ValueError(
                f"{name} row {row} {points[row].tolist()} lies outside the grid "
                f"[{self.lower.tolist()}, {self.upper.tolist()}]"
            )
        return points

    def cell_of(self, points) -> np.ndarray:
        """Integer index of the cell holding each point, shape (n, d) (clipped to the grid)."""
        index = np.floor((as_points(points, self.ndim) - self.lower) / self.resolution).astype(np.int64)
        return np.clip(index, 0, np.asarray(self.shape) - 1)

    def check_shape(self, array, name: str) -> np.ndarray:
        """Validate a cell array against ``grid.shape``."""
        array = np.asarray(array)
        if array.shape != self.shape:
            raise ValueError(f"{name} must have the grid's shape {self.shape}, got {array.shape}")
        return array

    # -- rasterisation ------------------------------------------------------------
    def rasterize(self, polyline, out: np.ndarray | None = None) -> np.ndarray:
        """Mark every cell that the polyline's segments pass through.

        Each segment is walked cell by cell (an Amanatides-Woo traversal), so
        consecutive samples far apart leave no gap. Points must lie inside the box.

        Args:
            polyline: vertices, shape (n, d), world units; one vertex marks one cell.
            out: optional bool array of ``grid.shape`` to mark into.

        Returns:
            bool array of ``grid.shape``.
        """
        points = self.check_inside(polyline, "polyline")
        if out is None:
            out = np.zeros(self.shape, dtype=bool)
        cells = self.segment_cells(points)
        out[tuple(cells.T)] = True
        return out

    def segment_cells(self, points: np.ndarray) -> np.ndarray:
        """Integer indices (m, d) of all cells crossed by the polyline ``points`` (world units), in order."""
        scaled = np.ascontiguousarray((np.asarray(points, dtype=float) - self.lower) / self.resolution)
        upper_index = np.asarray(self.shape, dtype=np.int64) - 1
        cells = np.clip(np.floor(scaled), 0, upper_index).astype(np.int64)
        # each segment crosses at most one boundary per cell step along each axis
        bound = int(np.abs(np.diff(cells, axis=0)).sum()) + len(points) * (self.ndim + 1) + 1
        out = np.empty((bound, self.ndim), dtype=np.int64)
        count = _traverse_polyline(scaled, upper_index, out)
        return out[:count]


@njit(cache=True)
def _traverse_polyline(points, upper_index, out):
    """Amanatides-Woo walk through the cells (cell i spans [i, i+1)) of every segment."""
    ndim = points.shape[1]
    cell = np.empty(ndim, dtype=np.int64)
    end = np.empty(ndim, dtype=np.int64)
    step = np.empty(ndim, dtype=np.int64)
    t_max = np.empty(ndim)
    t_delta = np.empty(ndim)
    for axis in range(ndim):
        out[0, axis] = min(max(int(math.floor(points[0, axis])), 0), upper_index[axis])
    count = 1
    for s in range(points.shape[0] - 1):
        for axis in range(ndim):
            a = points[s, axis]
            b = points[s + 1, axis]
            cell[axis] = min(max(int(math.floor(a)), 0), upper_index[axis])
            end[axis] = min(max(int(math.floor(b)), 0), upper_index[axis])
            delta = b - a
            if delta > 0:
                step[axis] = 1
                t_delta[axis] = 1.0 / delta
                t_max[axis] = (cell[axis] + 1 - a) * t_delta[axis]
            elif delta < 0:
                step[axis] = -1
                t_delta[axis] = -1.0 / delta
                t_max[axis] = (a - cell[axis]) * t_delta[axis]
            else:
                step[axis] = 0
                t_delta[axis] = np.inf
                t_max[axis] = np.inf
        while True:
            done = True
            for axis in range(ndim):
                if cell[axis] != end[axis]:
                    done = False
            if done:
                break
            axis = 0
            for other in range(1, ndim):
                if t_max[other] < t_max[axis]:
                    axis = other
            if t_max[axis] > 1.0:
                break
            cell[axis] = min(max(cell[axis] + step[axis], 0), upper_index[axis])
            t_max[axis] += t_delta[axis]
            for a2 in range(ndim):
                out[count, a2] = cell[a2]
            count += 1
    return count
