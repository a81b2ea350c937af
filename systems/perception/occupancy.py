"""Perceived occupancy: from depth and label images to a bool mask on the learner's grid.

The chain, per camera and frame (each step a function here, :class:`PerceivedOccupancy` the
same chain as a Drake system)::

    depth image ──DepthImageToPointCloud──▶ points in W (one per pixel, in pixel order)
    label image ─────────────────────────▶ keep: finite depth, label not ignored   (select_points)
                                           ──▶ inside the grid ──▶ cells             (voxel_cells)
                                           ──▶ filled down to the support            (fill_down)
                                           ──▶ grown by the dilation radius          (dilate_cells)
                                           ──▶ bool mask of grid.shape               (cells_mask)

- **Point cloud.** Drake's ``DepthImageToPointCloud`` keeps the image's pixel order (point
  ``v * width + u`` is pixel (u, v), row-major) and writes a non-finite point for every invalid
  depth (+inf for 0, beyond the range or +inf; NaN for NaN) in Drake 1.51 and 1.58 alike, so
  label pixel i and point i are the same ray.
- **Labels.** A MultibodyPlant gives every visual geometry with the perception role the
  ``("label", "id")`` property ``RenderLabel(int(body.index()))`` unless the model sets one,
  in Drake 1.51 and 1.58 alike: the label image names the *body* each pixel sees (empty pixels
  are ``RenderLabel.kEmpty``, 32766). :func:`scene_labels` reads the labels of a set of model
  instances from the SceneGraph itself (so an explicitly assigned label is found too); the arm's
  and the known static scene's labels are the ones :func:`select_points` drops.
- **Support.** A camera sees the surfaces facing it, not the inside or the back of an object.
  With ``support_height`` set (the table top, 0.80 m in the shipped scenes), every cell below a
  perceived cell down to that height is occupied too: what stands on the table fills its
  column. An overhang is filled below (conservative for a planner).
- **Dilation.** A cell is occupied if its centre lies within ``dilation`` (m) of the centre of a
  perceived cell: the mask equals ``fml_drake.waves.distance_from(cells, h) <= dilation``,
  computed on the perceived cells only (a few thousand), not on the whole grid.

Units: m, W (= the grid frame). Arrays of points are (n, 3); cells are integer (n, 3) indices
``[i, j, k]`` along x, y, z of :class:`fml_drake.grid.Grid`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import RenderLabel, Role
from pydrake.math import RigidTransform
from pydrake.perception import DepthImageToPointCloud, PointCloud
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I

from fml_drake.grid import Grid
from fml_drake.waves import distance_from
from fml_drake.systems.values import NO_OCCUPANCY, Immutable, kept_frozen

__all__ = [
    "NO_OCCUPANCY",
    "OccupancyErrors",
    "OccupancyParams",
    "PerceivedMap",
    "PerceivedOccupancy",
    "add_perceived_occupancy",
    "ball_offsets",
    "cells_mask",
    "compare_occupancy",
    "cloud_points",
    "depth_image_to_points",
    "dilate_cells",
    "fill_down",
    "freed_cells",
    "occupancy_from_views",
    "scene_labels",
    "select_points",
    "voxel_cells",
]


_LABEL_VALUES = 1 << 16  # a label image holds int16: a lookup table over every value


@dataclass(frozen=True)
class OccupancyParams:
    """How perceived points become occupied cells.

    Attributes:
        dilation: m, cells whose centre lies this close to a perceived cell's centre are
            occupied too (sensor noise, quantisation); 0 keeps the perceived cells alone.
        support_height: m (z in W), the surface objects stand on (the table top): every cell
            below a perceived cell, down to the cell holding this height, is occupied; None
            marks perceived cells only.
    """

    dilation: float = 0.01
    support_height: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.dilation) and self.dilation >= 0):
            raise ValueError(f"OccupancyParams.dilation must be a finite number >= 0 (m), got {self.dilation}")
        if self.support_height is not None and not math.isfinite(self.support_height):
            raise ValueError(f"OccupancyParams.support_height must be finite or None, got {self.support_height}")


@dataclass(frozen=True)
class PerceivedMap(Immutable):
    """What :class:`PerceivedOccupancy` outputs: the occupancy the cameras saw at one time.

    Attributes:
        mask: bool ``grid.shape`` (read-only), True on the cells occupied in this frame.
        time: s, the simulated time the images were taken.
        cameras: the cameras' names, in input order.
        points: per camera, the number of points kept (finite, not ignored, inside the grid).
        seen: bool ``grid.shape`` (read-only), every cell occupied in a frame so far: what a
            camera saw once stays, so a part the arm hides later is still known.
        changes: ``(time, cells)`` each time ``seen`` grew, in time order; ``cells`` the flat
            (C-order) indices of the cells it gained then (read-only int64).
        forgotten: ``(time, cells)`` each time remembered cells were dropped because a camera saw
            past them (a forgetting :class:`PerceivedOccupancy`; empty otherwise).
    """

    mask: np.ndarray
    time: float
    cameras: tuple = ()
    points: tuple = ()
    seen: np.ndarray | None = None
    changes: tuple = ()
    forgotten: tuple = ()

    def __post_init__(self):
        # a map is made from the one before it at every frame: what it carries on unchanged (the
        # memory, read-only already) is kept as it is, not copied again
        object.__setattr__(self, "mask", kept_frozen(self.mask, dtype=bool))
        object.__setattr__(self, "seen", self.mask if self.seen is None else kept_frozen(self.seen, dtype=bool))
        object.__setattr__(self, "changes", _frozen_history(self.changes))
        object.__setattr__(self, "forgotten", _frozen_history(self.forgotten))

    @property
    def version(self) -> int:
        """How often ``seen`` changed (it grew, or cells were forgotten; 0: nothing seen yet):
        equal versions of one run, equal ``seen``."""
        return len(self.changes) + len(self.forgotten)

    def forgetting(self, freed: np.ndarray) -> "PerceivedMap":
        """This map without the remembered cells ``freed`` (bool ``grid.shape``) that this frame's
        ``mask`` does not occupy, with the drop recorded in ``forgotten``."""
        gone = np.asarray(freed, dtype=bool) & self.seen & ~self.mask
        if not gone.any():
            return self
        return PerceivedMap(mask=self.mask, time=self.time, cameras=self.cameras, points=self.points,
                            seen=self.seen & ~gone, changes=self.changes,
                            forgotten=self.forgotten + ((self.time, np.flatnonzero(gone.reshape(-1))),))

    def seen_at(self, time: float) -> np.ndarray:
        """Flat indices of the cells seen by ``time`` (s), in the order they were first seen."""
        parts = [cells for t, cells in self.changes if t <= time + 1e-9]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def followed_by(self, frame: "PerceivedMap") -> "PerceivedMap":
        """This map's memory with a new frame's ``mask``: the frame, with ``seen`` and ``changes``
        grown by the cells it occupies that were not seen before."""
        new = frame.mask & ~self.seen
        if not new.any():
            return PerceivedMap(mask=frame.mask, time=frame.time, cameras=frame.cameras, points=frame.points,
                                seen=self.seen, changes=self.changes, forgotten=self.forgotten)
        return PerceivedMap(mask=frame.mask, time=frame.time, cameras=frame.cameras, points=frame.points,
                            seen=self.seen | frame.mask, forgotten=self.forgotten,
                            changes=self.changes + ((frame.time, np.flatnonzero(new.reshape(-1))),))

    @property
    def cells(self) -> int:
        """Number of occupied cells."""
        return int(np.count_nonzero(self.mask))


def _frozen_history(entries) -> tuple:
    """``(time, cells)`` entries with float times and read-only int64 cells; an entry that already
    is one is kept as it is (the same object)."""
    return tuple(_frozen_entry(entry) for entry in entries)


def _frozen_entry(entry) -> tuple:
    time, cells = entry
    frozen = kept_frozen(cells, dtype=np.int64)
    if isinstance(entry, tuple) and type(time) is float and frozen is cells:
        return entry
    return (float(time), frozen)


# -- labels ----------------------------------------------------------------------------------------
def scene_labels(plant, scene_graph, models) -> frozenset:
    """The render labels (ints) of the perception geometries on the bodies of ``models``.

    Args:
        plant: the finalized MultibodyPlant registered with ``scene_graph``.
        scene_graph: its SceneGraph (read through its model inspector, before any context).
        models: model instance names or ``ModelInstanceIndex`` es (the arm, the table, ...).

    Raises:
        ValueError: a model instance name the plant does not have.
    """
    instances = set()
    for model in models:
        if isinstance(model, str):
            if not plant.HasModelInstanceNamed(model):
                raise ValueError(f"the plant has no model instance named {model!r}")
            model = plant.GetModelInstanceByName(model)
        instances.add(int(model))
    inspector = scene_graph.model_inspector()
    labels = set()
    for geometry_id in inspector.GetAllGeometryIds(Role.kPerception):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        if body is None or int(body.model_instance()) not in instances:
            continue
        properties = inspector.GetPerceptionProperties(geometry_id)
        if properties.HasProperty("label", "id"):
            labels.add(int(properties.GetProperty("label", "id")))
    return frozenset(labels)


def _keep_table(ignore_labels) -> np.ndarray:
    """bool (65536,) indexed by a label's uint16 bits: False for ignored labels and kEmpty."""
    table = np.ones(_LABEL_VALUES, dtype=bool)
    ignored = np.array(sorted({int(label) for label in ignore_labels} | {int(RenderLabel.kEmpty)}), dtype=np.int16)
    table[ignored.view(np.uint16)] = False
    return table


