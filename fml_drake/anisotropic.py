r"""Direction-aware FML: a Riemannian metric along the demonstrations, its eikonal solver, geodesics.

The isotropic learner moves a wave at speed ``F`` in every direction, so inside a
demonstration's tube the fastest path runs like a taut string and cuts corners. Here
travel *along* the demonstrations is made cheaper than travel *across* them: the cost
of a small displacement ``v`` at ``x`` is :math:`\|v\|_{M(x)} = \sqrt{v^\top M(x) v}`
with

.. math::

    M(x) = \frac{1}{F(x)^2}\left(\frac{t t^\top}{a^2} + (I - t t^\top)\right)

inside the tube (``t`` the unit tangent of the nearby demonstrations, ``a >= 1`` the
along/across speed ratio) and :math:`M = I / F^2` elsewhere. The arrival time ``T`` of
a wave from the goal solves the anisotropic eikonal equation

.. math::

    \|\nabla T(x)\|_{M(x)^{-1}} = \sqrt{\nabla T^\top M^{-1} \nabla T} = 1,
    \qquad T(\text{goal}) = 0,

and a reproduction descends along the geodesic direction :math:`-M^{-1}\nabla T`
(not :math:`-\nabla T`, which is only right for isotropic metrics).

The four steps, one function each:

1. :func:`tangent_field` — unit tangents of the demonstrations near each tube cell;
2. :func:`riemannian_metric` — the metric tensors ``M``;
3. :func:`riemannian_travel_time` — ``T`` from a seed point (kept at its sub-cell position);
4. :func:`geodesic_path` — the path from a start to the goal.

**The solver.** :func:`riemannian_travel_time` discretises the eikonal equation with a
semi-Lagrangian (Hopf-Lax) update over a many-neighbour stencil,

.. math::

    T(x) = \min_{y \in \partial S(x)} \; T_I(y) + \|y - x\|_{M(x)},

where :math:`\partial S(x)` is the polygon (2-D) or triangulated surface (3-D) through the
stencil neighbours of ``x`` and :math:`T_I` interpolates ``T`` linearly on each of its
segments / triangles; the minimum over a segment or a triangle has a closed form. The
scheme is monotone and consistent for any anisotropy but not causal, so it is solved by
a label-correcting march (an adaptive Gauss-Seidel iteration ordered by a heap): a cell
whose value drops is queued again, until no value can drop any more. The result is the
fixed point of the discrete equations, first-order accurate. Stencils: in 2-D all
primitive offsets with ``max(|i|, |j|) <= stencil_radius`` (8, 16 or 32 neighbours),
in 3-D the 26 neighbours with the cube surface cut into 48 triangles. A wider stencil
resolves strong anisotropy better where the metric is smooth; but each update prices
the whole step with the metric of the cell it updates, so in a tube only one or two
cells wide a long step can cross slow cells at the tube's price — there the
8-neighbour stencil (``stencil_radius=1``) follows the demonstrations more closely. A stencil piece is used only if no blocked cell
touches it, so the wave never jumps a wall or cuts an obstacle's corner.

Array conventions follow :mod:`fml_drake.grid`: cell arrays index ``[i, j(, k)]`` along
x, y(, z); points are ``(n, d)`` in world units; ``h`` is ``grid.resolution``. Blocked
cells (``F = 0``) carry an infinite metric and an infinite arrival time.
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from fml_drake._jit import njit
from fml_drake._cells import segment_clear
from fml_drake._heap import pop, push_or_decrease
from fml_drake.grid import Grid, as_points

from fml_drake.paths import NoPathError

__all__ = [
    "GeodesicTracer",
    "NoPathError",
    "geodesic_path",
    "riemannian_metric",
    "riemannian_travel_time",
    "tube_metric",
    "tangent_field",
    "tangents_at",
]

DEFAULT_STENCIL_RADIUS = 1
"""The stencil of every function here and of the learner unless told otherwise: the 8
neighbours in 2-D, 26 in 3-D (see the module docstring for when 2 or 3 is better)."""

# elements of the per-chunk (cells, k, d) arrays of tangent_field
_TANGENT_CHUNK_ELEMENTS = 1 << 22

# steps a geodesic descent may take per cell of the grid and cell of step length: a cap
# on its time and memory whatever T says
_STEPS_PER_CELL = 3.0

# ---------------------------------------------------------------------------
# 1. Tangents of the demonstrations
# ---------------------------------------------------------------------------


def _sample_tangents(demonstration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and unit tangents (central differences) of one demonstration's samples.

    Samples where the demonstration does not move (repeated points, a resting end)
    have no direction and are dropped.
    """
    if len(demonstration) < 2:
        return demonstration[:0], demonstration[:0]
    difference = np.gradient(demonstration, axis=0)
    length = np.linalg.norm(difference, axis=1)
    scale = np.max(np.ptp(demonstration, axis=0))
    moving = length > 1e-12 * max(scale, 1e-300)
    return demonstration[moving], difference[moving] / length[moving, None]


def tangent_field(
    grid: Grid,
    demonstrations: Sequence[np.ndarray],
    region_mask: np.ndarray,
    k: int = 8,
) -> np.ndarray:
    r"""Unit direction of the demonstrations near each cell of a region.

    Each demonstration sample gets the unit tangent of its polyline (central
    differences). A cell of ``region_mask`` takes the ``k`` samples nearest to its centre
    (over all demonstrations, a :class:`scipy.spatial.cKDTree` query), flips each
    tangent to agree in sign with the nearest sample's tangent, and averages them, so
    that overlapping demonstrations — or one demonstration passing back the other way —
    are smoothed instead of cancelling. Where the average vanishes the nearest sample's
    tangent is kept. The sign of ``t`` is arbitrary: the metric only uses :math:`t t^\top`.

    Parameters
    ----------
    grid : Grid
        The d-dimensional grid (d = 2 or 3).
    demonstrations : sequence of array, shape (n_i, d)
        Demonstrated paths in world units, samples in order of travel.
    region_mask : bool array, shape grid.shape
        Cells that get a tangent (the tube around the demonstrations).
    k : int
        Number of nearest samples averaged per cell. 8 suits tubes of 0–1 cells
        (see the LASA study in ``benchmarks/bench_anisotropic.py``); more smooths
        over a wider tube.

    Returns
    -------
    tangents : array, shape grid.shape + (d,)
        Unit vectors inside ``region_mask``, zero outside it.
    """
    region_mask = grid.check_shape(region_mask, "region_mask").astype(bool)
    tangents = np.zeros(grid.shape + (grid.ndim,))
    cells = np.argwhere(region_mask)
    tangents[tuple(cells.T)] = tangents_at(grid, demonstrations, cells, k)
    return tangents


