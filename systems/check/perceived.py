"""The whole-arm check's world when obstacles are perceived: voxels as boxes in a collision checker.

A perceived obstacle is known only as the cells a camera saw
(:class:`~fml_drake.systems.perception.occupancy.PerceivedMap`). The check tests the arm's own
collision geometry against them, through Drake's collision checker as for every other obstacle:
the cells are merged into a few axis-aligned boxes (:func:`voxel_boxes`, exact: the boxes cover
the cells and nothing else) and added to the checker of the scene as taught
(``CollisionChecker.AddCollisionShapeToFrame`` on the world frame, group
:data:`PERCEIVED_GROUP`). The ground truth of the obstacles never enters it.

Units: m, W (= the grid frame).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform

from fml_drake.grid import Grid

__all__ = ["PERCEIVED_GROUP", "PerceivedWorld", "voxel_boxes"]

PERCEIVED_GROUP = "perceived"
"""The group name of the boxes :class:`PerceivedWorld` adds to its checker."""


def voxel_boxes(cells, grid: Grid) -> list:
    """Axis-aligned boxes whose union is exactly the given cells (a greedy merge).

    Runs along x are merged first, then equal runs in consecutive y rows, then equal rectangles
    in consecutive z layers, so a solid block of cells is one box.

    Args:
        cells: flat (C-order) indices into ``grid.shape``, or a bool mask of it.
        grid: the 3-D grid.

    Returns:
        ``(lower, upper)`` pairs of integer cell indices (3,), the box spanning cells
        ``lower <= index < upper``; in a deterministic order.
    """
    if grid.ndim != 3:
        raise ValueError(f"voxel_boxes needs a 3-D grid, got {grid.ndim}-D")
    cells = np.asarray(cells)
    if cells.dtype == bool:
        mask = grid.check_shape(cells, "cells")
    else:
        mask = np.zeros(grid.shape, dtype=bool)
        mask.reshape(-1)[cells.astype(np.int64).reshape(-1)] = True
    if not mask.any():
        return []
    lo = np.argwhere(mask).min(axis=0)
    hi = np.argwhere(mask).max(axis=0) + 1
    sub = mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    # per (y, z) row: the runs of x as (x0, x1)
    rects = {}  # z -> list of (x0, x1, y0, y1)
    for z in range(sub.shape[2]):
        open_runs = {}  # (x0, x1) -> y0 of the rectangle growing along y
        done = []
        for y in range(sub.shape[1] + 1):
            runs = set(_runs(sub[:, y, z])) if y < sub.shape[1] else set()
            for run in list(open_runs):
                if run not in runs:
                    done.append((run[0], run[1], open_runs.pop(run), y))
            for run in runs:
                open_runs.setdefault(run, y)
        rects[z] = done
    boxes, growing = [], {}  # (x0, x1, y0, y1) -> z0
    for z in range(sub.shape[2] + 1):
        layer = set(rects.get(z, ()))
        for rect in sorted(growing):
            if rect not in layer:
                boxes.append((rect, growing.pop(rect), z))
        for rect in sorted(layer):
            growing.setdefault(rect, z)
    out = []
    for (x0, x1, y0, y1), z0, z1 in sorted(boxes, key=lambda b: (b[1], b[0])):
        out.append((lo + np.array([x0, y0, z0]), lo + np.array([x1, y1, z1])))
    return out


def _runs(row: np.ndarray):
    """(start, stop) of the runs of True in a 1-D bool array."""
    padded = np.concatenate([[False], row, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


class PerceivedWorld:
    """A collision checker of the scene as taught, plus the cells perceived so far as boxes.

    The checker is shared by every check that reads this world; :meth:`checker_for` loads the
    boxes of a given :class:`~fml_drake.systems.perception.occupancy.PerceivedMap` (its
    ``changes``) before returning it, so the checker answers for that map whatever it answered
    for before: the same map, the same boxes, in the same order.

    Args:
        checker: a whole-arm ``SceneGraphCollisionChecker`` of the scene without the obstacles
            to perceive (its added shapes of group :data:`PERCEIVED_GROUP` are this world's).
        grid: the grid the perceived cells lie on.
        scene: handles on the checker's plant (for inverse kinematics against it), optional.
    """

    def __init__(self, checker, grid: Grid, scene=None):
        self.checker = checker
        self.grid = grid
        self.scene = scene
        self._loaded = ()  # the changes whose boxes the checker holds, in order
        self._forgotten = ()  # the map's forgotten cells when the boxes were last made anew
        checker.RemoveAllAddedCollisionShapes(PERCEIVED_GROUP)

    def checker_for(self, perceived):
        """The checker holding exactly ``perceived``'s cells (None or an empty map: none).

        Cells seen since the boxes were loaded are added as boxes of their own; when the map has
        forgotten cells since (a forgetting perception), the boxes are made anew from its
        ``seen`` cells."""
        changes = () if not perceived else perceived.changes
        forgotten = () if not perceived else perceived.forgotten
        if not _same_prefix(self._loaded, changes) or not _same_prefix(self._forgotten, forgotten) \
                or len(forgotten) != len(self._forgotten):
            self.checker.RemoveAllAddedCollisionShapes(PERCEIVED_GROUP)
            self._loaded, self._forgotten = (), ()
            if forgotten:
                self._add_boxes(perceived.seen)
                self._loaded, self._forgotten = changes, forgotten
        for change in changes[len(self._loaded):]:
            self._add_boxes(change[1])
            self._loaded = self._loaded + (change,)
        return self.checker

    def _add_boxes(self, cells) -> None:
        world = self.checker.plant().world_frame()
        h = self.grid.resolution
        for lower, upper in voxel_boxes(cells, self.grid):
            size = (upper - lower) * h
            centre = self.grid.lower + (lower + upper) * (h / 2)
            self.checker.AddCollisionShapeToFrame(PERCEIVED_GROUP, world, Box(*size), RigidTransform(centre))

    @property
    def boxes(self) -> int:
        """How many boxes the checker holds now."""
        return len(self.checker.GetAllAddedCollisionShapes().get(PERCEIVED_GROUP, []))


def _same_prefix(loaded, changes) -> bool:
    if len(loaded) > len(changes):
        return False
    return all(a is b or (a[0] == b[0] and np.array_equal(a[1], b[1])) for a, b in zip(loaded, changes))