# -- points ----------------------------------------------------------------------------------------
def cloud_points(cloud: PointCloud) -> np.ndarray:
    """The (n, 3) points of a Drake PointCloud, in its order (a view of the cloud's (3, n) array)."""
    return np.asarray(cloud.xyzs()).T


def depth_image_to_points(depth, camera_info, X_WC: RigidTransform | None = None) -> np.ndarray:
    """The (H·W, 3) points in W of a depth image, by Drake's DepthImageToPointCloud (pixel order,
    non-finite rows for invalid pixels).

    Args:
        depth: an ImageDepth32F, or a float (H, W) array of depths along the optical axis, m.
        camera_info: the depth camera's CameraInfo (intrinsics).
        X_WC: the depth camera's pose in W (default: the points in the camera frame).
    """
    if not isinstance(depth, ImageDepth32F):
        array = np.asarray(depth, dtype=np.float32)
        if array.ndim != 2:
            raise ValueError(f"a depth image must be (H, W), got shape {array.shape}")
        depth = ImageDepth32F(array.shape[1], array.shape[0])
        depth.mutable_data[:, :, 0] = array
    if (depth.width(), depth.height()) != (camera_info.width(), camera_info.height()):
        raise ValueError(f"the depth image is {depth.width()} x {depth.height()} pixels, the camera "
                         f"{camera_info.width()} x {camera_info.height()}")
    converter = DepthImageToPointCloud(camera_info)  # a system and its context: ~15 µs
    context = converter.CreateDefaultContext()
    converter.depth_image_input_port().FixValue(context, depth)
    converter.camera_pose_input_port().FixValue(context, RigidTransform() if X_WC is None else X_WC)
    return cloud_points(converter.point_cloud_output_port().Eval(context)).copy()