def tangents_at(grid: Grid, demonstrations: Sequence[np.ndarray], cells: np.ndarray, k: int = 8) -> np.ndarray:
    """The tangents of :func:`tangent_field` at given cells only.

    Parameters
    ----------
    grid : Grid
        The d-dimensional grid (d = 2 or 3).
    demonstrations : sequence of array, shape (n_i, d)
        Demonstrated paths in world units.
    cells : int array, shape (n, d)
        Cell indices.
    k : int
        Number of nearest samples averaged per cell.

    Returns
    -------
    tangents : array, shape (n, d)
        Unit vectors.
    """
    d = grid.ndim
    if d not in (2, 3):
        raise ValueError(f"tangent_field is defined in 2-D and 3-D, not {d}-D")
    k = int(k)
    if k < 1:
        raise ValueError(f"k must be a positive number of samples, got {k}")
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, d)
    positions, directions = [], []
    for n, demonstration in enumerate(demonstrations):
        points = as_points(demonstration, d, f"demonstrations[{n}]")
        p, t = _sample_tangents(points)
        positions.append(p)
        directions.append(t)
    positions = np.concatenate(positions, axis=0) if positions else np.zeros((0, d))
    directions = np.concatenate(directions, axis=0) if directions else np.zeros((0, d))
    tangents = np.zeros((len(cells), d))
    if len(cells) == 0:
        return tangents
    if len(positions) == 0:
        raise ValueError("the demonstrations have no moving samples to take a direction from")
    k = min(k, len(positions))
    tree = cKDTree(positions)
    # cells in chunks, so the (cells, k, d) arrays stay bounded whatever the tube's size
    chunk = max(1, _TANGENT_CHUNK_ELEMENTS // (k * d))
    for first in range(0, len(cells), chunk):
        part = cells[first:first + chunk]
        centres = grid.lower + (part + 0.5) * grid.resolution
        _, nearest = tree.query(centres, k=k)
        nearest = nearest.reshape(len(part), k)
        samples = directions[nearest]  # (n_cells, k, d), nearest first
        sign = np.where(np.einsum("nkd,nd->nk", samples, samples[:, 0]) < 0.0, -1.0, 1.0)
        mean = np.einsum("nk,nkd->nd", sign, samples)
        length = np.linalg.norm(mean, axis=1)
        degenerate = length < 1e-9 * k
        mean[degenerate] = samples[degenerate, 0]
        length[degenerate] = 1.0
        tangents[first:first + len(part)] = mean / length[:, None]
    return tangents


# ---------------------------------------------------------------------------
# 2. The metric
# ---------------------------------------------------------------------------


def riemannian_metric(
    speed: np.ndarray,
    tangents: np.ndarray,
    anisotropy: float,
    region_mask: np.ndarray,
) -> np.ndarray:
    r"""Per-cell metric tensors that make travel along the demonstrations cheaper.

    .. math::

        M = \frac{1}{F^2}\left(\frac{t t^\top}{a^2} + (I - t t^\top)\right)
        \quad\text{in the region},\qquad M = \frac{I}{F^2}\quad\text{elsewhere}.

    Moving a length ``l`` along ``t`` costs ``l / (a F)``, across it ``l / F``. With
    ``a = 1`` the result is exactly the isotropic metric :math:`I / F^2`. Region cells
    whose tangent is zero get the isotropic metric too.

    Parameters
    ----------
    speed : array, shape grid.shape
        Speed map F >= 0 (world length per unit time). Cells with ``F = 0`` are blocked.
    tangents : array, shape grid.shape + (d,)
        Unit tangents (e.g. from :func:`tangent_field`); only read inside ``region_mask``.
    anisotropy : float
        ``a >= 1``, the ratio of the speed along ``t`` to the speed across it.
    region_mask : bool array, shape grid.shape
        Cells where the metric is anisotropic.

    Returns
    -------
    metric : array, shape grid.shape + (d, d)
        Symmetric positive definite tensors, units (time / length)². Blocked cells hold
        ``+inf`` on the diagonal (and 0 off it); every solver here treats a cell with a
        non-finite metric as an obstacle.
    """
    speed = np.asarray(speed, dtype=float)
    d = speed.ndim
    tangents = np.asarray(tangents, dtype=float)
    region_mask = np.asarray(region_mask, dtype=bool)
    if tangents.shape != speed.shape + (d,):
        raise ValueError(f"tangents must have shape {speed.shape + (d,)}, got {tangents.shape}")
    if region_mask.shape != speed.shape:
        raise ValueError(f"region_mask must have shape {speed.shape}, got {region_mask.shape}")
    if not np.all(np.isfinite(speed)) or np.any(speed < 0):
        raise ValueError("speed must be finite and non-negative (0 marks obstacles)")
    a = float(anisotropy)
    if not np.isfinite(a) or a < 1.0:
        raise ValueError(f"anisotropy must be a finite number >= 1, got {anisotropy}")
    blocked = speed == 0
    with np.errstate(divide="ignore"):
        inverse_square = np.where(blocked, 0.0, 1.0 / np.where(blocked, 1.0, speed) ** 2)
    metric = np.zeros(speed.shape + (d, d))
    for axis in range(d):
        metric[..., axis, axis] = 1.0
    # I + (1/a² - 1) t tᵀ: the coefficient is exactly 0 at a = 1, so a = 1 is exactly I.
    coefficient = 1.0 / (a * a) - 1.0
    if coefficient != 0.0:
        t = np.where(region_mask[..., None], tangents, 0.0)
        norm = np.linalg.norm(t, axis=-1, keepdims=True)
        t = np.divide(t, norm, out=np.zeros_like(t), where=norm > 0)
        metric += coefficient * t[..., :, None] * t[..., None, :]
    metric *= inverse_square[..., None, None]
    for axis in range(d):
        metric[..., axis, axis][blocked] = np.inf
    return metric


def tube_metric(
    grid: Grid,
    demonstrations: Sequence[np.ndarray],
    aoi_cells: float,
    sat: float,
    anisotropy: float,
    k: int = 8,
    blocked: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The metric of a plain tube round the demonstrations, for studies of the solver.

    Every cell within ``aoi_cells`` (Euclidean, in cells) of a demonstration's polyline is
    the tube, with F = 1 and the tangents of :func:`tangent_field` (``k`` samples); the
    rest has F = ``sat``, and ``blocked`` cells F = 0. This is not Algorithm 1's map (no
    depth rescale, no saturation wave): the learner builds that one.

    Returns ``(metric, speed)``: :func:`riemannian_metric`'s tensors and the speed map.
    """
    painted = np.zeros(grid.shape, bool)
    for demonstration in demonstrations:
        grid.rasterize(demonstration, out=painted)
    tube = ndimage.distance_transform_edt(~painted) <= aoi_cells
    speed = np.where(tube, 1.0, sat)
    if blocked is not None:
        speed[np.asarray(blocked, dtype=bool)] = 0.0
    tangents = tangent_field(grid, demonstrations, tube, k=k)
    return riemannian_metric(speed, tangents, anisotropy, tube), speed


# ---------------------------------------------------------------------------
# 3. The eikonal solver
# ---------------------------------------------------------------------------


def _cells_touching(simplex: np.ndarray, subdivisions: int) -> np.ndarray:
    """Integer offsets of the cells whose closed cube meets the simplex conv(0, simplex rows).

    Sampled on a barycentric lattice fine enough to hit the touch points of lattice
    simplices of this size (they sit at half-integers), so shared corners count as
    touching: the conservative choice for obstacles.
    """
    vertices = np.vstack([np.zeros(simplex.shape[1]), simplex]).astype(float)
    m = len(vertices)
    grids = np.meshgrid(*[np.arange(subdivisions + 1)] * (m - 1), indexing="ij")
    weights = np.stack([g.ravel() for g in grids], axis=1)
    weights = weights[weights.sum(axis=1) <= subdivisions]
    weights = np.hstack([subdivisions - weights.sum(axis=1, keepdims=True), weights]) / subdivisions
    points = weights @ vertices
    low = np.floor(points.min(axis=0) - 0.5).astype(int)
    high = np.ceil(points.max(axis=0) + 0.5).astype(int)
    candidates = np.stack(
        np.meshgrid(*[np.arange(lo, hi + 1) for lo, hi in zip(low, high)], indexing="ij"), axis=-1
    ).reshape(-1, simplex.shape[1])
    touching = []
    for cell in candidates:
        if np.any(np.max(np.abs(points - cell), axis=1) <= 0.5 + 1e-9):
            if np.any(cell != 0):
                touching.append(cell)
    return np.asarray(touching, dtype=np.int64).reshape(-1, simplex.shape[1])


def _csr(lists: list) -> tuple[np.ndarray, np.ndarray]:
    pointer = np.zeros(len(lists) + 1, dtype=np.int64)
    pointer[1:] = np.cumsum([len(x) for x in lists])
    flat = np.concatenate([np.asarray(x, dtype=np.int64).reshape(-1) for x in lists]) if lists else np.zeros(0, np.int64)
    return pointer, flat


def _stencil_pieces(ndim: int, radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stencil's offsets, in 2-D sorted by angle, its edges and (3-D) its triangles."""
    if ndim == 2:
        r = radius
        offsets = [
            (i, j)
            for i in range(-r, r + 1)
            for j in range(-r, r + 1)
            if (i, j) != (0, 0) and np.gcd(i, j) == 1
        ]
        offsets.sort(key=lambda o: np.arctan2(o[1], o[0]))
        offsets = np.asarray(offsets, dtype=np.int64)
        n = len(offsets)
        edges = np.asarray([(q, (q + 1) % n) for q in range(n)], dtype=np.int64)
        return offsets, edges, np.zeros((0, 3), dtype=np.int64)
    if ndim == 3:
        if radius != 1:
            raise ValueError("in 3-D the stencil is the 26 neighbours (stencil_radius=1)")
        offsets = np.asarray(
            [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)],
            dtype=np.int64,
        )
        index = {tuple(o): q for q, o in enumerate(offsets)}
        triangles = []
        # Each face of the cube: centre c, then around it 4 edge midpoints and 4 corners;
        # each of the 8 triangles is (centre, edge midpoint, adjacent corner).
        for axis in range(3):
            for side in (-1, 1):
                centre = np.zeros(3, dtype=np.int64)
                centre[axis] = side
                u, v = [a for a in range(3) if a != axis]
                for su in (-1, 1):
                    for sv in (-1, 1):
                        corner = centre.copy()
                        corner[u], corner[v] = su, sv
                        for along in (u, v):
                            middle = centre.copy()
                            middle[along] = corner[along]
                            triangles.append((index[tuple(centre)], index[tuple(middle)], index[tuple(corner)]))
        triangles = np.asarray(triangles, dtype=np.int64)
        edge_set = set()
        for tri in triangles:
            for a, b in ((0, 1), (1, 2), (0, 2)):
                edge_set.add(tuple(sorted((tri[a], tri[b]))))
        return offsets, np.asarray(sorted(edge_set), dtype=np.int64), triangles
    raise ValueError(f"the solver works in 2-D and 3-D, not {ndim}-D")


