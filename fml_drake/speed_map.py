"""The learned speed map F and the maps it is made of (Algorithm 1, steps 1-5), updated exactly and locally.

A :class:`SpeedMap` holds, over the learner's grid:

1. ``painted`` — every cell a learned path's segments cross;
2. ``tube`` — the painted cells dilated by a disc (2-D) or ball (3-D) of radius ``aoi``
   cells (exact Euclidean distance between cell centres);
3. ``depth`` — D, inside the tube the distance in cells to the nearest cell outside it
   (0 outside);
4. the obstacles and their FM² field ``F_o = min(distance / obstacle_aoi, 1)``;
5. ``speed`` — ``F = sat + (1 - sat) min(D / D_ref, 1)``, then Eq. 7 near the obstacles.

Every distance transform runs only over the box where it can matter: the tube and D over
the painted cells' bounding box widened by ``aoi + 1`` cells (a ring of cells outside the
tube, which holds the nearest outside cell of every tube cell), the obstacle field over
the obstacles' box widened by ``obstacle_aoi + 1`` (``F_o`` is 1 beyond). The results are
those of transforms over the whole grid, bit for bit (the nearest cell of the set lies
in the box; the transform's squared distances are exact integers).

Adding a path (:meth:`SpeedMap.path_update`) recomputes the tube and D only in the box
the new tube can influence, and adding obstacles (:meth:`SpeedMap.obstacle_update`) the
obstacle field only within ``obstacle_aoi`` of the new cells (the distance to a union of
cell sets is the smaller of the distances to each), and F only where either changed: the
map equals the map of learning everything at once, bit for bit (tested).

Updates are computed first (:meth:`path_update`, :meth:`obstacle_update`, which change
nothing and may raise) and applied after (:meth:`apply`, which cannot fail). They write
into the arrays in place; an array handed out as a view (:meth:`view`) is copied first,
so a view never changes after it was handed out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fml_drake.fm2 import apply_obstacles
from fml_drake.waves import distance_from

Box = tuple  # of slices, one per axis


def _box(lo, hi) -> Box:
    return tuple(slice(int(a), int(b)) for a, b in zip(lo, hi))


def _bounds(mask: np.ndarray):
    """(lo, hi) of the True cells' bounding box (hi exclusive), or None."""
    lo, hi = [], []
    for axis in range(mask.ndim):
        other = tuple(a for a in range(mask.ndim) if a != axis)
        hit = np.flatnonzero(mask.any(axis=other) if other else mask)
        if hit.size == 0:
            return None
        lo.append(hit[0])
        hi.append(hit[-1] + 1)
    return np.array(lo), np.array(hi)


def _widen(bounds, pad: int, shape) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = bounds
    return np.maximum(lo - pad, 0), np.minimum(hi + pad, np.asarray(shape))


def _union(a, b):
    if a is None:
        return b
    if b is None:
        return a
    return np.minimum(a[0], b[0]), np.maximum(a[1], b[1])


@dataclass
class ObstacleField:
    """``F_o`` over ``box`` (``values``); 1 everywhere else."""

    bounds: tuple  # (lo, hi)
    values: np.ndarray

    @property
    def box(self) -> Box:
        return _box(*self.bounds)

    def over(self, bounds):
        """``F_o`` over the box ``bounds`` (an array of that box's shape), or None if it is 1 there."""
        lo = np.maximum(bounds[0], self.bounds[0])
        hi = np.minimum(bounds[1], self.bounds[1])
        if np.any(lo >= hi):
            return None
        out = np.ones(tuple(bounds[1] - bounds[0]))
        out[_box(lo - bounds[0], hi - bounds[0])] = self.values[_box(lo - self.bounds[0], hi - self.bounds[0])]
        return out


@dataclass
class _Update:
    """What an update writes: new values of arrays over boxes, and the scalars."""

    writes: list  # (array name, bounds, values)
    depth_max: float
    scale: float
    tube_bounds: tuple | None
    field: ObstacleField | None
    obstacles: np.ndarray | None = None  # a new obstacle array (replaces the old one)