def _label_array(labels) -> np.ndarray:
    if isinstance(labels, ImageLabel16I):
        labels = labels.data
    array = np.asarray(labels)
    if array.dtype != np.int16:
        array = array.astype(np.int16)
    return array.reshape(-1)


def select_points(points, labels, grid: Grid, ignore_labels=(), *, keep_table=None) -> np.ndarray:
    """The points to voxelize: finite, not on an ignored body, inside the grid.

    Args:
        points: (n, 3) points in W, one per pixel in pixel order (:func:`cloud_points`).
        labels: the label image (ImageLabel16I, or int (H, W) or (n,) array), pixel order.
        grid: the learner's grid.
        ignore_labels: labels whose points are dropped (:func:`scene_labels` of the arm and the
            known scene); the empty label is always dropped.
        keep_table: a precomputed lookup of ``ignore_labels`` (the system's; internal).

    Returns:
        (m, 3) float points, m <= n.

    Raises:
        ValueError: as many labels as points are needed.
    """
    points = np.asarray(points)
    labels = _label_array(labels)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) != len(labels):
        raise ValueError(f"select_points needs (n, 3) points and n labels, got points {points.shape} and "
                         f"{len(labels)} labels")
    table = _keep_table(ignore_labels) if keep_table is None else keep_table
    keep = table[labels.view(np.uint16)]
    keep &= np.isfinite(points[:, 2])  # an invalid pixel is non-finite in every coordinate
    kept = points[keep].astype(float)
    inside = np.all((kept >= grid.lower) & (kept < grid.upper), axis=1)
    return kept[inside]