@functools.lru_cache(maxsize=None)
def _stencil(ndim: int, radius: int) -> dict:
    """Offsets, pieces (segments, triangles), their obstacle footprints and incidences."""
    offsets, edges, triangles = _stencil_pieces(ndim, radius)
    n = len(offsets)

    subdivisions = 24
    vertex_cells = [_cells_touching(offsets[[q]], subdivisions) for q in range(n)]
    edge_cells = [_cells_touching(offsets[e], subdivisions) for e in edges]
    triangle_cells = [_cells_touching(offsets[t], subdivisions // 2) for t in triangles]
    edges_of = [[e for e in range(len(edges)) if q in edges[e]] for q in range(n)]
    triangles_of = [[t for t in range(len(triangles)) if q in triangles[t]] for q in range(n)]
    # Triangle interior solve: with O the 3x3 matrix whose columns are the vertex offsets,
    # barycentric weights are O^{-1} v and the interpolated T is (O^{-T} t) . v.
    inverse = np.zeros((len(triangles), 3, 3))
    inverse_transpose_ones = np.zeros((len(triangles), 3))
    for q, tri in enumerate(triangles):
        o = offsets[tri].T.astype(float)
        inv = np.linalg.inv(o)
        inverse[q] = inv
        inverse_transpose_ones[q] = inv.T @ np.ones(3)
    vc_ptr, vc = _csr(vertex_cells)
    ec_ptr, ec = _csr(edge_cells)
    tc_ptr, tc = _csr(triangle_cells)
    eo_ptr, eo = _csr(edges_of)
    to_ptr, to = _csr(triangles_of)
    # Euclidean distance from the centre to the stencil's boundary (segments / triangles).
    if ndim == 2:
        a, b = offsets[edges[:, 0]].astype(float), offsets[edges[:, 1]].astype(float)
        inner_radius = float(np.min(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / np.linalg.norm(b - a, axis=1)))
    else:
        inner_radius = float(np.min(1.0 / np.linalg.norm(inverse_transpose_ones, axis=1)))
    return dict(
        inner_radius=inner_radius,
        offsets=offsets,
        edges=edges,
        triangles=triangles,
        vc_ptr=vc_ptr,
        vc=vc.reshape(-1, ndim),
        ec_ptr=ec_ptr,
        ec=ec.reshape(-1, ndim),
        tc_ptr=tc_ptr,
        tc=tc.reshape(-1, ndim),
        eo_ptr=eo_ptr,
        eo=eo,
        to_ptr=to_ptr,
        to=to,
        tri_inverse=inverse,
        tri_n=inverse_transpose_ones,
        reach=int(np.max(np.abs(offsets))),
    )


def _packed_metric(metric: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Upper-triangle entries of M and of M^{-1}, shape (n_cells, 3) in 2-D or (n_cells, 6) in 3-D.

    Order: 2-D (xx, xy, yy); 3-D (xx, xy, xz, yy, yz, zz). Also returns which cells are
    blocked (any non-finite entry). Raises if a free cell's tensor is not positive definite.
    """
    m = metric.reshape(-1, d, d)
    blocked = np.zeros(m.shape[0], dtype=bool)
    for i in range(d):
        for j in range(d):
            blocked |= ~np.isfinite(m[:, i, j])

    def entry(i, j):
        # symmetrised, and 0 in blocked cells; one (n_cells,) array at a time to keep
        # the peak memory at a few grid-sized arrays
        value = m[:, i, i].copy() if i == j else 0.5 * (m[:, i, j] + m[:, j, i])
        value[blocked] = 0.0
        return value

    if d == 2:
        xx, xy, yy = entry(0, 0), entry(0, 1), entry(1, 1)
        det = xx * yy - xy * xy
        ok = (xx > 0) & (det > 0)
        packed = np.stack([xx, xy, yy], axis=1)
        safe = np.where(ok, det, 1.0)
        dual = np.stack([yy / safe, -xy / safe, xx / safe], axis=1)
    else:
        xx, xy, xz = entry(0, 0), entry(0, 1), entry(0, 2)
        yy, yz, zz = entry(1, 1), entry(1, 2), entry(2, 2)
        c_xx = yy * zz - yz * yz
        c_xy = xz * yz - xy * zz
        c_xz = xy * yz - xz * yy
        c_yy = xx * zz - xz * xz
        c_yz = xy * xz - xx * yz
        c_zz = xx * yy - xy * xy
        det = xx * c_xx + xy * c_xy + xz * c_xz
        ok = (xx > 0) & (c_zz > 0) & (det > 0)
        packed = np.stack([xx, xy, xz, yy, yz, zz], axis=1)
        safe = np.where(ok, det, 1.0)
        dual = np.stack([c_xx, c_xy, c_xz, c_yy, c_yz, c_zz], axis=1) / safe[:, None]
    bad = ~ok & ~blocked
    if np.any(bad):
        cell = np.unravel_index(int(np.flatnonzero(bad)[0]), metric.shape[:-2])
        raise ValueError(f"metric is not symmetric positive definite at cell {tuple(int(c) for c in cell)}")
    packed[blocked] = 0.0
    dual[blocked] = 0.0
    return np.ascontiguousarray(packed), np.ascontiguousarray(dual), blocked


@njit(cache=True, inline="always")
def _quad(m, cell, v0, v1, v2, d):
    """vᵀ M v for the packed tensor of ``cell``."""
    if d == 2:
        return m[cell, 0] * v0 * v0 + 2.0 * m[cell, 1] * v0 * v1 + m[cell, 2] * v1 * v1
    return (
        m[cell, 0] * v0 * v0
        + m[cell, 3] * v1 * v1
        + m[cell, 5] * v2 * v2
        + 2.0 * (m[cell, 1] * v0 * v1 + m[cell, 2] * v0 * v2 + m[cell, 4] * v1 * v2)
    )


@njit(cache=True, inline="always")
def _bilinear(m, cell, a0, a1, a2, b0, b1, b2, d):
    """aᵀ M b for the packed tensor of ``cell``."""
    if d == 2:
        return m[cell, 0] * a0 * b0 + m[cell, 1] * (a0 * b1 + a1 * b0) + m[cell, 2] * a1 * b1
    return (
        m[cell, 0] * a0 * b0
        + m[cell, 3] * a1 * b1
        + m[cell, 5] * a2 * b2
        + m[cell, 1] * (a0 * b1 + a1 * b0)
        + m[cell, 2] * (a0 * b2 + a2 * b0)
        + m[cell, 4] * (a1 * b2 + a2 * b1)
    )


@njit(cache=True, inline="always")
def _triangle_interior(dual, x, inv, tri_n, tri, t0, t1, t2, h, d):
    """Closed-form minimum of ``T_lin(y) + |y - x|_M`` over the interior of one stencil triangle.

    Returns ``(mu, u0, u1, u2)``: the value and the step direction ``u`` from the cell
    to the minimiser, or ``mu = inf`` when the minimiser is not inside the triangle.
    """
    # w' = O^{-T} t ; n' = O^{-T} 1
    w0 = inv[0, 0] * t0 + inv[1, 0] * t1 + inv[2, 0] * t2
    w1 = inv[0, 1] * t0 + inv[1, 1] * t1 + inv[2, 1] * t2
    w2 = inv[0, 2] * t0 + inv[1, 2] * t1 + inv[2, 2] * t2
    n0 = tri_n[tri, 0]
    n1 = tri_n[tri, 1]
    n2 = tri_n[tri, 2]
    qa = _quad(dual, x, n0, n1, n2, d)
    qb = _bilinear(dual, x, n0, n1, n2, w0, w1, w2, d)
    qc = _quad(dual, x, w0, w1, w2, d) - h * h
    disc = qb * qb - qa * qc
    if disc < 0.0:
        return np.inf, 0.0, 0.0, 0.0
    mu = (qb + np.sqrt(disc)) / qa
    # direction u = D (mu n' - w'), barycentric weights O^{-1} u must be >= 0
    g0 = mu * n0 - w0
    g1 = mu * n1 - w1
    g2 = mu * n2 - w2
    u0 = dual[x, 0] * g0 + dual[x, 1] * g1 + dual[x, 2] * g2
    u1 = dual[x, 1] * g0 + dual[x, 3] * g1 + dual[x, 4] * g2
    u2 = dual[x, 2] * g0 + dual[x, 4] * g1 + dual[x, 5] * g2
    for v in range(3):
        if inv[v, 0] * u0 + inv[v, 1] * u1 + inv[v, 2] * u2 < 0.0:
            return np.inf, 0.0, 0.0, 0.0
    return mu, u0, u1, u2


@njit(cache=True)
def _segment_interior(t1, t2, A, B, C, h):
    r"""Interior minimum of (1-λ) t1 + λ t2 + h sqrt(A + 2Bλ + Cλ²) over 0 < λ < 1.

    ``A, B, C`` are e1ᵀMe1, e1ᵀM(e2-e1), (e2-e1)ᵀM(e2-e1) in index units. The objective
    is convex; its stationary point solves B + Cλ = -δ sqrt(q(λ)) with δ = (t2-t1)/h.
    Returns ``(inf, -1)`` when the minimum over the closed segment is at an end point
    (the end points are the vertex candidates, evaluated on their own), else
    ``(value, λ)``.
    """
    delta = (t2 - t1) / h
    gap = C - delta * delta
    if gap <= 0.0:
        return np.inf, -1.0
    cross = A * C - B * B
    if cross < 0.0:
        cross = 0.0
    lam = (-B - delta * np.sqrt(cross / gap)) / C
    if not (0.0 < lam < 1.0):
        return np.inf, -1.0
    q = A + 2.0 * B * lam + C * lam * lam
    if q < 0.0:
        q = 0.0
    return t1 + lam * (t2 - t1) + h * np.sqrt(q), lam


@njit(cache=True)
def _piece_clear(cells, start, stop, c0, c1, c2, shape, strides, blocked, d):
    """Whether all footprint cells of a stencil piece, placed at (c0, c1, c2), are free."""
    for r in range(start, stop):
        x0 = c0 + cells[r, 0]
        x1 = c1 + cells[r, 1]
        if x0 < 0 or x0 >= shape[0] or x1 < 0 or x1 >= shape[1]:
            return False
        flat = x0 * strides[0] + x1 * strides[1]
        if d == 3:
            x2 = c2 + cells[r, 2]
            if x2 < 0 or x2 >= shape[2]:
                return False
            flat += x2 * strides[2]
        if blocked[flat]:
            return False
    return True


@njit(cache=True)
def _acute_cells(metric, offsets, edges, d):
    """Cells whose stencil is acute for their metric: o_jᵀ M o_k >= 0 on every stencil edge.

    On an acute stencil the semi-Lagrangian update is causal (its value exceeds every
    neighbour value it interpolates), which lets the march skip work exactly.
    """
    n_cells = metric.shape[0]
    out = np.zeros(n_cells, dtype=np.bool_)
    for x in range(n_cells):
        ok = True
        for e in range(edges.shape[0]):
            j = edges[e, 0]
            k = edges[e, 1]
            a2 = float(offsets[j, 2]) if d == 3 else 0.0
            b2 = float(offsets[k, 2]) if d == 3 else 0.0
            if _bilinear(metric, x, float(offsets[j, 0]), float(offsets[j, 1]), a2,
                         float(offsets[k, 0]), float(offsets[k, 1]), b2, d) < 0.0:
                ok = False
                break
        out[x] = ok
    return out


@njit(cache=True)
def _march(
    T, metric, dual, bound, acute, blocked, near, shape, strides, h,
    offsets, edges, triangles, vc_ptr, vc, ec_ptr, ec, tc_ptr, tc,
    eo_ptr, eo, to_ptr, to, tri_inverse, tri_n, seeds, relative_tolerance,
):
    """Label-correcting march of the semi-Lagrangian scheme; fills ``T`` in place.

    Returns the number of heap pops (>= the number of reached cells; the excess is
    the re-visits the non-causal anisotropic stencil needs).
    """
    d = offsets.shape[1]
    n_cells = T.shape[0]
    n_off = offsets.shape[0]
    heap = np.empty(n_cells, dtype=np.int64)
    heap_key = np.empty(n_cells)
    position = np.full(n_cells, -1, dtype=np.int64)
    size = np.zeros(1, dtype=np.int64)
    for s in range(seeds.shape[0]):
        push_or_decrease(heap, heap_key, position, size, seeds[s], T[seeds[s]])
    flat_offsets = np.zeros(n_off, dtype=np.int64)
    for q in range(n_off):
        for a in range(d):
            flat_offsets[q] += offsets[q, a] * strides[a]
    pops = 0
    while size[0] > 0:
        y = pop(heap, heap_key, position, size)
        pops += 1
        ty = T[y]
        y0 = y // strides[0]
        rest = y - y0 * strides[0]
        y1 = rest // strides[1]
        y2 = rest - y1 * strides[1] if d == 3 else 0
        for j in range(n_off):
            # x sees y as its neighbour at offset +o_j.
            x0 = y0 - offsets[j, 0]
            x1 = y1 - offsets[j, 1]
            if x0 < 0 or x0 >= shape[0] or x1 < 0 or x1 >= shape[1]:
                continue
            x2 = 0
            if d == 3:
                x2 = y2 - offsets[j, 2]
                if x2 < 0 or x2 >= shape[2]:
                    continue
            x = y - flat_offsets[j]
            if blocked[x]:
                continue
            causal = acute[x]
            if causal and T[x] <= ty:
                # causal stencil at x: a piece through y can only give values above ty
                continue
            check = near[x]
            if check and not _piece_clear(vc, vc_ptr[j], vc_ptr[j + 1], x0, x1, x2, shape, strides, blocked, d):
                continue
            oj0 = float(offsets[j, 0])
            oj1 = float(offsets[j, 1])
            oj2 = float(offsets[j, 2]) if d == 3 else 0.0
            Ajj = -1.0  # computed when first needed
            tx = T[x]
            best = tx
            bx = bound[x]
            if ty + bx < best:
                Ajj = _quad(metric, x, oj0, oj1, oj2, d)
                vertex = ty + h * np.sqrt(Ajj)
                if vertex < best:
                    best = vertex
            # segments through y
            for r in range(eo_ptr[j], eo_ptr[j + 1]):
                e = eo[r]
                k = edges[e, 1] if edges[e, 0] == j else edges[e, 0]
                z0 = x0 + offsets[k, 0]
                z1 = x1 + offsets[k, 1]
                if z0 < 0 or z0 >= shape[0] or z1 < 0 or z1 >= shape[1]:
                    continue
                if d == 3:
                    z2 = x2 + offsets[k, 2]
                    if z2 < 0 or z2 >= shape[2]:
                        continue
                z = x + flat_offsets[k]
                tz = T[z]
                if blocked[z] or tz == np.inf:
                    continue
                if causal and position[z] >= 0:
                    # z is still queued: on a causal stencil this piece is evaluated
                    # again, with z's settled value, when z is popped
                    continue
                # exact prunes: the segment's value exceeds its lowest vertex by >= bound[x];
                # on a causal stencil an interior minimum also exceeds both vertices
                if (tz if tz < ty else ty) + bx >= best:
                    continue
                if causal and (tz if tz > ty else ty) >= best:
                    continue
                if check and not _piece_clear(ec, ec_ptr[e], ec_ptr[e + 1], x0, x1, x2, shape, strides, blocked, d):
                    continue
                ok0 = float(offsets[k, 0])
                ok1 = float(offsets[k, 1])
                ok2 = float(offsets[k, 2]) if d == 3 else 0.0
                d0 = ok0 - oj0
                d1 = ok1 - oj1
                d2 = ok2 - oj2
                if Ajj < 0.0:
                    Ajj = _quad(metric, x, oj0, oj1, oj2, d)
                B = _bilinear(metric, x, oj0, oj1, oj2, d0, d1, d2, d)
                C = _quad(metric, x, d0, d1, d2, d)
                value, _ = _segment_interior(ty, tz, Ajj, B, C, h)
                if value < best:
                    best = value
            # triangle interiors through y (3-D)
            for r in range(to_ptr[j], to_ptr[j + 1]):
                tri = to[r]
                t0 = 0.0
                t1 = 0.0
                t2 = 0.0
                usable = True
                for v in range(3):
                    k = triangles[tri, v]
                    if k == j:
                        tk = ty
                    else:
                        z0 = x0 + offsets[k, 0]
                        z1 = x1 + offsets[k, 1]
                        z2 = x2 + offsets[k, 2]
                        if z0 < 0 or z0 >= shape[0] or z1 < 0 or z1 >= shape[1] or z2 < 0 or z2 >= shape[2]:
                            usable = False
                            break
                        z = x + flat_offsets[k]
                        tk = T[z]
                        if blocked[z] or tk == np.inf or (causal and position[z] >= 0):
                            usable = False
                            break
                    if v == 0:
                        t0 = tk
                    elif v == 1:
                        t1 = tk
                    else:
                        t2 = tk
                if not usable:
                    continue
                low = t0
                if t1 < low:
                    low = t1
                if t2 < low:
                    low = t2
                if low + bx >= best:
                    continue
                if causal and (t0 >= best or t1 >= best or t2 >= best):
                    continue
                if check and not _piece_clear(tc, tc_ptr[tri], tc_ptr[tri + 1], x0, x1, x2, shape, strides, blocked, d):
                    continue
                mu, _, _, _ = _triangle_interior(dual, x, tri_inverse[tri], tri_n, tri, t0, t1, t2, h, d)
                if mu < best:
                    best = mu
            if best < tx and (tx == np.inf or tx - best > relative_tolerance * tx):
                T[x] = best
                push_or_decrease(heap, heap_key, position, size, x, best)
    return pops


def _distance_bound(dual: np.ndarray, blocked: np.ndarray, d: int, inner_radius: float) -> np.ndarray:
    """Per-cell lower bound of |v|_M over the stencil boundary (world units of T).

    The boundary lies at Euclidean distance >= ``inner_radius`` from the centre, and
    |v|_M >= |v| sqrt(lambda_min(M)) = |v| / sqrt(lambda_max(M^{-1})). lambda_max is
    exact in 2-D; in 3-D it is bounded by the smaller of the trace and the largest
    Gershgorin row sum.
    """
    if d == 2:
        half_trace = 0.5 * (dual[:, 0] + dual[:, 2])
        det = dual[:, 0] * dual[:, 2] - dual[:, 1] ** 2
        largest = half_trace + np.sqrt(np.maximum(half_trace**2 - det, 0.0))
    else:
        xx, xy, xz, yy, yz, zz = (np.abs(dual[:, q]) for q in range(6))
        rows = np.maximum(np.maximum(xx + xy + xz, xy + yy + yz), xz + yz + zz)
        largest = np.minimum(dual[:, 0] + dual[:, 3] + dual[:, 5], rows)
    largest = np.where(blocked | (largest <= 0), np.inf, largest)
    return inner_radius / np.sqrt(largest)


def _check_stencil_radius(stencil_radius, d: int) -> int:
    if isinstance(stencil_radius, bool) or not float(stencil_radius).is_integer():
        raise ValueError(f"stencil_radius must be a whole number, got {stencil_radius!r}")
    stencil_radius = int(stencil_radius)
    if d == 2 and stencil_radius not in (1, 2, 3):
        raise ValueError(f"stencil_radius must be 1, 2 or 3 in 2-D, got {stencil_radius}")
    if d == 3 and stencil_radius != 1:
        raise ValueError(f"in 3-D the stencil is the 26 neighbours (stencil_radius=1), got {stencil_radius}")
    return stencil_radius


def _padded(values, fill: float, dtype=float) -> np.ndarray:
    out = np.full(3, fill, dtype=dtype)
    values = np.asarray(values).reshape(-1)
    out[: values.size] = values
    return out


def _seed_cells(grid: Grid, index: np.ndarray, blocked_cells: np.ndarray) -> np.ndarray:
    """Flat indices of the cells that start from the seed's local distance.

    The free cells whose centres lie within one cell (max-norm) of the seed's continuous
    ``index`` and see it: the segment from the seed to the centre keeps out of blocked
    cells (:func:`fml_drake._cells.segment_clear`). So the wave never leaks through a
    wall round the seed, and from the centre of a seed cell the goal is in plain sight.
    """
    d = grid.ndim
    low = np.maximum(np.ceil(index - 1.0 - 1e-12).astype(int), 0)
    high = np.minimum(np.floor(index + 1.0 + 1e-12).astype(int), np.asarray(grid.shape) - 1)
    block = np.stack(
        np.meshgrid(*[np.arange(lo, hi + 1) for lo, hi in zip(low, high)], indexing="ij"), axis=-1
    ).reshape(-1, d)
    shape3 = _padded(grid.shape, 1, np.int64)
    seed_edge = _padded(np.asarray(index, dtype=float) + 0.5, 0.5)
    seeds = []
    for cell in block:
        flat = int(np.ravel_multi_index(tuple(cell), grid.shape))
        if blocked_cells[flat]:
            continue
        if segment_clear(seed_edge, _padded(cell + 0.5, 0.5), blocked_cells, shape3):
            seeds.append(flat)
    return np.asarray(seeds, dtype=np.int64)


def _checked_wave_inputs(metric, grid: Grid, seed, stencil_radius):
    """The metric as floats, the seed point and the stencil radius, checked for ``grid``."""
    d = grid.ndim
    if d not in (2, 3):
        raise ValueError(f"riemannian_travel_time works in 2-D and 3-D, not {d}-D")
    metric = np.asarray(metric, dtype=float)
    if metric.shape != grid.shape + (d, d):
        raise ValueError(f"metric must have shape {grid.shape + (d, d)}, got {metric.shape}")
    return metric, grid.check_inside(seed, "seed")[0], _check_stencil_radius(stencil_radius, d)


def _near_blocked(blocked_grid: np.ndarray, reach: int) -> np.ndarray:
    """Flat mask of the cells within the stencil's reach of a blocked cell: only they need the
    footprint checks."""
    if not np.any(blocked_grid):
        return np.zeros(blocked_grid.size, dtype=bool)
    size = 2 * reach + 1
    return ndimage.maximum_filter(blocked_grid, size=size, mode="constant", cval=False).reshape(-1)


def _seeded(T: np.ndarray, metric: np.ndarray, grid: Grid, seed_point: np.ndarray, blocked_cells) -> np.ndarray:
    """Give the cells round the seed their exact local distance in ``T`` (flat); returns them."""
    d = grid.ndim
    index = grid.to_index(seed_point)[0]
    seeds = _seed_cells(grid, index, blocked_cells)
    for flat in seeds:
        delta = np.asarray(np.unravel_index(int(flat), grid.shape), dtype=float) - index
        m = metric.reshape(-1, d, d)[flat]
        T[flat] = grid.resolution * np.sqrt(max(float(delta @ (0.5 * (m + m.T)) @ delta), 0.0))
    return seeds


def riemannian_travel_time(
    metric: np.ndarray,
    grid: Grid,
    seed,
    blocked: np.ndarray | None = None,
    *,
    stencil_radius: int = DEFAULT_STENCIL_RADIUS,
    relative_tolerance: float = 1e-6,
    return_pops: bool = False,
):
    r"""Arrival time of a wave from ``seed`` under a Riemannian metric.

    Solves :math:`\sqrt{\nabla T^\top M^{-1} \nabla T} = 1`, :math:`T(\text{seed}) = 0`
    with the semi-Lagrangian scheme and label-correcting march described in the
    module docstring: first order, and the fixed point of the discrete equations up to
    ``relative_tolerance`` (no fixed sweep count to tune). The seed keeps its sub-cell position: the cells whose
    centres lie within one cell (max-norm) of it, and see it (the segment from the seed to
    the centre keeps out of blocked cells), start from the exact local distance
    :math:`\|c - \text{seed}\|_{M(c)}`.

    Parameters
    ----------
    metric : array, shape grid.shape + (d, d)
        Symmetric positive definite tensors, (time / length)², e.g. from
        :func:`riemannian_metric`; cells with any non-finite entry are blocked.
    grid : Grid
        The grid (d = 2 or 3).
    seed : array, shape (d,)
        Source point (the goal) in world units, inside the grid and in a free cell.
    blocked : bool array, shape grid.shape, optional
        Further cells the wave must not enter.
    stencil_radius : int
        2-D: 1, 2 or 3 (8, 16 or 32 neighbours; default 1). 3-D: 1 (26 neighbours).
        1 suits tubes one or two cells wide (see the module docstring); a wider stencil
        is more accurate where the metric is smooth, and revisits cells less at strong
        anisotropy.
    relative_tolerance : float
        A cell is queued again only if its value drops by more than this fraction.
    return_pops : bool
        Also return the number of heap pops (a cost measure for benchmarks).

    Returns
    -------
    T : array, shape grid.shape
        Arrival time: world length × sqrt(metric units); with ``M = I / F²`` it is the
        travel time at speed F, with ``M = I`` the distance. ``inf`` in blocked cells
        and in cells the wave cannot reach.
    pops : int
        Only with ``return_pops``.
    """
    d = grid.ndim
    metric, seed_point, stencil_radius = _checked_wave_inputs(metric, grid, seed, stencil_radius)
    packed, dual, blocked_cells = _packed_metric(metric, d)
    if blocked is not None:
        blocked_cells |= grid.check_shape(blocked, "blocked").astype(bool).reshape(-1)
    stencil = _stencil(d, stencil_radius)
    shape = np.asarray(grid.shape + (1,) * (3 - d), dtype=np.int64)[:d]
    strides = np.asarray([int(np.prod(grid.shape[a + 1:])) for a in range(d)], dtype=np.int64)
    blocked_grid = blocked_cells.reshape(grid.shape)
    seed_cell = tuple(int(c) for c in grid.cell_of(seed_point)[0])
    if blocked_grid[seed_cell]:
        raise ValueError(f"seed {seed_point.tolist()} lies in a blocked cell {seed_cell}")
    near = _near_blocked(blocked_grid, stencil["reach"])
    T = np.full(grid.size, np.inf)
    seeds = _seeded(T, metric, grid, seed_point, blocked_cells)
    bound = _distance_bound(dual, blocked_cells, d, grid.resolution * stencil["inner_radius"])
    acute = _acute_cells(packed, stencil["offsets"], stencil["edges"], d)
    pops = _march(
        T, packed, dual, bound, acute, blocked_cells, near, shape, strides, float(grid.resolution),
        stencil["offsets"], stencil["edges"], stencil["triangles"],
        stencil["vc_ptr"], stencil["vc"], stencil["ec_ptr"], stencil["ec"],
        stencil["tc_ptr"], stencil["tc"], stencil["eo_ptr"], stencil["eo"],
        stencil["to_ptr"], stencil["to"], stencil["tri_inverse"], stencil["tri_n"],
        seeds, float(relative_tolerance),
    )
    T = T.reshape(grid.shape)
    if return_pops:
        return T, int(pops)
    return T


# ---------------------------------------------------------------------------
# 4. Geodesics
# ---------------------------------------------------------------------------


def _gradient(T: np.ndarray, h: float) -> np.ndarray:
    """Finite-difference gradient of T at the cell centres, shape T.shape + (d,).

    Central differences where both neighbours are finite, one-sided where only one
    is, zero where neither is or T itself is infinite.
    """
    d = T.ndim
    gradient = np.zeros(T.shape + (d,))
    finite = np.isfinite(T)
    for axis in range(d):
        padded = np.pad(T, [(1, 1) if a == axis else (0, 0) for a in range(d)], constant_values=np.inf)
        forward = np.take(padded, np.arange(2, T.shape[axis] + 2), axis=axis)
        backward = np.take(padded, np.arange(0, T.shape[axis]), axis=axis)
        has_forward = np.isfinite(forward) & finite
        has_backward = np.isfinite(backward) & finite
        with np.errstate(invalid="ignore"):
            central = (forward - backward) / (2.0 * h)
            one_forward = (forward - T) / h
            one_backward = (T - backward) / h
        g = np.where(
            has_forward & has_backward,
            central,
            np.where(has_forward, one_forward, np.where(has_backward, one_backward, 0.0)),
        )
        gradient[..., axis] = g
    return gradient


@njit(cache=True)
def _interpolate(field, valid, shape, strides, q, out):
    """Multilinear interpolation of ``field`` (n_cells, m) at continuous index ``q``.

    Corners that are not ``valid`` are left out and the weights renormalised. Returns
    the total weight of the valid corners (0 when none).
    """
    d = q.shape[0]
    m = field.shape[1]
    for c in range(m):
        out[c] = 0.0
    base = np.empty(d, dtype=np.int64)
    frac = np.empty(d)
    for a in range(d):
        b = int(np.floor(q[a]))
        if b < 0:
            b = 0
            f = 0.0
        elif b >= shape[a] - 1:
            b = shape[a] - 1
            f = 0.0
        else:
            f = q[a] - b
        base[a] = b
        frac[a] = f
    total = 0.0
    for corner in range(1 << d):
        w = 1.0
        flat = 0
        inside = True
        for a in range(d):
            bit = (corner >> a) & 1
            i = base[a] + bit
            if i >= shape[a]:
                inside = False
                break
            w *= frac[a] if bit else 1.0 - frac[a]
            flat += i * strides[a]
        if not inside or w <= 0.0 or not valid[flat]:
            continue
        total += w
        for c in range(m):
            out[c] += w * field[flat, c]
    if total > 0.0:
        for c in range(m):
            out[c] /= total
    return total


@njit(cache=True)
def _cell_of(p, lower, h, shape, d, out):
    for a in range(d):
        i = int(np.floor((p[a] - lower[a]) / h))
        if i < 0:
            i = 0
        elif i >= shape[a]:
            i = shape[a] - 1
        out[a] = i


@njit(cache=True)
def _segment_free(p, q, lower, h, shape3, blocked):
    """Whether the segment p→q (world units) keeps out of blocked cells (exact, conservative)."""
    a = np.full(3, 0.5)
    b = np.full(3, 0.5)
    for axis in range(p.shape[0]):
        a[axis] = (p[axis] - lower[axis]) / h
        b[axis] = (q[axis] - lower[axis]) / h
    return segment_clear(a, b, blocked, shape3)


@njit(cache=True)
def _cell_direction(
    x, T, metric, dual, blocked, near, shape, strides, h, seed_index,
    offsets, flat_offsets, edges, triangles, vc_ptr, vc, ec_ptr, ec, tc_ptr, tc, tri_inverse, tri_n, out,
):
    """Unit direction, at the centre of cell ``x``, of the minimiser of its update.

    The semi-Lagrangian update picks the point y* of the stencil boundary from which
    the wave reached x; x → y* is the discrete characteristic, the direction in which
    T drops fastest per unit of metric length (the discrete -M^{-1} grad T). Cells that
    took their value from the seed (and the seed cells) point at the seed itself.
    Writes ``out`` (d,); returns False if no usable piece exists.
    """
    d = offsets.shape[1]
    n_off = offsets.shape[0]
    c = np.zeros(3, dtype=np.int64)
    rest = x
    for a in range(d):
        c[a] = rest // strides[a]
        rest -= c[a] * strides[a]
    tx = T[x]
    check = near[x]
    best = np.inf
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    usable = np.zeros(n_off, dtype=np.bool_)
    values = np.full(n_off, np.inf)
    for k in range(n_off):
        inside = True
        for a in range(d):
            z = c[a] + offsets[k, a]
            if z < 0 or z >= shape[a]:
                inside = False
        if not inside:
            continue
        z = x + flat_offsets[k]
        if blocked[z] or T[z] == np.inf:
            continue
        if check and not _piece_clear(vc, vc_ptr[k], vc_ptr[k + 1], c[0], c[1], c[2], shape, strides, blocked, d):
            continue
        usable[k] = True
        values[k] = T[z]
        o2 = float(offsets[k, 2]) if d == 3 else 0.0
        value = T[z] + h * np.sqrt(_quad(metric, x, float(offsets[k, 0]), float(offsets[k, 1]), o2, d))
        if value < best:
            best = value
            v0 = float(offsets[k, 0])
            v1 = float(offsets[k, 1])
            v2 = o2
    for e in range(edges.shape[0]):
        j = edges[e, 0]
        k = edges[e, 1]
        if not (usable[j] and usable[k]):
            continue
        if check and not _piece_clear(ec, ec_ptr[e], ec_ptr[e + 1], c[0], c[1], c[2], shape, strides, blocked, d):
            continue
        oj0 = float(offsets[j, 0])
        oj1 = float(offsets[j, 1])
        oj2 = float(offsets[j, 2]) if d == 3 else 0.0
        d0 = float(offsets[k, 0]) - oj0
        d1 = float(offsets[k, 1]) - oj1
        d2 = (float(offsets[k, 2]) - oj2) if d == 3 else 0.0
        A = _quad(metric, x, oj0, oj1, oj2, d)
        B = _bilinear(metric, x, oj0, oj1, oj2, d0, d1, d2, d)
        C = _quad(metric, x, d0, d1, d2, d)
        value, lam = _segment_interior(values[j], values[k], A, B, C, h)
        if value < best:
            best = value
            v0 = oj0 + lam * d0
            v1 = oj1 + lam * d1
            v2 = oj2 + lam * d2
    for tri in range(triangles.shape[0]):
        i0 = triangles[tri, 0]
        i1 = triangles[tri, 1]
        i2 = triangles[tri, 2]
        if not (usable[i0] and usable[i1] and usable[i2]):
            continue
        if check and not _piece_clear(tc, tc_ptr[tri], tc_ptr[tri + 1], c[0], c[1], c[2], shape, strides, blocked, d):
            continue
        mu, u0, u1, u2 = _triangle_interior(dual, x, tri_inverse[tri], tri_n, tri,
                                            values[i0], values[i1], values[i2], h, d)
        if mu < best:
            best = mu
            v0 = u0
            v1 = u1
            v2 = u2
    if best > tx * (1.0 + 1e-9) + 1e-300 or best == np.inf:
        # the cell's value came from the seed, not from a stencil piece
        v0 = seed_index[0] - c[0]
        v1 = seed_index[1] - c[1]
        v2 = (seed_index[2] - c[2]) if d == 3 else 0.0
    norm = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if norm == 0.0:
        return False
    out[0] = v0 / norm
    out[1] = v1 / norm
    if d == 3:
        out[2] = v2 / norm
    return True


@njit(cache=True)
def _lowest_visible(origin, cell, bound, T, usable, shape, strides, reach, lower, h, shape3, blocked, target):
    """The usable cell within ``reach`` of ``cell`` with the lowest T below ``bound`` whose
    centre ``origin`` sees (a clear segment); writes its centre to ``target``, returns it or -1."""
    d = origin.shape[0]
    centre = np.empty(d)
    best_value = bound
    best = -1
    width = 2 * reach + 1
    total = 1
    for a in range(d):
        total *= width
    for code in range(total):
        rest = code
        flat = 0
        inside = True
        for a in range(d):
            i = cell[a] + rest % width - reach
            rest //= width
            if i < 0 or i >= shape[a]:
                inside = False
            flat += i * strides[a]
        if not inside or not usable[flat] or T[flat] >= best_value:
            continue
        rest = flat
        for a in range(d):
            i = rest // strides[a]
            rest -= i * strides[a]
            centre[a] = lower[a] + (i + 0.5) * h
        if _segment_free(origin, centre, lower, h, shape3, blocked):
            best_value = T[flat]
            best = flat
            for a in range(d):
                target[a] = centre[a]
    return best


@njit(cache=True)
def _descend(
    field, known, T, metric, dual, blocked, near, seeded, shape, strides, lower, upper, h, seed_index,
    offsets, flat_offsets, edges, triangles, vc_ptr, vc, ec_ptr, ec, tc_ptr, tc, tri_inverse, tri_n,
    start, goal, step, stop_radius, max_steps, patience, lazy,
):
    """Trace a path from ``start`` along the interpolated unit direction field.

    ``field`` (n_cells, d) holds per-cell unit directions where ``known``. With
    ``lazy``, missing cells are filled on first use by :func:`_cell_direction` (and
    stay filled for later paths; a cell's direction depends on T and the metric alone,
    so the order of filling does not matter); otherwise the field is used as given.
    Each step moves ``step`` (world units) along a segment that keeps out of blocked
    cells (exact, conservative). If a step would enter a blocked cell, the direction is
    missing, or the path has not reached a cell of lower T for ``patience`` steps, the
    path descends cell by cell instead (obstacles' corners not cut): to the centre of the
    reachable cell within the stencil with the lowest T below the current cell's that it
    sees; failing that, through the centre of its own cell (free, and convex) to such a
    cell seen from there; in a cell started from the seed, through its centre (which sees
    the goal) to the goal. One of these always exists: a reached cell took its T from a
    clear stencil piece, and a vertex of that piece is lower. Then it resumes.
    Status: 0 reached the goal, 1 step cap, 2 stuck.
    """
    d = start.shape[0]
    shape3 = np.ones(3, dtype=np.int64)
    for a in range(d):
        shape3[a] = shape[a]
    capacity = 1024
    path = np.empty((capacity, d))
    p = start.copy()
    path[0] = p
    n = 1
    usable = np.empty(T.shape[0], dtype=np.bool_)
    for c in range(T.shape[0]):
        usable[c] = (not blocked[c]) and T[c] < np.inf
    v = np.empty(d)
    candidate = np.empty(d)
    cell = np.empty(d, dtype=np.int64)
    q = np.empty(d)
    target = np.empty(d)
    then = np.empty(d)  # the second leg of a move through a cell's centre
    has_target = False
    has_then = False
    centre = np.empty(d)
    base = np.empty(d, dtype=np.int64)
    reach = 0
    for k in range(offsets.shape[0]):
        for a in range(d):
            if abs(offsets[k, a]) > reach:
                reach = abs(offsets[k, a])
    lowest = np.inf
    since_lower = 0
    for it in range(max_steps):
        distance = 0.0
        for a in range(d):
            distance += (p[a] - goal[a]) ** 2
        if np.sqrt(distance) <= stop_radius and _segment_free(p, goal, lower, h, shape3, blocked):
            if n + 1 > capacity:
                grown = np.empty((2 * capacity, d))
                grown[:n] = path[:n]
                path = grown
                capacity *= 2
            path[n] = goal
            return path[: n + 1], 0
        _cell_of(p, lower, h, shape, d, cell)
        here = 0
        for a in range(d):
            here += cell[a] * strides[a]
        if T[here] < lowest:
            lowest = T[here]
            since_lower = 0
        else:
            since_lower += 1
        moved = False
        if not has_target and since_lower <= patience:
            for a in range(d):
                q[a] = (p[a] - lower[a]) / h - 0.5
            if lazy:
                # fill the corners' directions on first use
                for a in range(d):
                    b = int(np.floor(q[a]))
                    base[a] = min(max(b, 0), shape[a] - 1)
                for corner in range(1 << d):
                    flat = 0
                    inside = True
                    for a in range(d):
                        i = base[a] + ((corner >> a) & 1)
                        if i >= shape[a]:
                            inside = False
                        flat += i * strides[a]
                    if inside and usable[flat] and not known[flat]:
                        known[flat] = _cell_direction(
                            flat, T, metric, dual, blocked, near, shape, strides, h, seed_index,
                            offsets, flat_offsets, edges, triangles, vc_ptr, vc, ec_ptr, ec, tc_ptr, tc,
                            tri_inverse, tri_n, field[flat],
                        )
            weight = _interpolate(field, known, shape, strides, q, v)
            norm = 0.0
            for a in range(d):
                norm += v[a] * v[a]
            norm = np.sqrt(norm)
            if weight > 0.0 and norm > 1e-9:
                for a in range(d):
                    x = p[a] + step * v[a] / norm
                    candidate[a] = min(max(x, lower[a]), upper[a])
                moved = _segment_free(p, candidate, lower, h, shape3, blocked)
        if not moved and not has_target:
            # discrete descent: the cell within reach with the lowest T below here's
            has_then = False
            best = _lowest_visible(p, cell, T[here], T, usable, shape, strides, reach, lower, h,
                                   shape3, blocked, target)
            if best < 0:
                for a in range(d):
                    centre[a] = lower[a] + (cell[a] + 0.5) * h
                if seeded[here]:
                    # a seed cell: its centre sees the goal
                    if _segment_free(p, goal, lower, h, shape3, blocked):
                        for a in range(d):
                            target[a] = goal[a]
                    else:
                        for a in range(d):
                            target[a] = centre[a]
                            then[a] = goal[a]
                        has_then = True
                else:
                    best = _lowest_visible(centre, cell, T[here], T, usable, shape, strides, reach, lower, h,
                                           shape3, blocked, then)
                    if best < 0:
                        return path[:n], 2
                    for a in range(d):
                        target[a] = centre[a]
                    has_then = True
            has_target = True
        if has_target:
            norm = 0.0
            for a in range(d):
                v[a] = target[a] - p[a]
                norm += v[a] * v[a]
            norm = np.sqrt(norm)
            if norm <= step:
                for a in range(d):
                    candidate[a] = target[a]
                if has_then:
                    for a in range(d):
                        target[a] = then[a]
                    has_then = False
                else:
                    # the descent goes on from cell to cell until it is below the lowest
                    # T seen so far (that resets ``since_lower``), so it cannot cycle
                    has_target = False
            else:
                for a in range(d):
                    candidate[a] = p[a] + step * v[a] / norm
            if not _segment_free(p, candidate, lower, h, shape3, blocked):
                return path[:n], 2
        if n + 1 > capacity:
            grown = np.empty((2 * capacity, d))
            grown[:n] = path[:n]
            path = grown
            capacity *= 2
        for a in range(d):
            p[a] = candidate[a]
        path[n] = p
        n += 1
    return path[:n], 1


def geodesic_path(
    T: np.ndarray,
    metric: np.ndarray,
    grid: Grid,
    start,
    goal,
    step: float | None = None,
    *,
    direction: str = "characteristic",
    stencil_radius: int = DEFAULT_STENCIL_RADIUS,
    stop_radius: float | None = None,
    max_steps: int | None = None,
    blocked: np.ndarray | None = None,
) -> np.ndarray:
    r"""Path from ``start`` to ``goal`` along the geodesics of the metric.

    The path descends along :math:`-M^{-1}\nabla T`, the direction in which ``T``
    drops fastest per unit of *metric* length (:math:`-\nabla T` would cut across
    the anisotropy). Two ways to get that direction at the cell centres:

    - ``"characteristic"`` (default): the minimiser of each cell's semi-Lagrangian
      update, i.e. the point of the stencil boundary the wave came from — the
      discrete :math:`-M^{-1}\nabla T`, exactly consistent with the solver, and
      robust where ``T`` has kinks (a tube one or two cells wide). Computed lazily,
      only for the cells the path passes.
    - ``"gradient"``: :math:`-M^{-1}\nabla T` with ``\nabla T`` from central
      differences (one-sided beside blocked / unreached cells). Finite differences
      across a thin tube's edge mix in the slow outside, so prefer the default there.

    The unit directions are interpolated multilinearly at each point (blocked and
    unreached cells left out) and followed in steps of fixed Euclidean length
    ``step``. If a step would enter a blocked cell, the direction is missing, or the
    path has not entered a cell of lower ``T`` for a while (``4 h / step`` steps), it
    heads for the reachable free cell nearby with the lowest ``T`` instead (a discrete
    descent that cannot cycle), then resumes. Once within ``stop_radius`` of the goal,
    the goal itself is appended: the last point is ``goal`` exactly.

    Parameters
    ----------
    T : array, shape grid.shape
        Arrival time from ``goal`` (:func:`riemannian_travel_time`).
    metric : array, shape grid.shape + (d, d)
        The metric ``T`` was computed with; non-finite cells are blocked.
    grid : Grid
    start, goal : array, shape (d,)
        World units, inside the grid; ``goal`` is the seed ``T`` was computed from.
    step : float, optional
        Arc length between consecutive points, world units; default ``0.1 * h``.
    direction : {"characteristic", "gradient"}
        How the descent direction is computed (see above).
    stencil_radius : int
        The stencil ``T`` was solved with (same default as the solver).
    stop_radius : float, optional
        Distance to the goal at which the descent ends; default ``h``.
    max_steps : int, optional
        Step cap. The default allows twice the longest path the metric permits for
        ``T(start)`` — a path of metric length ``T`` is at most
        :math:`T \sqrt{\max_x \lambda_{\max}(M(x)^{-1})}` long — plus ten cells.
    blocked : bool array, shape grid.shape, optional
        Further cells the path must not enter.

    Returns
    -------
    path : array, shape (m, d)
        World units; ``path[0]`` is ``start``, ``path[-1]`` is ``goal``; consecutive
        points ``step`` apart except the last pair (at most ``stop_radius``).

    Raises
    ------
    NoPathError
        If ``T`` at the start is infinite (the start is blocked or cut off from the
        goal), or the descent is stuck or exceeds ``max_steps``.
    """
    tracer = GeodesicTracer(T, metric, grid, goal, direction=direction,
                            stencil_radius=stencil_radius, blocked=blocked)
    return tracer.path(start, step, stop_radius=stop_radius, max_steps=max_steps)


class GeodesicTracer:
    """:func:`geodesic_path` for many starts and one ``T``: the set-up is done once.

    ``GeodesicTracer(T, metric, grid, goal, ...)`` takes the arguments of
    :func:`geodesic_path` that do not depend on the start; :meth:`path` takes the
    rest. Directions computed for one path are kept for the next.
    """

    def __init__(
        self,
        T: np.ndarray,
        metric: np.ndarray,
        grid: Grid,
        goal,
        *,
        direction: str = "characteristic",
        stencil_radius: int = DEFAULT_STENCIL_RADIUS,
        blocked: np.ndarray | None = None,
    ):
        d = grid.ndim
        T = np.asarray(grid.check_shape(T, "T"), dtype=float)
        metric = np.asarray(metric, dtype=float)
        if metric.shape != grid.shape + (d, d):
            raise ValueError(f"metric must have shape {grid.shape + (d, d)}, got {metric.shape}")
        if direction not in ("characteristic", "gradient"):
            raise ValueError(f"direction must be 'characteristic' or 'gradient', got {direction!r}")
        self.grid = grid
        self.goal = grid.check_inside(goal, "goal")[0]
        self.direction = direction
        h = float(grid.resolution)
        self._stencil = stencil = _stencil(d, _check_stencil_radius(stencil_radius, d))
        self._packed, self._dual, blocked_cells = _packed_metric(metric, d)
        if blocked is not None:
            blocked_cells |= grid.check_shape(blocked, "blocked").astype(bool).reshape(-1)
        self._blocked = blocked_cells
        self._seeded = np.zeros(grid.size, dtype=bool)
        self._seeded[_seed_cells(grid, grid.to_index(self.goal)[0], blocked_cells)] = True
        self._T = np.ascontiguousarray(T.reshape(-1))
        if direction == "gradient":
            gradient = _gradient(np.where(blocked_cells.reshape(grid.shape), np.inf, T), h).reshape(-1, d)
            field = -np.einsum("nij,nj->ni", _unpack(self._dual, d), gradient)
            norm = np.linalg.norm(field, axis=1)
            known = (norm > 0) & np.isfinite(self._T) & ~blocked_cells
            self._field = np.where(known[:, None], field / np.where(known, norm, 1.0)[:, None], 0.0)
            self._known = known
        else:
            self._field = np.zeros((grid.size, d))
            self._known = np.zeros(grid.size, dtype=bool)
        free = ~blocked_cells
        # an upper bound of lambda_max(M^{-1}) over the free cells, for the step cap
        self._widest = float(np.max(_distance_bound(self._dual[free], blocked_cells[free], d, 1.0) ** -2.0)) if np.any(free) else 0.0
        if np.any(blocked_cells):
            size = 2 * stencil["reach"] + 1
            self._near = ndimage.maximum_filter(
                blocked_cells.reshape(grid.shape), size=size, mode="constant", cval=False
            ).reshape(-1)
        else:
            self._near = np.zeros(grid.size, dtype=bool)
        self._shape = np.asarray(grid.shape, dtype=np.int64)
        self._strides = np.asarray([int(np.prod(grid.shape[a + 1:])) for a in range(d)], dtype=np.int64)
        self._flat_offsets = stencil["offsets"] @ self._strides

    def path(self, start, step: float | None = None, *, stop_radius: float | None = None,
             max_steps: int | None = None) -> np.ndarray:
        """The path from ``start`` to the goal; parameters and result as :func:`geodesic_path`."""
        grid = self.grid
        h = float(grid.resolution)
        start = grid.check_inside(start, "start")[0]
        step = 0.1 * h if step is None else float(step)
        stop_radius = h if stop_radius is None else float(stop_radius)
        if not (step > 0 and np.isfinite(step)):
            raise ValueError(f"step must be a positive length, got {step}")
        if not (stop_radius >= step):
            raise ValueError(f"stop_radius ({stop_radius}) must be at least one step ({step})")
        start_cell = tuple(int(c) for c in grid.cell_of(start)[0])
        flat = int(np.dot(start_cell, self._strides))
        if self._blocked[flat] or not np.isfinite(self._T[flat]):
            raise NoPathError(
                f"no path from start {start.tolist()}: its cell {start_cell} is blocked or "
                "not reached by the wave from the goal (T is infinite)"
            )
        if max_steps is None:
            longest = float(self._T[flat]) * np.sqrt(self._widest) + 10.0 * h
            cap = _STEPS_PER_CELL * grid.size * h / step + 10
            max_steps = int(min(np.ceil(2.0 * longest / step) + 10, cap))
        upper = grid.upper - 1e-9 * h
        lower = grid.lower + 1e-9 * h
        patience = int(np.ceil(4.0 * h / step)) + 2
        stencil = self._stencil
        goal = self.goal
        path, status = _descend(
            self._field, self._known, self._T, self._packed, self._dual, self._blocked, self._near, self._seeded,
            self._shape, self._strides, grid.lower.astype(float), upper, h, grid.to_index(goal)[0],
            stencil["offsets"], self._flat_offsets, stencil["edges"], stencil["triangles"],
            stencil["vc_ptr"], stencil["vc"], stencil["ec_ptr"], stencil["ec"], stencil["tc_ptr"], stencil["tc"],
            stencil["tri_inverse"], stencil["tri_n"],
            np.clip(start, lower, upper), goal, step, stop_radius, int(max_steps), patience,
            self.direction == "characteristic",
        )
        if status == 1:
            raise NoPathError(
                f"the descent from {start.tolist()} did not reach the goal within {max_steps} steps "
                f"of {step:g} (ended {np.linalg.norm(path[-1] - goal):.3g} from the goal)"
            )
        if status == 2:
            raise NoPathError(
                f"the descent from {start.tolist()} got stuck at {path[-1].tolist()}, "
                f"{np.linalg.norm(path[-1] - goal):.3g} from the goal: no free cell nearby has a lower T"
            )
        path[0] = start
        return path


def _unpack(packed: np.ndarray, d: int) -> np.ndarray:
    """Full (n, d, d) tensors from the packed upper triangles."""
    if d == 2:
        xx, xy, yy = packed.T
        return np.stack([np.stack([xx, xy], -1), np.stack([xy, yy], -1)], -2)
    xx, xy, xz, yy, yz, zz = packed.T
    return np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)


def descent_directions(T: np.ndarray, h: float, metric: np.ndarray | None = None) -> np.ndarray:
    """Unit descent directions per cell, shape ``T.shape + (d,)``, 0 where T is flat or infinite.

    ``-∇T`` (the gradient of :func:`_gradient`) for an isotropic speed map; the geodesic
    direction ``-M⁻¹∇T`` when a metric of shape ``T.shape + (d, d)`` is given (cells
    whose metric is not finite get 0). For figures and fields sampled on the grid;
    :func:`geodesic_path` traces paths with its own sub-cell descent.
    """
    T = np.asarray(T, dtype=float)
    usable = np.isfinite(T)
    gradient = _gradient(T, float(h))
    if metric is not None:
        usable &= np.all(np.isfinite(metric), axis=(-2, -1))
        safe = np.where(usable[..., None, None], metric, np.eye(T.ndim))
        gradient = np.linalg.solve(safe, gradient[..., None])[..., 0]
    norm = np.linalg.norm(gradient, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.where(norm > 0, -gradient / norm, 0.0)
    direction[~usable] = 0.0
    return direction
