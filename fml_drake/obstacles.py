"""Occupancy grids from solid shapes, without Drake.

A cell is **occupied** when its closed cube (edge ``grid.resolution``, optionally grown by
``padding`` on every side) overlaps the solid shape: the grid over-approximates every
obstacle, never under-approximates it. Shapes are given in the grid's world frame W by a
pose ``X_WS`` (a 4x4 homogeneous matrix) and their own dimensions; the conventions follow
SceneGraph's (box centred on its frame, cylinder and capsule along the frame's z axis, mesh
vertices in the shape frame).

How each shape is voxelised:

- ``Box``: exact. An axis-aligned box is an interval test per axis (a few milliseconds for a
  150^3 grid); a rotated box uses the separating-axis theorem (15 axes) on the cells of its
  bounding box.
- ``Sphere``: exact (distance from the centre to the nearest point of each cube).
- ``Cylinder``, ``Capsule``: python-fcl box-vs-solid queries on the cells of the shape's
  bounding box.
- ``Mesh``: treated as a closed surface. Cells the surface passes through come from python-fcl
  (box vs triangle mesh); cells enclosed by it are filled by ray parity along x at the
  cell centres.

Arrays follow the package notation: occupancy arrays have ``grid.shape`` and index
``[i, j, k]`` along x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np

from fml_drake.grid import Grid

__all__ = ["Box", "Sphere", "Cylinder", "Capsule", "Mesh", "occupancy", "shape_occupancy"]


def _pose(X_WS) -> np.ndarray:
    if X_WS is None:
        return np.eye(4)
    X = np.asarray(X_WS, dtype=float)
    if X.shape != (4, 4):
        raise ValueError(f"a shape pose X_WS must be a 4x4 homogeneous matrix, got shape {X.shape}")
    R = X[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError("the rotation part of X_WS is not a proper rotation matrix")
    return X


def _positive(value, name: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value}")
    return value


@dataclass(frozen=True)
class Box:
    """A solid box of full edge lengths ``size`` (x, y, z) centred on its frame S."""

    size: tuple
    X_WS: np.ndarray = field(default=None)

    def __post_init__(self):
        size = np.asarray(self.size, dtype=float).reshape(-1)
        if size.shape != (3,):
            raise ValueError(f"Box size must have 3 entries, got {size.tolist()}")
        for value in size:
            _positive(value, "Box size")
        object.__setattr__(self, "size", tuple(size))
        object.__setattr__(self, "X_WS", _pose(self.X_WS))


@dataclass(frozen=True)
class Sphere:
    """A solid ball of ``radius`` centred on its frame S."""

    radius: float
    X_WS: np.ndarray = field(default=None)

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive(self.radius, "Sphere radius"))
        object.__setattr__(self, "X_WS", _pose(self.X_WS))


@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder of ``radius`` and ``length`` along z, centred on its frame S."""

    radius: float
    length: float
    X_WS: np.ndarray = field(default=None)

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive(self.radius, "Cylinder radius"))
        object.__setattr__(self, "length", _positive(self.length, "Cylinder length"))
        object.__setattr__(self, "X_WS", _pose(self.X_WS))


@dataclass(frozen=True)
class Capsule:
    """A solid capsule: a cylinder of ``radius`` and ``length`` along z with hemispherical caps."""

    radius: float
    length: float
    X_WS: np.ndarray = field(default=None)

    def __post_init__(self):
        object.__setattr__(self, "radius", _positive(self.radius, "Capsule radius"))
        object.__setattr__(self, "length", _positive(self.length, "Capsule length"))
        object.__setattr__(self, "X_WS", _pose(self.X_WS))


