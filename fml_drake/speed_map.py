"""The learned speed map F and the maps it is made of (Algorithm 1, steps 1-5), updated exactly and locally.

A :class:`SpeedMap` holds, over the learner's grid:

1. ``painted`` — every cell a learned path's segments cross;
2. ``tube`` — the painted cells dilated by a disc (2-D) or ball (3-D) of radius ``aoi``
   cells (exact Euclidean distance between cell centres);
3. ``depth`` — D, inside the tube the distance in cells to the nearest cell outside it
   (0 outside);
4. the obstacles and their FM² field ``F_o = min(distance / obstacle_aoi, 1)``;
5. ``speed`` — ``F = sat + (1 - sat) min(D / D_ref, 1)``, then Eq. 7 near the obstacles.

Nothing is computed over the whole grid but F's default ``sat``:

- the tube is stamped: a ball of the cells within ``aoi`` of the origin is written round
  every painted cell;
- D (``depth_scale="tube"``) is needed only up to ``D_ref = aoi + 1``, where F reaches 1:
  it is computed exactly up to ``W = floor(aoi + 1) + 1`` cells and held at ``W + 1``
  beyond (F is 1 there either way), by a separable transform with windows of ``W``
  cells (:func:`_capped_distance`) over the tube cells only. With ``depth_scale="max"``
  D is the exact transform over the painted cells' box widened by ``aoi + 1`` cells
  (which holds the nearest outside cell of every tube cell);
- the obstacle field is kept in pieces, one per cluster of obstacles, each over its
  cluster's box widened by ``obstacle_aoi + 1`` cells (``F_o`` is 1 beyond), ``F_o`` the
  smallest of the pieces (the distance to a union of cell sets is the smallest distance
  to any of them); the distance is needed only up to ``obstacle_aoi``, so the same
  windowed transform computes it.

Every distance is the square root of an exact integer squared distance in float32, as a
Euclidean transform over the whole grid gives it, so the results are those of whole-grid
transforms, bit for bit (tested).

Adding a path (:meth:`SpeedMap.path_update`) stamps its tube and recomputes D only for
the tube cells within ``W + 1`` cells of the cells that joined the tube (tube mode; the
box the new tube can influence, with ``"max"``), and adding obstacles
(:meth:`SpeedMap.obstacle_update`) adds a piece of field for the new cells; F is
recomputed only where either changed: the map equals the map of learning everything at
once, bit for bit (tested).

Updates are computed first (:meth:`path_update`, :meth:`obstacle_update`, which change
nothing and may raise) and applied after (:meth:`apply`, which cannot fail). They write
into the arrays in place; an array handed out as a view (:meth:`view`) is copied first,
so a view never changes after it was handed out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fml_drake._cells import last_axis_inner, shape3_of
from fml_drake._jit import njit
from fml_drake.fm2 import apply_obstacles
from fml_drake.waves import distance_from

# obstacles are clustered by blocks of this many cells a side
_CLUSTER_BLOCK = 8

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


@dataclass(frozen=True)
class ObstacleField:
    """``F_o``: the smallest of its pieces, each ``values`` over the box ``bounds`` (1 beyond); 1 without pieces."""

    pieces: tuple = ()  # ((lo, hi), values) pairs

    def added(self, other: "ObstacleField") -> "ObstacleField":
        return ObstacleField(self.pieces + other.pieces)

    def at(self, cells: np.ndarray):
        """``F_o`` at the cells (k, d), or None if it is 1 at every one."""
        out = None
        for (lo, hi), values in self.pieces:
            inside = np.all((cells >= lo) & (cells < hi), axis=1)
            if not inside.any():
                continue
            if out is None:
                out = np.ones(len(cells))
            out[inside] = np.minimum(out[inside], values[tuple((cells[inside] - lo).T)])
        return out

    def over(self, bounds):
        """``F_o`` over the box ``bounds`` (an array of that box's shape), or None if it is 1 there."""
        out = None
        for (lo, hi), values in self.pieces:
            a = np.maximum(bounds[0], lo)
            b = np.minimum(bounds[1], hi)
            if np.any(a >= b):
                continue
            if out is None:
                out = np.ones(tuple(bounds[1] - bounds[0]))
            part = out[_box(a - bounds[0], b - bounds[0])]
            np.minimum(part, values[_box(a - lo, b - lo)], out=part)
        return out


@dataclass
class _Update:
    """What an update writes: new values of arrays over boxes, and the scalars."""

    writes: list  # (array name, bounds, values)
    depth_max: float
    scale: float
    tube_bounds: tuple | None
    field: ObstacleField
    tube_count: int
    obstacles: np.ndarray | None = None  # a new obstacle array (replaces the old one)
    static: tuple | None = None  # (static obstacle array, static field) after the update, if they change
    dynamic: tuple | None = None  # (dynamic obstacle array, dynamic field) after the update, if they change
    boxes: tuple = ()  # the boxes (lo, hi) where F may have changed (obstacle updates)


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
        self.depth = np.zeros(self.shape, dtype=np.float32)  # D, cells (held at W + 1 beyond W, tube mode)
        self.depth_max = 0.0
        self.tube_bounds = None  # the tube's bounding box (lo, hi), None without a tube
        self.tube_count = 0
        self.obstacles = np.zeros(self.shape, dtype=bool) if obstacles is None else np.asarray(obstacles, bool)
        self.field = self._field(self.obstacles)
        self._no_dynamic()
        self.scale = self._scale(0.0)
        self.speed = self._full_speed()
        self._shared: set = set()

    def _no_dynamic(self) -> None:
        """Every obstacle is static (taught or added): the dynamic set is empty."""
        self.static_obstacles, self.static_field = self.obstacles, self.field
        self.dynamic = np.zeros(self.shape, dtype=bool)
        self.dynamic_field = ObstacleField()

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
        new.tube_count = 0
        painted_bounds = _bounds(painted)
        if painted_bounds is not None:
            bounds = _widen(painted_bounds, self._reach(), self.shape)
            box = _box(*bounds)
            cells = np.argwhere(painted[box])
            tube = self._stamped(cells, tuple(bounds[1] - bounds[0]))
            new.tube[box] = tube
            new.tube_count = int(np.count_nonzero(tube))
            local = _bounds(tube)
            new.tube_bounds = (local[0] + bounds[0], local[1] + bounds[0])
            if tube.all() and _whole(bounds, self.shape):
                depth = np.ones(tube.shape, dtype=np.float32)  # no cell without experience: all equally deep
            else:
                depth = self._depth_of(tube, (np.zeros(tube.ndim, int), np.asarray(tube.shape)))
            new.depth[box] = depth
            new.depth_max = float(depth.max())
        new.obstacles = np.asarray(obstacles, dtype=bool)
        same = new.obstacles is self.obstacles or np.array_equal(new.obstacles, self.obstacles)
        new.field = self.field if same else self._field(new.obstacles)
        new._no_dynamic()
        new.scale = new._scale(new.depth_max)
        new.speed = new._full_speed()
        return new

    # -- updates ---------------------------------------------------------------------------------
    def path_update(self, new_cells: np.ndarray) -> _Update | None:
        """The update that paints the cells ``new_cells`` (k, d) of a new path; None if nothing changes."""
        shape = np.asarray(self.shape)
        unpainted = new_cells[~self.painted[tuple(new_cells.T)]]
        if len(unpainted) == 0:
            return None
        lo, hi = _widen((new_cells.min(axis=0), new_cells.max(axis=0) + 1), self._reach(), shape)
        box = _box(lo, hi)
        painted = self.painted[box].copy()
        painted[tuple((new_cells - lo).T)] = True
        writes = [("painted", (lo, hi), painted)]
        grown = self._stamped(unpainted - lo, tuple(hi - lo)) & ~self.tube[box]
        grown_bounds = _bounds(grown)
        if grown_bounds is None:
            return _Update(writes, self.depth_max, self.scale, self.tube_bounds, self.field, self.tube_count)
        tube = self.tube[box] | grown
        writes.append(("tube", (lo, hi), tube))
        tube_count = self.tube_count + int(np.count_nonzero(grown))
        grown_bounds = (grown_bounds[0] + lo, grown_bounds[1] + lo)
        tube_bounds = _union(self.tube_bounds, grown_bounds)
        if tube_count == int(np.prod(shape)):  # every cell is in the tube now: all equally deep
            depth_bounds, depth = (np.zeros(len(shape), int), shape), np.ones(self.shape, dtype=np.float32)
            depth_max, changed = 1.0, None
        else:
            changed = None
            if self.depth_scale == "tube":
                depth_bounds, depth, changed = self._capped_depth_update(grown_bounds, lo, hi, grown)
            else:
                depth_bounds, depth = self._exact_depth_update(grown_bounds, lo, hi, grown)
            depth_max = max(self.depth_max, float(depth.max()))
        writes.append(("depth", depth_bounds, depth))
        scale = self._scale(depth_max)
        update = _Update(writes, depth_max, scale, tube_bounds, self.field, tube_count)
        if scale != self.scale:  # F everywhere follows the new scale ("max")
            return self._rescaled(update)
        if changed is None:
            writes.append(("speed", depth_bounds, self._speed_over(depth_bounds, depth, self.field)))
        else:  # F only where D may have changed
            speed = self.speed[_box(*depth_bounds)].copy()
            values = self._learned(depth[changed], self.scale)
            field = self.field.at(np.argwhere(changed) + depth_bounds[0])
            if field is not None:
                values = apply_obstacles(values, field, self.sat)
            speed[changed] = values
            writes.append(("speed", depth_bounds, speed))
        return update

    def obstacle_update(self, mask: np.ndarray) -> _Update | None:
        """The update that adds the obstacle cells ``mask`` (bool, grid shape) to the static
        obstacles; None if none is new (a cell of the dynamic set becomes static)."""
        new = mask & ~self.static_obstacles
        if _bounds(new) is None:
            return None
        own = self._field(new)
        field = self.field.added(own)
        writes = []
        for bounds, _ in own.pieces:
            writes.append(("speed", bounds, self._speed_over(bounds, self.depth[_box(*bounds)], field)))
        return _Update(writes, self.depth_max, self.scale, self.tube_bounds, field, self.tube_count,
                       self.obstacles | mask, static=(self.static_obstacles | mask, self.static_field.added(own)),
                       boxes=tuple(bounds for bounds, _ in own.pieces))

    def dynamic_update(self, mask: np.ndarray) -> _Update | None:
        """The update that makes ``mask`` (bool, grid shape) the dynamic obstacle set, replacing
        the previous one (cells added, moved or removed); None if the set is the same.

        The static obstacles stay. F is recomputed over the boxes of the old and the new
        dynamic set's field pieces (F_o is 1 beyond them), from D and the static pieces with
        the new dynamic ones: the map equals the one of learning with the static and the new
        dynamic obstacles at once, bit for bit (Eq. 7 reads the smallest piece at each cell)."""
        if np.array_equal(mask, self.dynamic):
            return None
        own = self._field(mask)
        field = self.static_field.added(own)
        boxes = tuple(bounds for bounds, _ in self.dynamic_field.pieces + own.pieces)
        writes = [("speed", bounds, self._speed_over(bounds, self.depth[_box(*bounds)], field)) for bounds in boxes]
        return _Update(writes, self.depth_max, self.scale, self.tube_bounds, field, self.tube_count,
                       self.static_obstacles | mask, dynamic=(mask.copy(), own), boxes=boxes)

    def detach(self, name: str) -> None:
        """The next update copies ``name`` first, so an array handed out before keeps its values."""
        self._shared.add(name)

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
        self.tube_count = update.tube_count
        if update.obstacles is not None:
            self.obstacles = update.obstacles
            self._shared.discard("obstacles")
        if update.static is not None:
            self.static_obstacles, self.static_field = update.static
        if update.dynamic is not None:
            self.dynamic, self.dynamic_field = update.dynamic

    # -- the tube and D --------------------------------------------------------------------------
    def _reach(self) -> int:
        # a tube wider than the grid reaches no further than the grid
        return int(min(np.ceil(self.aoi), max(self.shape))) + 1

    def _window(self) -> int:
        """W: in tube mode D is exact up to W cells and held at W + 1 beyond (F is 1 from aoi + 1 < W on)."""
        return int(math.floor(min(self.aoi, max(self.shape)) + 1.0)) + 1

    def _stamped(self, cells: np.ndarray, box_shape) -> np.ndarray:
        """The cells within ``aoi`` of ``cells`` (k, d), in a box of ``box_shape`` (cells in its coordinates)."""
        radius = int(min(np.floor(self.aoi), max(self.shape)))
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, len(box_shape))
        if (2 * radius + 1) ** len(box_shape) * len(cells) > 16 * int(np.prod(box_shape)):
            # a ball wider than the box's worth of work: the distance transform instead
            painted = np.zeros(box_shape, dtype=bool)
            painted[tuple(cells.T)] = True
            return distance_from(painted) <= self.aoi
        out = np.zeros(box_shape, dtype=bool)
        _stamp(cells, _ball(radius, len(box_shape), self.aoi), shape3_of(box_shape), out.reshape(-1))
        return out

    def _depth_of(self, tube: np.ndarray, target) -> np.ndarray:
        """D over the ``target`` box (lo, hi) of a tube box whose outside holds no cell nearer than its ring."""
        if self.depth_scale == "tube":
            return _capped_distance(tube, target, self._window())
        local = distance_from(~tube).astype(np.float32) if tube.any() else np.zeros(tube.shape, np.float32)
        return local[_box(*target)]

    def _capped_depth_update(self, grown_bounds, lo, hi, grown):
        """D (tube mode) where it may change, from the tube with the grown cells: the bounds
        of a box, D over it, and the mask of its cells that were recomputed (the rest keep
        their D).

        D only grows when cells join the tube, and it changes at a tube cell only if all
        its nearest outside cells joined. Such a joined cell touches the old tube through a
        face (its neighbour one step towards the tube cell is nearer, so it was in the
        tube), and lies within the cell's old D <= W + 1. So the cells recomputed are the
        grown cells and the old tube cells within their old D of a grown cell with a face
        in the old tube (:func:`_mark_near`); D is held at W + 1 beyond W, so nothing
        farther than W + 1 from a grown cell changes."""
        shape = np.asarray(self.shape)
        w = self._window()
        target = _widen(grown_bounds, w + 1, shape)
        source = _widen(target, w, shape)  # every cell within W of the target
        tube = self._with_grown(source, lo, hi, grown)
        local = (target[0] - source[0], target[1] - source[0])
        target_box = _box(*target)
        old_tube = self.tube[target_box]
        old_depth = self.depth[target_box]
        # the grown cells over the target box
        joined = np.zeros(tuple(target[1] - target[0]), dtype=bool)
        a = np.maximum(lo, target[0])
        b = np.minimum(hi, target[1])
        joined[_box(a - target[0], b - target[0])] = grown[_box(a - lo, b - lo)]
        touching = np.zeros_like(joined)
        for axis in range(joined.ndim):
            ahead = [slice(None)] * joined.ndim
            behind = [slice(None)] * joined.ndim
            ahead[axis], behind[axis] = slice(1, None), slice(None, -1)
            touching[tuple(behind)] |= old_tube[tuple(ahead)]
            touching[tuple(ahead)] |= old_tube[tuple(behind)]
        contacts = np.argwhere(joined & touching)
        wanted = joined.copy()
        if len(contacts):
            radius = w + 1
            ball = _ball(radius, joined.ndim, float(radius))
            order = np.argsort(np.sum(ball * ball, axis=1), kind="stable")
            ball = np.ascontiguousarray(ball[order])
            _mark_near(contacts.astype(np.int64), ball, shape3_of(joined.shape), old_tube.reshape(-1),
                       np.ascontiguousarray(old_depth).reshape(-1), wanted.reshape(-1))
        computed = _capped_distance(tube, local, w, wanted)
        depth = old_depth.copy()
        depth[wanted] = computed[wanted]
        return target, depth, wanted

    def _exact_depth_update(self, grown_bounds, lo, hi, grown):
        """D (max mode) within the old largest D of a grown cell, from a box widened until it holds
        every target cell's nearest cell outside the tube."""
        shape = np.asarray(self.shape)
        margin = int(np.ceil(self.depth_max)) + 1
        target = _widen(grown_bounds, margin, shape)
        pad = margin + 1  # enough unless the new tube is deeper than the old; then it grows
        while True:
            source = _widen(target, pad, shape)
            tube = self._with_grown(source, lo, hi, grown)
            cropped = not _whole(source, self.shape)
            local = distance_from(~tube).astype(np.float32)[_box(target[0] - source[0], target[1] - source[0])]
            # exact once every target cell is nearer its nearest non-tube cell than the box's edge
            if not cropped or float(local.max()) < pad - 1:
                return target, local
            pad *= 2

    def _with_grown(self, bounds, lo, hi, grown) -> np.ndarray:
        """The tube over the box ``bounds`` with the grown cells (given over the box lo..hi)."""
        tube = self.tube[_box(*bounds)].copy()
        a = np.maximum(lo, bounds[0])
        b = np.minimum(hi, bounds[1])
        if np.all(a < b):
            tube[_box(a - bounds[0], b - bounds[0])] |= grown[_box(a - lo, b - lo)]
        return tube

    # -- F ---------------------------------------------------------------------------------------
    def _scale(self, depth_max: float) -> float:
        return depth_max if self.depth_scale == "max" else self.aoi + 1.0

    def _obstacle_reach(self) -> int:
        return int(min(np.ceil(self.obstacle_aoi), max(self.shape))) + 1

    def _field(self, obstacles: np.ndarray) -> ObstacleField:
        """The field of an obstacle array: a piece per cluster of blocks holding obstacles, or per
        part of a cluster (:func:`_split_blocks`: a table top and a box standing on it are two)."""

        bounds = _bounds(obstacles)
        if bounds is None:
            return ObstacleField()
        b = _CLUSTER_BLOCK
        lo, hi = bounds
        sub = obstacles[_box(lo, hi)]
        pad = [(0, (-n) % b) for n in sub.shape]
        blocks = np.pad(sub, pad).reshape(sum(([n // b, b] for n in np.add(sub.shape, [p[1] for p in pad])), []))
        occupied = blocks.any(axis=tuple(range(1, 2 * sub.ndim, 2)))
        # clusters: blocks joined through faces, edges or corners, after widening by the field's reach
        reach_blocks = -(-2 * self._obstacle_reach() // b)
        joined = ndimage.binary_dilation(occupied, iterations=reach_blocks, structure=np.ones((3,) * sub.ndim, bool))
        labels, _ = ndimage.label(joined, structure=np.ones((3,) * sub.ndim, bool))
        pieces = []
        total = 0
        reach = self._obstacle_reach()
        for index, region in enumerate(ndimage.find_objects(labels), start=1):
            inside = (labels[region] == index) & occupied[region]
            if not inside.any():
                continue
            start = np.array([s.start * b for s in region]) + lo
            for part in _split_blocks(inside, b, reach):
                mask = np.repeat(part, b, axis=0)
                for axis in range(1, sub.ndim):
                    mask = np.repeat(mask, b, axis=axis)
                stop = np.minimum(start + np.asarray(mask.shape), hi)
                cells = obstacles[_box(start, stop)] & mask[_box(np.zeros(sub.ndim, int), stop - start)]
                own = _bounds(cells)
                if own is None:
                    continue
                piece = _widen((own[0] + start, own[1] + start), reach, self.shape)
                pieces.append(piece)
                total += int(np.prod(piece[1] - piece[0]))
        whole = _widen(bounds, reach, self.shape)
        if len(pieces) > 1 and total >= int(np.prod(whole[1] - whole[0])):
            pieces = [whole]
        # F_o is 1 from obstacle_aoi on: the distance is needed exactly up to there only
        window = int(math.floor(min(self.obstacle_aoi, max(self.shape)))) + 1
        return ObstacleField(tuple(
            (piece, np.minimum(self._obstacle_distance(obstacles[_box(*piece)], window) / self.obstacle_aoi, 1.0))
            for piece in pieces))

    @staticmethod
    def _obstacle_distance(obstacles: np.ndarray, window: int) -> np.ndarray:
        free = ~obstacles
        return _capped_distance(free, (np.zeros(free.ndim, int), np.asarray(free.shape)), window).astype(np.float64)

    def _learned(self, depth: np.ndarray, scale: float) -> np.ndarray:
        """F from D (no obstacles), elementwise."""
        if scale > 0:
            return self.sat + (1.0 - self.sat) * np.minimum(depth.astype(np.float64) / scale, 1.0)
        return np.full(depth.shape, self.sat)

    def _apply_field(self, speed: np.ndarray, field: ObstacleField, bounds) -> None:
        """Eq. 7 in place over ``speed`` (the whole grid if ``bounds`` is None, else that box)."""
        if bounds is None:
            for (lo, hi), values in field.pieces:
                box = _box(lo, hi)
                speed[box] = apply_obstacles(speed[box], values, self.sat)
            return
        values = field.over(bounds)
        if values is not None:
            speed[...] = apply_obstacles(speed, values, self.sat)

    def _speed_over(self, bounds, depth: np.ndarray, field: ObstacleField) -> np.ndarray:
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
        for name, (lo, hi), values in update.writes:
            if name == "depth":
                depth[_box(lo, hi)] = values
        speed = np.full(self.shape, self.sat)
        if update.tube_bounds is not None:
            box = _box(*update.tube_bounds)
            speed[box] = self._learned(depth[box], update.scale)
        self._apply_field(speed, update.field, None)
        update.writes.append(("speed", (np.zeros(len(self.shape), int), np.asarray(self.shape)), speed))
        return update


def _split_blocks(occupied: np.ndarray, block: int, reach: int) -> list:
    """Parts of a cluster's occupied blocks (bool masks of its shape), each to get a piece of
    field of its own: the cluster is cut in two along the block plane that makes the two
    pieces' boxes (the blocks' boxes in cells, widened by ``reach``) smallest, while they hold
    less than 0.7 of the one box, and so on in each part. A piece's field is the exact one of
    its own obstacles over its box, and ``F_o`` is the smallest of the pieces', so any cut
    gives the same field; the cuts only spare the transform the cells no obstacle of the part
    reaches (a table top 150 x 150 cells and a box on it: 788 k cells in one box, ~0.3 M in
    two)."""

    def volume(lo, hi):
        return np.prod((hi - lo) * block + 2 * reach, axis=-1)

    parts, pending = [], [occupied]
    while pending:
        mask = pending.pop()
        lo, hi = _bounds(mask)
        best, best_cut = 0.7 * volume(lo, hi), None
        for axis in range(mask.ndim):
            n = mask.shape[axis]
            # the bounds of each slice across the axis (an empty slice: lo past every index, hi 0)
            slice_lo = np.full((n, mask.ndim), max(mask.shape))
            slice_hi = np.zeros((n, mask.ndim), dtype=int)
            filled = mask.any(axis=tuple(b for b in range(mask.ndim) if b != axis))
            slice_lo[filled, axis] = np.flatnonzero(filled)
            slice_hi[filled, axis] = np.flatnonzero(filled) + 1
            for other in range(mask.ndim):
                if other == axis:
                    continue
                rows = mask.any(axis=tuple(b for b in range(mask.ndim) if b not in (axis, other)))
                if other < axis:
                    rows = rows.T  # (n along axis, along other)
                first = np.argmax(rows, axis=1)
                last = rows.shape[1] - np.argmax(rows[:, ::-1], axis=1)
                slice_lo[filled, other] = first[filled]
                slice_hi[filled, other] = last[filled]
            # the boxes of the slices below each cut and of those from it on
            low_lo = np.minimum.accumulate(slice_lo, axis=0)[:-1]
            low_hi = np.maximum.accumulate(slice_hi, axis=0)[:-1]
            high_lo = np.minimum.accumulate(slice_lo[::-1], axis=0)[::-1][1:]
            high_hi = np.maximum.accumulate(slice_hi[::-1], axis=0)[::-1][1:]
            both = np.all(low_hi > low_lo, axis=1) & np.all(high_hi > high_lo, axis=1)
            cost = np.where(both, volume(low_lo, low_hi) + volume(high_lo, high_hi), np.inf)
            if cost.size and cost.min() < best:
                best, best_cut = cost.min(), (axis, int(np.argmin(cost)) + 1)
        if best_cut is None:
            parts.append(mask)
            continue
        axis, cut = best_cut
        low = mask.copy()
        low[(slice(None),) * axis + (slice(cut, None),)] = False
        pending.extend((mask & ~low, low))
    return parts


def _whole(bounds, shape) -> bool:
    return bool(np.all(bounds[0] == 0) and np.all(bounds[1] == np.asarray(shape)))


def _ball(radius: int, ndim: int, aoi: float) -> np.ndarray:
    """Offsets (m, 3) of the cells within ``aoi`` of the origin, by the transform's float32 distance."""
    axes = [np.arange(-radius, radius + 1)] * ndim
    offsets = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, ndim)
    squared = np.sum(offsets.astype(np.int64) ** 2, axis=1)
    inside = np.sqrt(squared.astype(np.float32)).astype(np.float64) <= aoi
    out = np.zeros((int(inside.sum()), 3), dtype=np.int64)
    out[:, :ndim] = offsets[inside]
    return out


@njit(cache=True)
def _stamp(cells, ball, shape3, out):
    """Mark ``out`` (flat over ``shape3``) at every cell + ball offset inside the box."""
    d = cells.shape[1]
    for c in range(cells.shape[0]):
        i0 = cells[c, 0]
        j0 = cells[c, 1] if d > 1 else 0
        k0 = cells[c, 2] if d > 2 else 0
        for o in range(ball.shape[0]):
            i = i0 + ball[o, 0]
            j = j0 + ball[o, 1]
            k = k0 + ball[o, 2]
            if 0 <= i < shape3[0] and 0 <= j < shape3[1] and 0 <= k < shape3[2]:
                out[(i * shape3[1] + j) * shape3[2] + k] = True


def _capped_distance(inside: np.ndarray, target, window: int, wanted: np.ndarray | None = None) -> np.ndarray:
    """Distance (float32, cells) from each ``inside`` cell of the ``target`` box (lo, hi) of an
    array to the nearest cell that is not inside: exact up to ``window`` cells, ``window + 1``
    beyond, 0 on the cells that are not inside; cells beyond the array do not count.
    ``wanted`` (bool, the target box's shape): compute only those cells (0 elsewhere).

    A separable transform with windows: along axis 0 the distance in each column (two
    sweeps), then along axis 1 and axis 2 the smallest ``g^2 + offset^2`` within the window,
    only where an inside target cell can read it.

    The array is placed among the kernel's three axes by :func:`last_axis_inner` (a 2-D one
    as (n0, 1, n1)), so the innermost loops run along its long last axis (as (n0, n1, 1) the
    2-D tube's transform took twice as long); the distances are the same."""
    shape3 = last_axis_inner(inside.shape)
    lo = last_axis_inner(target[0], fill=0)
    hi = last_axis_inner(target[1])
    out = np.zeros(tuple(hi - lo), dtype=np.float32)
    if wanted is None:
        wanted = np.ones(1, dtype=bool)
        every = True
    else:
        wanted = np.ascontiguousarray(wanted, dtype=bool).reshape(-1)
        every = False
    _capped_distance_kernel(np.ascontiguousarray(inside).reshape(-1), shape3, lo, hi, int(window), wanted, every, out)
    return out.reshape(tuple(np.asarray(target[1]) - np.asarray(target[0])))


@njit(cache=True)
def _capped_distance_kernel(inside, shape3, lo, hi, window, wanted, every, out):
    n0, n1, n2 = shape3[0], shape3[1], shape3[2]
    big = window + 1
    # the k-range of the inside (wanted) target cells of each (i, j) row, widened by the window
    r0, r1, r2 = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    k_first = np.full((r0, r1), n2, dtype=np.int64)
    k_last = np.full((r0, r1), -1, dtype=np.int64)
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if inside[(i * n1 + j) * n2 + k] and (
                        every or wanted[((i - lo[0]) * r1 + (j - lo[1])) * r2 + (k - lo[2])]):
                    if k_first[i - lo[0], j - lo[1]] == n2:
                        k_first[i - lo[0], j - lo[1]] = max(k - window, 0)
                    k_last[i - lo[0], j - lo[1]] = min(k + window, n2 - 1)
    j_lo, j_hi = max(lo[1] - window, 0), min(hi[1] + window, n1)
    k_lo, k_hi = max(lo[2] - window, 0), min(hi[2] + window, n2)
    # 1. along axis 0, the distance to the nearest cell not inside (at most big); row by
    # row, every column at once, so the arrays are read in their memory order
    nj, nk = j_hi - j_lo, k_hi - k_lo
    column = np.empty((r0, nj, nk), dtype=np.int32)
    run = np.full((nj, nk), big, dtype=np.int32)
    for i in range(0, hi[0]):
        for j in range(nj):
            base = (i * n1 + j + j_lo) * n2 + k_lo
            for k in range(nk):
                run[j, k] = min(run[j, k] + 1, big) if inside[base + k] else 0
        if i >= lo[0]:  # element by element: an array assignment compiles numba's shape-error text
            for j in range(nj):
                for k in range(nk):
                    column[i - lo[0], j, k] = run[j, k]
    run[:] = big
    for i in range(n0 - 1, lo[0] - 1, -1):
        for j in range(nj):
            base = (i * n1 + j + j_lo) * n2 + k_lo
            for k in range(nk):
                run[j, k] = min(run[j, k] + 1, big) if inside[base + k] else 0
                if i < hi[0] and run[j, k] < column[i - lo[0], j, k]:
                    column[i - lo[0], j, k] = run[j, k]
    # 2. along axis 1: the smallest g^2 + dj^2 within the window, where step 3 reads it
    limit = window * window
    none = limit + 1
    rows = np.empty((r0, r1, k_hi - k_lo), dtype=np.int64)
    for i in range(r0):
        for j in range(lo[1], hi[1]):
            for k in range(k_first[i, j - lo[1]], k_last[i, j - lo[1]] + 1):
                best = none
                for dj in range(max(-window, -j), min(window, n1 - 1 - j) + 1):
                    g = column[i, j + dj - j_lo, k - k_lo]
                    if g < big:
                        value = g * g + dj * dj
                        if value < best:
                            best = value
                rows[i, j - lo[1], k - k_lo] = best
    # 3. along axis 2, for the inside target cells
    cap = np.float32(big)
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if not inside[(i * n1 + j) * n2 + k]:
                    continue
                if not every and not wanted[((i - lo[0]) * r1 + (j - lo[1])) * r2 + (k - lo[2])]:
                    continue
                best = none
                for dk in range(max(-window, -k), min(window, n2 - 1 - k) + 1):
                    value = rows[i - lo[0], j - lo[1], k + dk - k_lo] + dk * dk
                    if value < best:
                        best = value
                out[i - lo[0], j - lo[1], k - lo[2]] = np.sqrt(np.float32(best)) if best <= limit else cap


@njit(cache=True)
def _mark_near(contacts, ball, shape3, tube, depth, out):
    """Mark ``out`` at every ``tube`` cell within its ``depth`` of a contact cell (offsets of
    ``ball`` in order of distance; all flat over ``shape3``)."""
    d = contacts.shape[1]
    for c in range(contacts.shape[0]):
        i0 = contacts[c, 0]
        j0 = contacts[c, 1] if d > 1 else 0
        k0 = contacts[c, 2] if d > 2 else 0
        for o in range(ball.shape[0]):
            i = i0 + ball[o, 0]
            j = j0 + ball[o, 1]
            k = k0 + ball[o, 2]
            if 0 <= i < shape3[0] and 0 <= j < shape3[1] and 0 <= k < shape3[2]:
                index = (i * shape3[1] + j) * shape3[2] + k
                if tube[index] and not out[index]:
                    squared = ball[o, 0] * ball[o, 0] + ball[o, 1] * ball[o, 1] + ball[o, 2] * ball[o, 2]
                    if np.sqrt(np.float32(squared)) <= depth[index]:
                        out[index] = True