# -- cells -----------------------------------------------------------------------------------------
def voxel_cells(points, grid: Grid) -> np.ndarray:
    """The distinct cells (m, 3) holding ``points`` (n, 3) (points outside the grid are dropped),
    sorted in C order of ``grid.shape``."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    index = np.floor((points - grid.lower) / grid.resolution).astype(np.int64)
    shape = np.asarray(grid.shape)
    index = index[np.all((index >= 0) & (index < shape), axis=1)]
    linear = np.unique(np.ravel_multi_index(index.T, grid.shape))
    return np.column_stack(np.unravel_index(linear, grid.shape)).astype(np.int64).reshape(-1, 3)


def fill_down(cells, grid: Grid, support_height: float | None) -> np.ndarray:
    """``cells`` (m, 3) with every cell below each of them down to the support added.

    The support cell is the one holding ``support_height`` (z, m; clipped to the grid); a cell
    below it fills nothing. None returns ``cells`` unchanged.

    Returns:
        distinct cells (m', 3), sorted in C order.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    if support_height is None or len(cells) == 0:
        return cells
    k_support = math.floor((support_height - grid.lower[2]) / grid.resolution + 1e-9)
    k_support = int(np.clip(k_support, 0, grid.shape[2] - 1))
    above = cells[cells[:, 2] >= k_support]
    if len(above) == 0:
        return cells
    columns = above[:, 0] * grid.shape[1] + above[:, 1]
    order = np.lexsort((above[:, 2], columns))
    columns, tops = columns[order], above[order, 2]
    last = np.flatnonzero(np.r_[columns[1:] != columns[:-1], True])  # the top cell of each column
    columns, tops = columns[last], tops[last]
    lengths = tops - k_support + 1
    starts = np.repeat(np.cumsum(lengths) - lengths, lengths)
    k = k_support + np.arange(int(lengths.sum())) - starts
    column = np.repeat(columns, lengths)
    filled = np.column_stack([column // grid.shape[1], column % grid.shape[1], k])
    linear = np.unique(np.ravel_multi_index(np.vstack([cells, filled]).T, grid.shape))
    return np.column_stack(np.unravel_index(linear, grid.shape)).astype(np.int64)


def ball_offsets(radius: float, resolution: float) -> np.ndarray:
    """Integer offsets (K, 3) of the cells whose centres lie within ``radius`` (m) of a cell's centre."""
    reach = int(math.floor(radius / resolution + 1e-9))
    axis = np.arange(-reach, reach + 1)
    offsets = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    return offsets[np.sum(offsets ** 2, axis=1) * resolution ** 2 <= radius ** 2 + 1e-12 * resolution ** 2]


def dilate_cells(cells, grid: Grid, radius: float, *, offsets=None) -> np.ndarray:
    """``cells`` (m, 3) grown by ``radius`` (m): every cell whose centre lies within it of one of them
    (inside the grid). The result may repeat cells (:func:`cells_mask` does not mind)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    offsets = ball_offsets(radius, grid.resolution) if offsets is None else offsets
    if len(cells) == 0 or len(offsets) <= 1:
        return cells
    grown = (cells[:, None, :] + offsets[None, :, :]).reshape(-1, 3)
    return grown[np.all((grown >= 0) & (grown < np.asarray(grid.shape)), axis=1)]


def cells_mask(cells, grid: Grid) -> np.ndarray:
    """bool ``grid.shape``, True on ``cells`` (m, 3) (inside the grid)."""
    mask = np.zeros(grid.shape, dtype=bool)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    if len(cells):
        mask.reshape(-1)[np.ravel_multi_index(cells.T, grid.shape)] = True
    return mask


def occupancy_from_views(grid: Grid, views, ignore_labels=(), params: OccupancyParams | None = None) -> np.ndarray:
    """The occupancy mask (bool ``grid.shape``) the union of camera views gives.

    Args:
        grid: the learner's grid.
        views: iterable of ``(points, labels)``: (n, 3) points in W in pixel order and the
            label image of the same camera (see :func:`select_points`).
        ignore_labels: labels of the arm and the known scene (:func:`scene_labels`).
        params: :class:`OccupancyParams` (default: 1 cm dilation, no support fill).
    """
    params = OccupancyParams() if params is None else params
    table = _keep_table(ignore_labels)
    points = [select_points(p, labels, grid, keep_table=table) for p, labels in views]
    return _mask_of(np.vstack(points) if points else np.zeros((0, 3)), grid, params)


def _mask_of(points, grid: Grid, params: OccupancyParams, offsets=None) -> np.ndarray:
    cells = fill_down(voxel_cells(points, grid), grid, params.support_height)
    return cells_mask(dilate_cells(cells, grid, params.dilation, offsets=offsets), grid)


@dataclass(frozen=True)
class OccupancyErrors:
    """A perceived mask against the true one (counts of cells).

    Attributes:
        true: cells of the truth. perceived: cells of the perceived mask.
        missed: true cells not perceived. invented: perceived cells not true.
        invented_away: invented cells farther than ``away`` (m, centre to centre) from every
            true cell (not the dilation's shell or a quantisation at the surface: a cell
            perceived where nothing is).
        away: that distance, m.
    """

    true: int
    perceived: int
    missed: int
    invented: int
    invented_away: int
    away: float

    @property
    def missed_fraction(self) -> float:
        """missed / true (0 when nothing is true)."""
        return self.missed / self.true if self.true else 0.0


def compare_occupancy(perceived, truth, grid: Grid, *, away: float = 0.03) -> OccupancyErrors:
    """Count the cells ``perceived`` (bool ``grid.shape``) misses of ``truth`` and invents beside it.

    Args:
        away: m; invented cells farther than this from ``truth`` count as ``invented_away``
            (every invented cell when ``truth`` is empty).
    """
    perceived = grid.check_shape(np.asarray(perceived, dtype=bool), "perceived")
    truth = grid.check_shape(np.asarray(truth, dtype=bool), "truth")
    invented = perceived & ~truth
    if truth.any():
        invented_away = int(np.count_nonzero(invented & (distance_from(truth, grid.resolution) > away + 1e-9)))
    else:
        invented_away = int(np.count_nonzero(invented))
    return OccupancyErrors(true=int(truth.sum()), perceived=int(perceived.sum()),
                           missed=int((truth & ~perceived).sum()), invented=int(invented.sum()),
                           invented_away=invented_away, away=float(away))


def freed_cells(cells, grid: Grid, points, camera_info, X_WD: RigidTransform, margin: float,
                known=None) -> np.ndarray:
    """Which of the remembered ``cells`` one camera sees past now.

    Each cell centre is projected into the camera (pinhole: its intrinsics and pose X_WD); the
    pixel it falls on holds a point of the cloud (pixel order, W; +inf where the ray met nothing
    within range). The cell is free when that point lies farther from the camera, along its
    optical axis, than the centre by more than ``margin``. A centre behind the camera, outside
    the image, or on a pixel whose point is NaN or nearer (something in front hides it) is not
    seen past: the camera cannot tell, and the cell is kept. Where the pixel sees the known scene
    or the arm (``known``), a point beyond the centre already frees the cell: the ray reached
    known geometry past it (a cell that rests on the table top is freed by the table seen there).

    Args:
        cells: (n,) flat (C-order) indices into ``grid.shape``.
        grid: the learner's grid.
        points: (width * height, 3) the camera's point cloud in W, pixel order (+inf: no return).
        camera_info: the camera's ``CameraInfo`` (width, height, focal lengths, centre; pixels).
        X_WD: the depth camera's pose in W.
        margin: m beyond the cell centre a point must lie for the cell to count as seen free.
        known: optional bool (width * height,), True where the pixel's label is the known scene's
            or the arm's (an ignored label).

    Returns:
        bool (n,), True where the camera sees past the cell.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1)
    freed = np.zeros(len(cells), dtype=bool)
    if len(cells) == 0:
        return freed
    centres = grid.centres_of(cells)
    X_DW = X_WD.inverse()
    R, p = X_DW.rotation().matrix(), X_DW.translation()
    in_camera = centres @ R.T + p
    z = in_camera[:, 2]
    ahead = z > 1e-6
    width, height = camera_info.width(), camera_info.height()
    u = np.full(len(cells), -1, dtype=np.int64)
    v = np.full(len(cells), -1, dtype=np.int64)
    u[ahead] = np.rint(camera_info.focal_x() * in_camera[ahead, 0] / z[ahead] + camera_info.center_x())
    v[ahead] = np.rint(camera_info.focal_y() * in_camera[ahead, 1] / z[ahead] + camera_info.center_y())
    inside = ahead & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    seen = np.asarray(points, dtype=float)[v[inside] * width + u[inside]]
    with np.errstate(invalid="ignore"):
        depth = np.where(np.isposinf(seen).any(axis=1), np.inf, (seen @ R.T + p)[:, 2])
        beyond = depth > z[inside] + margin
        if known is not None:
            beyond |= np.asarray(known, dtype=bool).reshape(-1)[v[inside] * width + u[inside]] & (depth > z[inside])
        freed[inside] = beyond
    return freed


# -- the system ------------------------------------------------------------------------------------
class PerceivedOccupancy(LeafSystem):
    """
    .. pydrake_system::

        name: PerceivedOccupancy
        input_ports:
        - <camera>_point_cloud (one pair per camera)
        - <camera>_label_image
        output_ports:
        - occupancy

    The occupancy the cameras see, on the learner's grid, remade every ``period`` seconds.

    Every ``period`` s from ``offset`` (and at initialization) it reads, for each camera, the
    point cloud in W (a ``PointCloud`` in pixel order, as ``DepthImageToPointCloud`` gives it
    with the camera's pose on its ``camera_pose`` input) and the label image (``ImageLabel16I``)
    of the same camera, and keeps in its Context (one abstract state) a :class:`PerceivedMap`:
    the mask of :func:`occupancy_from_views` over every camera and the time it was made, with
    the memory of every earlier frame (``seen``, ``changes``: a cell seen once stays). The
    update evaluates the inputs, so the sensors render only then: a simulation renders once per
    period, and the same context gives the same map.

    ``occupancy`` carries the latest :class:`PerceivedMap` (:data:`NO_OCCUPANCY` before the
    first; :func:`fml_drake.systems.values.present` turns it into ``PerceivedMap | None``).

    Args:
        grid: the learner's :class:`~fml_drake.grid.Grid`.
        cameras: the cameras' names (the ports' prefixes), distinct.
        period: s between updates (1 / the cameras' fps).
        ignore_labels: labels of the arm and the known scene (:func:`scene_labels`).
        params: :class:`OccupancyParams` (default: 1 cm dilation, no support fill).
        offset: s, time of the first periodic update.
        forget: the intrinsics (``CameraInfo``) of each camera, by name, to forget what is seen
            free again (None: a cell once seen stays). Each camera then also has an input
            ``<camera>_X_WD`` (``RigidTransform``, its pose), and at each update a remembered
            cell that this frame does not occupy is dropped when a camera sees past it
            (:func:`freed_cells`, ``forget_margin``; past the centre is enough where the pixel
            sees an ignored label, the known scene or the arm); cells hidden from every camera
            are kept.
        forget_margin: m (default: the dilation plus one and a half cells).
    """

    def __init__(self, *, grid: Grid, cameras, period: float, ignore_labels=(), params: OccupancyParams | None = None,
                 offset: float = 0.0, forget: dict | None = None, forget_margin: float | None = None):
        super().__init__()
        cameras = tuple(cameras)
        if not cameras or len(set(cameras)) != len(cameras) or not all(isinstance(c, str) and c for c in cameras):
            raise ValueError(f"PerceivedOccupancy needs distinct, non-empty camera names, got {list(cameras)}")
        if not (math.isfinite(period) and period > 0 and math.isfinite(offset) and offset >= 0):
            raise ValueError(f"PerceivedOccupancy needs period > 0 and offset >= 0 (s), got {period}, {offset}")
        self.grid = grid
        self.cameras = cameras
        self.period = float(period)
        self.params = OccupancyParams() if params is None else params
        self.ignore_labels = frozenset(int(label) for label in ignore_labels)
        self._keep_table = _keep_table(self.ignore_labels)
        self._offsets = ball_offsets(self.params.dilation, grid.resolution)
        self._cloud_ports, self._label_ports = [], []
        for name in cameras:
            self._cloud_ports.append(
                self.DeclareAbstractInputPort(f"{name}_point_cloud", AbstractValue.Make(PointCloud())))
            self._label_ports.append(
                self.DeclareAbstractInputPort(f"{name}_label_image", AbstractValue.Make(ImageLabel16I())))
        self.forget = None if forget is None else {name: forget[name] for name in cameras}
        self.forget_margin = (self.params.dilation + 1.5 * grid.resolution) if forget_margin is None \
            else float(forget_margin)
        self._pose_ports = []
        if self.forget is not None:
            self._pose_ports = [self.DeclareAbstractInputPort(f"{name}_X_WD", AbstractValue.Make(RigidTransform()))
                                for name in cameras]
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(NO_OCCUPANCY))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, float(offset), self._update)
        self.DeclareAbstractOutputPort("occupancy", lambda: AbstractValue.Make(NO_OCCUPANCY), self._calc_occupancy,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})

    def perceive(self, context) -> PerceivedMap:
        """The :class:`PerceivedMap` of the inputs in ``context`` now (what an update keeps)."""
        points, counts, clouds, knowns = [], [], [], []
        for name, cloud_port, label_port in zip(self.cameras, self._cloud_ports, self._label_ports):
            cloud = cloud_points(cloud_port.Eval(context))
            clouds.append(cloud)
            labels = label_port.Eval(context)
            if self.forget is not None:
                values = _label_array(labels).view(np.uint16)
                knowns.append(~self._keep_table[values] & (values != np.uint16(int(RenderLabel.kEmpty))))
            if len(cloud) != labels.width() * labels.height():
                raise ValueError(f"camera {name!r}: the point cloud has {len(cloud)} points, the label image "
                                 f"{labels.width()} x {labels.height()} pixels (the cloud must keep pixel order)")
            kept = select_points(cloud, labels, self.grid, keep_table=self._keep_table)
            points.append(kept)
            counts.append(len(kept))
        mask = _mask_of(np.vstack(points), self.grid, self.params, self._offsets)
        frame = PerceivedMap(mask=mask, time=context.get_time(), cameras=self.cameras, points=tuple(counts),
                             seen=np.zeros(self.grid.shape, dtype=bool))
        before = self.state(context)
        after = frame.followed_by(frame) if not before else before.followed_by(frame)
        if self.forget is None or not before:
            return after
        remembered = np.flatnonzero((after.seen & ~after.mask).reshape(-1))
        freed = np.zeros(len(remembered), dtype=bool)
        for name, cloud, known, pose_port in zip(self.cameras, clouds, knowns, self._pose_ports):
            freed |= freed_cells(remembered, self.grid, cloud, self.forget[name], pose_port.Eval(context),
                                 self.forget_margin, known=known)
        mask = np.zeros(self.grid.shape, dtype=bool)
        mask.reshape(-1)[remembered[freed]] = True
        return after.forgetting(mask)

    def state(self, context):
        """The :class:`PerceivedMap` in ``context`` (:data:`NO_OCCUPANCY` before the first update)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context, state):
        state.get_mutable_abstract_state(self._state_index).set_value(self.perceive(context))
        return EventStatus.Succeeded()

    def _calc_occupancy(self, context, output):
        output.set_value(self.state(context))


def add_perceived_occupancy(builder, rigs, *, grid: Grid, ignore_labels=(), params: OccupancyParams | None = None,
                            period: float | None = None, offset: float | None = None,
                            name: str = "perceived_occupancy", forget: bool = False):
    """Add a :class:`PerceivedOccupancy` fed by the cameras ``rigs``
    (:func:`~fml_drake.systems.perception.cameras.add_cameras`).

    Per camera, a ``DepthImageToPointCloud`` (its intrinsics, ``depth_image_32f`` in and the
    sensor's ``body_pose_in_world``, X_WD, as the camera pose) feeds ``<camera>_point_cloud``;
    the sensor's ``label_image`` feeds ``<camera>_label_image``.

    Args:
        builder: the DiagramBuilder holding the sensors.
        rigs: the :class:`~fml_drake.systems.perception.cameras.CameraRig` s.
        grid, ignore_labels, params: as :class:`PerceivedOccupancy`.
        period: s between updates (default: 1 / the highest fps of the rigs' configs).
        offset: s, time of the first periodic update (default: the earliest ``capture_offset``).
        name: the system's name.
        forget: forget cells a camera sees past again (the rigs' intrinsics and poses are
            connected; see :class:`PerceivedOccupancy`).

    Returns:
        ``(system, converters)``: the PerceivedOccupancy and the DepthImageToPointCloud systems
        by camera name.
    """
    rigs = list(rigs)
    if period is None:
        period = 1.0 / max(rig.config.fps for rig in rigs)
    if offset is None:
        offset = min(rig.config.capture_offset for rig in rigs)
    infos = {rig.name: rig.camera_info for rig in rigs} if forget else None
    system = builder.AddSystem(PerceivedOccupancy(grid=grid, cameras=[rig.name for rig in rigs], period=period,
                                                  ignore_labels=ignore_labels, params=params, offset=offset,
                                                  forget=infos))
    system.set_name(name)
    converters = {}
    for rig in rigs:
        converter = builder.AddSystem(DepthImageToPointCloud(rig.camera_info))
        converter.set_name(f"{rig.name}_point_cloud")
        builder.Connect(rig.sensor.depth_image_32F_output_port(), converter.depth_image_input_port())
        builder.Connect(rig.sensor.body_pose_in_world_output_port(), converter.camera_pose_input_port())
        builder.Connect(converter.point_cloud_output_port(), system.GetInputPort(f"{rig.name}_point_cloud"))
        builder.Connect(rig.sensor.label_image_output_port(), system.GetInputPort(f"{rig.name}_label_image"))
        if forget:
            builder.Connect(rig.sensor.body_pose_in_world_output_port(), system.GetInputPort(f"{rig.name}_X_WD"))
        converters[rig.name] = converter
    return system, converters