@dataclass(frozen=True)
class Mesh:
    """A closed triangle mesh: ``vertices`` (n, 3) in frame S, ``faces`` (m, 3) vertex indices."""

    vertices: np.ndarray
    faces: np.ndarray
    X_WS: np.ndarray = field(default=None)

    def __post_init__(self):
        vertices = np.asarray(self.vertices, dtype=float)
        faces = np.asarray(self.faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 4:
            raise ValueError(f"Mesh vertices must have shape (n >= 4, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) < 4:
            raise ValueError(f"Mesh faces must have shape (m >= 4, 3), got {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError("Mesh faces index vertices that do not exist")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "X_WS", _pose(self.X_WS))

    def world_vertices(self) -> np.ndarray:
        return self.vertices @ self.X_WS[:3, :3].T + self.X_WS[:3, 3]


def occupancy(grid: Grid, shapes, padding: float = 0.0) -> np.ndarray:
    """Occupancy of a 3-D grid by a collection of solid shapes.

    Args:
        grid: a 3-D :class:`~fml_drake.grid.Grid`.
        shapes: iterable of :class:`Box`, :class:`Sphere`, :class:`Cylinder`,
            :class:`Capsule`, :class:`Mesh` (world frame W = grid frame).
        padding: grow every cell by this distance (world units, >= 0) on each side, i.e.
            mark cells within ``padding`` of a shape (approximately, by cube growth).

    Returns:
        bool array of ``grid.shape``, True where a cell overlaps any shape.
    """
    if grid.ndim != 3:
        raise ValueError(f"occupancy needs a 3-D grid, got a {grid.ndim}-D one")
    padding = float(padding)
    if not np.isfinite(padding) or padding < 0:
        raise ValueError(f"padding must be a finite number >= 0, got {padding}")
    out = np.zeros(grid.shape, dtype=bool)
    for shape in shapes:
        shape_occupancy(grid, shape, padding=padding, out=out)
    return out


def shape_occupancy(grid: Grid, shape, padding: float = 0.0, out: np.ndarray | None = None) -> np.ndarray:
    """Mark the cells overlapping one shape into ``out`` (created if None) and return it."""
    if out is None:
        out = np.zeros(grid.shape, dtype=bool)
    half = 0.5 * grid.resolution + padding
    if isinstance(shape, Box):
        _mark_box(grid, shape, half, out)
    elif isinstance(shape, Sphere):
        _mark_sphere(grid, shape, half, out)
    elif isinstance(shape, (Cylinder, Capsule)):
        _mark_with_fcl(grid, shape, half, out)
    elif isinstance(shape, Mesh):
        _mark_with_fcl(grid, shape, half, out)
        _fill_mesh_interior(grid, shape, out)
    else:
        raise TypeError(f"unsupported shape type {type(shape).__name__}; use Box, Sphere, Cylinder, Capsule or Mesh")
    return out


# -- helpers ---------------------------------------------------------------------------


def _world_half_extent(shape) -> np.ndarray:
    """Half size of the shape's world-axis-aligned bounding box (about its frame origin)."""
    R = shape.X_WS[:3, :3]
    if isinstance(shape, Box):
        return np.abs(R) @ (0.5 * np.asarray(shape.size))
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius)
    if isinstance(shape, Cylinder):
        return np.abs(R) @ np.array([shape.radius, shape.radius, 0.5 * shape.length])
    if isinstance(shape, Capsule):
        return np.abs(R[:, 2]) * 0.5 * shape.length + shape.radius
    raise TypeError(type(shape).__name__)


def _cell_range(grid: Grid, low: np.ndarray, high: np.ndarray, half: float):
    """Index slices of the cells whose (grown) cubes may overlap the world box [low, high]."""
    h = grid.resolution
    # cell i's grown cube spans [lower + (i + 0.5) h - half, ... + half]; a cube that only
    # touches the box (shares a face) does not overlap it
    tolerance = 1e-9
    first = np.floor((low - half - grid.lower) / h - 0.5 + tolerance).astype(np.int64) + 1
    last = np.ceil((high + half - grid.lower) / h - 0.5 - tolerance).astype(np.int64) - 1
    first = np.maximum(first, 0)
    last = np.minimum(last, np.asarray(grid.shape) - 1)
    if np.any(last < first):
        return None
    return tuple(slice(int(a), int(b) + 1) for a, b in zip(first, last))


def _centres(grid: Grid, cells) -> list[np.ndarray]:
    return [grid.lower[a] + (np.arange(s.start, s.stop) + 0.5) * grid.resolution for a, s in enumerate(cells)]


def _mark_box(grid: Grid, box: Box, half: float, out: np.ndarray) -> None:
    R = box.X_WS[:3, :3]
    centre = box.X_WS[:3, 3]
    e = 0.5 * np.asarray(box.size)
    extent = np.abs(R) @ e
    cells = _cell_range(grid, centre - extent, centre + extent, half)
    if cells is None:
        return
    axis_aligned = np.allclose(np.abs(R) @ np.abs(R).T, np.eye(3), atol=1e-12) and np.allclose(
        np.abs(R), np.round(np.abs(R)), atol=1e-12
    )
    if axis_aligned:
        # the bounding range is the exact answer for boxes aligned with the grid
        out[cells] = True
        return
    xs, ys, zs = _centres(grid, cells)
    C = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3) - centre
    separated = np.zeros(len(C), dtype=bool)
    axes = [np.eye(3)[i] for i in range(3)] + [R[:, j] for j in range(3)]
    for i in range(3):
        for j in range(3):
            cross = np.cross(np.eye(3)[i], R[:, j])
            if np.linalg.norm(cross) > 1e-9:
                axes.append(cross / np.linalg.norm(cross))
    for L in axes:
        radius_cell = half * np.sum(np.abs(L))
        radius_box = np.sum(e * np.abs(L @ R))
        separated |= np.abs(C @ L) >= radius_cell + radius_box - 1e-12
    block = out[cells]
    block |= (~separated).reshape(block.shape)
    out[cells] = block


def _mark_sphere(grid: Grid, sphere: Sphere, half: float, out: np.ndarray) -> None:
    centre = sphere.X_WS[:3, 3]
    r = sphere.radius
    cells = _cell_range(grid, centre - r, centre + r, half)
    if cells is None:
        return
    gaps = [np.maximum(np.abs(axis - c) - half, 0.0) for axis, c in zip(_centres(grid, cells), centre)]
    squared = gaps[0][:, None, None] ** 2 + gaps[1][None, :, None] ** 2 + gaps[2][None, None, :] ** 2
    block = out[cells]
    block |= squared < r * r
    out[cells] = block


def _fcl_object(shape):

    if isinstance(shape, Cylinder):
        geometry = fcl.Cylinder(shape.radius, shape.length)
    elif isinstance(shape, Capsule):
        geometry = fcl.Capsule(shape.radius, shape.length)
    else:
        geometry = fcl.BVHModel()
        geometry.beginModel(len(shape.vertices), len(shape.faces))
        geometry.addSubModel(shape.vertices, shape.faces)
        geometry.endModel()
    transform = fcl.Transform(shape.X_WS[:3, :3], shape.X_WS[:3, 3])
    return fcl.CollisionObject(geometry, transform)


def _mark_with_fcl(grid: Grid, shape, half: float, out: np.ndarray) -> None:

    if isinstance(shape, Mesh):
        vertices = shape.world_vertices()
        low, high = vertices.min(axis=0), vertices.max(axis=0)
    else:
        centre = shape.X_WS[:3, 3]
        extent = _world_half_extent(shape)
        low, high = centre - extent, centre + extent
    cells = _cell_range(grid, low, high, half)
    if cells is None:
        return
    target = _fcl_object(shape)
    probe = fcl.CollisionObject(fcl.Box(2 * half, 2 * half, 2 * half), fcl.Transform())
    request = fcl.CollisionRequest()
    xs, ys, zs = _centres(grid, cells)
    offset = np.array([s.start for s in cells])
    for a, x in enumerate(xs):
        for b, y in enumerate(ys):
            for c, z in enumerate(zs):
                probe.setTranslation(np.array([x, y, z]))
                if fcl.collide(probe, target, request, fcl.CollisionResult()):
                    out[offset[0] + a, offset[1] + b, offset[2] + c] = True


def _fill_mesh_interior(grid: Grid, mesh: Mesh, out: np.ndarray) -> None:
    """Mark cells whose centre lies inside the closed mesh (parity of +x ray crossings)."""
    vertices = mesh.world_vertices()
    triangles = vertices[mesh.faces]  # (m, 3 corners, 3)
    cells = _cell_range(grid, vertices.min(axis=0), vertices.max(axis=0), 0.0)
    if cells is None:
        return
    xs, ys, zs = _centres(grid, cells)
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    # barycentric test of the (y, z) projection; the ray runs along +x
    denominator = (b[:, 1] - a[:, 1]) * (c[:, 2] - a[:, 2]) - (c[:, 1] - a[:, 1]) * (b[:, 2] - a[:, 2])
    usable = np.abs(denominator) > 1e-15
    a, b, c, denominator = a[usable], b[usable], c[usable], denominator[usable]
    Y, Z = np.meshgrid(ys, zs, indexing="ij")
    # tiny irrational shift keeps rays off shared edges and vertices
    Y = Y.reshape(-1, 1) + 1.234567e-7 * grid.resolution
    Z = Z.reshape(-1, 1) + 2.345678e-7 * grid.resolution
    u = ((b[:, 1] - Y) * (c[:, 2] - Z) - (c[:, 1] - Y) * (b[:, 2] - Z)) / denominator
    v = ((c[:, 1] - Y) * (a[:, 2] - Z) - (a[:, 1] - Y) * (c[:, 2] - Z)) / denominator
    w = 1.0 - u - v
    hit = (u >= 0) & (v >= 0) & (w >= 0)
    x_hit = u * a[:, 0] + v * b[:, 0] + w * c[:, 0]  # (n_rays, m)
    x_hit = np.where(hit, x_hit, -np.inf)  # misses never count as crossings
    crossings = (x_hit[:, None, :] > xs[None, :, None]).sum(axis=2)  # (n_rays, n_x)
    inside = (crossings % 2 == 1).reshape(len(ys), len(zs), len(xs)).transpose(2, 0, 1)
    block = out[cells]
    block |= inside
    out[cells] = block
