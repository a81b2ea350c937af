"""The two waves of FM²: distance from a set of cells, and travel time under a speed map.

Distances and times are in world units (``resolution`` is the cell edge ``h``).

- :func:`distance_from` — distance of every cell centre to the nearest cell of a set:
  an exact Euclidean distance transform by default, fast marching as an option.
- :func:`travel_time` — arrival time ``T`` of a wave seeded at a point (at its exact
  sub-cell position) moving with speed ``F``: the compiled march of
  :mod:`fml_drake.eikonal` (first-order upwind update of Eq. 2, resumable, the one the
  planner uses) by default, scikit-fmm (first or second order) as the reference.
"""

from __future__ import annotations

import os

import edt
import numpy as np
import skfmm
from scipy import ndimage
from scipy.ndimage import map_coordinates


# -- distance wave -------------------------------------------------------------------
def distance_from(cells: np.ndarray, resolution: float = 1.0, method: str = "edt", order: int = 1) -> np.ndarray:
    """Distance from every cell centre to the nearest cell of a set.

    Args:
        cells: bool array (any shape, 1-D to 3-D for ``edt``/``fmm``, any for ``scipy``);
            True marks the set the wave starts from.
        resolution: cell edge length; the result is in the same unit.
        method: ``"edt"`` exact Euclidean distance transform (default); ``"scipy"`` the
            same with ``scipy.ndimage``; ``"fmm"`` fast marching (scikit-fmm), which measures
            to the set's boundary half a cell beyond its centres, so ``h/2`` is added to agree
            with the exact transform on face neighbours.
        order: fast-marching order (1 or 2), only for ``method="fmm"``.

    Returns:
        float array of the same shape; 0 on the set, ``inf`` everywhere if the set is empty.
    """
    cells = np.asarray(cells, dtype=bool)
    if not cells.any():
        return np.full(cells.shape, np.inf)
    if method == "edt" and cells.ndim <= 3:
        # edt measures non-zero voxels to the nearest zero voxel; its threads split
        # independent lines, so the result does not depend on their number.
        threads = min(os.cpu_count() or 1, 4)
        return edt.edt(np.ascontiguousarray(~cells), black_border=False, parallel=threads).astype(float) * resolution
    if method in ("edt", "scipy"):
        return ndimage.distance_transform_edt(~cells) * resolution
    if method == "fmm":
        if cells.all():
            return np.zeros(cells.shape)
        phi = np.where(cells, -1.0, 1.0)
        distance = skfmm.distance(phi, dx=float(resolution), order=int(order))
        return np.where(cells, 0.0, np.asarray(distance) + 0.5 * resolution)
    raise ValueError(f"unknown distance method {method!r}: use 'edt', 'scipy' or 'fmm'")


# -- travel-time wave --------------------------------------------------------------------
def travel_time(
    speed: np.ndarray,
    resolution: float,
    seed_index,
    method: str = "fmm",
    order: int = 1,
) -> np.ndarray:
    """Arrival time over the whole grid of a wave from one point under a speed map.

    Args:
        speed: speed F per cell, shape (n_1, ..., n_d), values >= 0 (0 = blocked).
        resolution: cell edge ``h`` (world units).
        seed_index: continuous index of the seed, shape (d,) (cell centres are whole
            numbers, see :class:`fml_drake.grid.Grid`).
        method: ``"fmm"`` the compiled solver (first order); ``"skfmm"`` scikit-fmm.
        order: 1 or 2, scikit-fmm only.

    Returns:
        T, same shape as ``speed``; ``inf`` where the wave never arrives.
    """
    speed = np.asarray(speed, dtype=float)
    if method == "fmm":
        from fml_drake import eikonal  # lazy: the compiled march's kernels load only for method='fmm'

        if speed.ndim > 3:
            raise ValueError(f"the compiled march handles 1-D to 3-D grids, got {speed.ndim}-D; use method='skfmm'")
        wave = eikonal.Wave(eikonal.cell_map(speed, resolution), seed_index)
        wave.march()
        return wave.known_time().reshape(speed.shape)
    if method == "skfmm":
        return _skfmm_travel_time(speed, resolution, np.asarray(seed_index, dtype=float), order)
    raise ValueError(f"unknown travel-time method {method!r}: use 'fmm' or 'skfmm'")


def _skfmm_travel_time(speed, resolution, seed_index, order):

    # A level set whose zero contour is a small sphere around the seed: scikit-fmm
    # initialises the cells next to it from the exact distance, so the seed keeps its
    # sub-cell position; the sphere's radius is added back afterwards.
    radius = 1.0 * resolution
    index_grids = np.meshgrid(*[np.arange(n, dtype=float) for n in speed.shape], indexing="ij")
    distance = resolution * np.sqrt(sum((g - s) ** 2 for g, s in zip(index_grids, seed_index)))
    phi = np.ma.MaskedArray(distance - radius, mask=speed <= 0)
    seed_speed = float(_interpolate(speed, seed_index))
    time = skfmm.travel_time(phi, np.where(speed > 0, speed, 1.0), dx=float(resolution), order=int(order))
    time = np.ma.filled(time, np.inf).astype(float)
    inside = distance <= radius
    time = np.where(inside, distance / max(seed_speed, 1e-12), time + radius / max(seed_speed, 1e-12))
    time[speed <= 0] = np.inf
    return time


def _interpolate(values: np.ndarray, index: np.ndarray) -> float:
    """Multilinear interpolation of a cell array at one continuous index (clamped)."""

    return float(map_coordinates(values, np.asarray(index, dtype=float).reshape(-1, 1), order=1, mode="nearest")[0])