class SpeedMap:
    """F and the maps it is made of, for one grid and one set of map parameters.

    Args:
        shape: the grid's shape.
        sat, aoi, depth_scale, obstacle_aoi: the learner's parameters
            (:class:`fml_drake.config.FmlConfig`; ``obstacle_aoi`` resolved).
        obstacles: bool array of ``shape`` or None.

    The map starts without experience; :meth:`relearned` makes one from paths.
    """

    def __init__(self, shape, *, sat: float, aoi: float, depth_scale: str, obstacle_aoi: float, obstacles=None):
        self.shape = tuple(shape)
        self.sat = float(sat)
        self.aoi = float(aoi)
        self.depth_scale = depth_scale
        self.obstacle_aoi = float(obstacle_aoi)
        self.painted = np.zeros(self.shape, dtype=bool)
        self.tube = np.zeros(self.shape, dtype=bool)
        self.depth = np.zeros(self.shape, dtype=np.float32)  # D, cells
        self.depth_max = 0.0
        self.tube_bounds = None  # the tube's bounding box (lo, hi), None without a tube
        self.obstacles = np.zeros(self.shape, dtype=bool) if obstacles is None else np.asarray(obstacles, bool)
        self.field = self._field(self.obstacles)
        self.scale = self._scale(0.0)
        self.speed = np.full(self.shape, self.sat)
        self._apply_field(self.speed, self.field, None)
        self._shared: set = set()

    # -- views -------------------------------------------------------------------------------
    def view(self, name: str) -> np.ndarray:
        """A read-only view of ``speed``, ``tube`` or ``obstacles``; later updates copy the array first."""
        self._shared.add(name)
        view = getattr(self, name).view()
        view.flags.writeable = False
        return view

    # -- from scratch --------------------------------------------------------------------------
    def relearned(self, painted: np.ndarray, obstacles: np.ndarray) -> "SpeedMap":
        """A new map (this one unchanged) from the painted cells of every path and an obstacle array."""
        new = SpeedMap.__new__(SpeedMap)
        new.shape, new.sat, new.aoi = self.shape, self.sat, self.aoi
        new.depth_scale, new.obstacle_aoi = self.depth_scale, self.obstacle_aoi
        new._shared = set()
        new.painted = painted
        new.tube = np.zeros(self.shape, dtype=bool)
        new.depth = np.zeros(self.shape, dtype=np.float32)
        new.depth_max = 0.0
        new.tube_bounds = None
        painted_bounds = _bounds(painted)
        if painted_bounds is not None:
            bounds = _widen(painted_bounds, self._reach(), self.shape)
            box = _box(*bounds)
            tube = distance_from(painted[box]) <= self.aoi
            new.tube[box] = tube
            local = _bounds(tube)
            new.tube_bounds = (local[0] + bounds[0], local[1] + bounds[0])
            depth = _depth(tube, cropped=not _whole(bounds, self.shape))
            new.depth[box] = depth
            new.depth_max = float(depth.max())
        new.obstacles = np.asarray(obstacles, dtype=bool)
        same = new.obstacles is self.obstacles or np.array_equal(new.obstacles, self.obstacles)
        new.field = self.field if same else self._field(new.obstacles)
        new.scale = new._scale(new.depth_max)
        new.speed = new._full_speed()
        return new

    # -- updates ---------------------------------------------------------------------------------
    def path_update(self, new_cells: np.ndarray) -> _Update | None:
        """The update that paints the cells ``new_cells`` (k, d) of a new path; None if nothing changes.

        The tube and D are recomputed only where they can change: the new tube's box, and D
        within the old largest depth of a cell that joined the tube.
        """
        shape = np.asarray(self.shape)
        writes = []
        unpainted = new_cells[~self.painted[tuple(new_cells.T)]]
        if len(unpainted) == 0:
            return None
        painted_bounds = (new_cells.min(axis=0), new_cells.max(axis=0) + 1)
        lo, hi = _widen(painted_bounds, self._reach(), shape)
        box = _box(lo, hi)
        painted = self.painted[box].copy()
        painted[tuple((new_cells - lo).T)] = True
        writes.append(("painted", (lo, hi), painted))
        fresh = np.zeros(tuple(hi - lo), dtype=bool)
        fresh[tuple((new_cells - lo).T)] = True
        grown = (distance_from(fresh) <= self.aoi) & ~self.tube[box]
        if not grown.any():
            return _Update(writes, self.depth_max, self.scale, self.tube_bounds, self.field)
        tube = self.tube[box] | grown
        writes.append(("tube", (lo, hi), tube))
        grown_bounds = _bounds(grown)
        grown_bounds = (grown_bounds[0] + lo, grown_bounds[1] + lo)
        tube_bounds = _union(self.tube_bounds, grown_bounds)
        # D changes only within (old largest D) of a cell that joined the tube
        inner = _widen(grown_bounds, int(np.ceil(self.depth_max)) + 1, shape)
        inner_box = _box(*inner)
        pad = int(np.ceil(self.depth_max)) + 2  # enough unless the new tube is deeper than the old; then it grows
        while True:
            outer = _widen(inner, pad, shape)
            outer_box = _box(*outer)
            crop = self.tube[outer_box].copy()
            # the grown cells inside the outer box
            g_lo = np.maximum(lo, outer[0])
            g_hi = np.minimum(hi, outer[1])
            crop[_box(g_lo - outer[0], g_hi - outer[0])] |= grown[_box(g_lo - lo, g_hi - lo)]
            cropped = not _whole(outer, self.shape)
            local = _depth(crop, cropped)[_box(inner[0] - outer[0], inner[1] - outer[0])]
            # exact once every inner cell is nearer its nearest non-tube cell than the crop's edge
            if not cropped or float(local.max()) < pad - 1:
                break
            pad *= 2
        writes.append(("depth", inner, local))
        depth_max = max(self.depth_max, float(local.max()))
        scale = self._scale(depth_max)
        if scale == self.scale:
            writes.append(("speed", inner, self._speed_over(inner, local, self.field)))
        else:  # F everywhere follows the new scale ("max")
            update = _Update(writes, depth_max, scale, tube_bounds, self.field)
            return self._rescaled(update)
        return _Update(writes, depth_max, scale, tube_bounds, self.field)

    def obstacle_update(self, mask: np.ndarray) -> _Update | None:
        """The update that adds the obstacle cells ``mask`` (bool, grid shape); None if none is new."""
        new = mask & ~self.obstacles
        new_bounds = _bounds(new)
        if new_bounds is None:
            return None
        obstacles = self.obstacles | mask
        reach = self._obstacle_reach()
        near = _widen(new_bounds, reach, self.shape)
        near_box = _box(*near)
        # F_o of the union: the smaller of the old field and the new cells' own field
        own = np.minimum(distance_from(new[near_box]) / self.obstacle_aoi, 1.0)
        old = self.field.over(near) if self.field is not None else None
        local = own if old is None else np.minimum(old, own)
        bounds = near if self.field is None else _union(self.field.bounds, near)
        values = np.ones(tuple(bounds[1] - bounds[0]))
        if self.field is not None:
            values[_box(self.field.bounds[0] - bounds[0], self.field.bounds[1] - bounds[0])] = self.field.values
        values[_box(near[0] - bounds[0], near[1] - bounds[0])] = local
        field = ObstacleField(bounds, values)
        depth = self.depth[near_box]
        writes = [("speed", near, self._speed_over(near, depth, field))]
        return _Update(writes, self.depth_max, self.scale, self.tube_bounds, field, obstacles)

    def apply(self, update: _Update | None) -> None:
        """Write an update into the arrays (copying any that were handed out as views first)."""
        if update is None:
            return
        for name, (lo, hi), values in update.writes:
            array = getattr(self, name)
            if name in self._shared:
                array = array.copy()
                setattr(self, name, array)
                self._shared.discard(name)
            array[_box(lo, hi)] = values
        self.depth_max, self.scale, self.tube_bounds, self.field = (update.depth_max, update.scale,
                                                                    update.tube_bounds, update.field)
        if update.obstacles is not None:
            self.obstacles = update.obstacles
            self._shared.discard("obstacles")

    # -- internals -----------------------------------------------------------------------------
    def _reach(self) -> int:
        # a tube wider than the grid reaches no further than the grid
        return int(min(np.ceil(self.aoi), max(self.shape))) + 1

    def _obstacle_reach(self) -> int:
        return int(min(np.ceil(self.obstacle_aoi), max(self.shape))) + 1

    def _scale(self, depth_max: float) -> float:
        return depth_max if self.depth_scale == "max" else self.aoi + 1.0

    def _field(self, obstacles: np.ndarray) -> ObstacleField | None:
        bounds = _bounds(obstacles)
        if bounds is None:
            return None
        bounds = _widen(bounds, self._obstacle_reach(), self.shape)
        values = np.minimum(distance_from(obstacles[_box(*bounds)]) / self.obstacle_aoi, 1.0)
        return ObstacleField(bounds, values)

    def _learned(self, depth: np.ndarray, scale: float) -> np.ndarray:
        """F from D (no obstacles), elementwise."""
        if scale > 0:
            return self.sat + (1.0 - self.sat) * np.minimum(depth.astype(np.float64) / scale, 1.0)
        return np.full(depth.shape, self.sat)

    def _apply_field(self, speed: np.ndarray, field: ObstacleField | None, bounds) -> None:
        """Eq. 7 in place over ``speed`` (the whole grid if ``bounds`` is None, else that box)."""
        if field is None:
            return
        if bounds is None:
            box = field.box
            speed[box] = apply_obstacles(speed[box], field.values, self.sat)
            return
        values = field.over(bounds)
        if values is not None:
            speed[...] = apply_obstacles(speed, values, self.sat)

    def _speed_over(self, bounds, depth: np.ndarray, field) -> np.ndarray:
        """F over a box from D there and an obstacle field."""
        speed = self._learned(depth, self.scale)
        self._apply_field(speed, field, bounds)
        return speed

    def _full_speed(self) -> np.ndarray:
        speed = np.full(self.shape, self.sat)
        if self.tube_bounds is not None:
            box = _box(*self.tube_bounds)
            speed[box] = self._learned(self.depth[box], self.scale)
        self._apply_field(speed, self.field, None)
        return speed

    def _rescaled(self, update: _Update) -> _Update:
        """An update whose scale changed: F over the whole grid from the updated D."""
        depth = self.depth.copy()
        tube_lo = tube_hi = None
        for name, (lo, hi), values in update.writes:
            if name == "depth":
                depth[_box(lo, hi)] = values
        speed = np.full(self.shape, self.sat)
        if update.tube_bounds is not None:
            tube_lo, tube_hi = update.tube_bounds
            box = _box(tube_lo, tube_hi)
            speed[box] = self._learned(depth[box], update.scale)
        self._apply_field(speed, update.field, None)
        update.writes.append(("speed", (np.zeros(len(self.shape), int), np.asarray(self.shape)), speed))
        return update


def _whole(bounds, shape) -> bool:
    return bool(np.all(bounds[0] == 0) and np.all(bounds[1] == np.asarray(shape)))


def _depth(tube: np.ndarray, cropped: bool) -> np.ndarray:
    """Distance in cells from each tube cell to the nearest cell outside the tube (float32).

    ``cropped``: the array is a box of a larger grid with cells outside it; a box holding
    no cell outside the tube then gives inf (the caller widens it). Over a whole grid
    without such cells, every cell is equally deep (1).
    """
    if not tube.any():
        return np.zeros(tube.shape, dtype=np.float32)
    if tube.all() and not cropped:
        # no cell without experience: every cell is equally deep
        return np.ones(tube.shape, dtype=np.float32)
    return distance_from(~tube).astype(np.float32)
