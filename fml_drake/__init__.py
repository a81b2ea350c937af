"""fml_drake: Fast Marching Learning (FML) of point-to-point robot motions.

Notation, used throughout the package:

- **grid**: an axis-aligned box of cubic cells of edge ``h`` (``Grid.resolution``,
  world units). Cell arrays index as ``[i, j(, k)]`` along x, y(, z); the centre of
  cell ``i`` is ``lower + (i + 0.5) h``. Point arrays are ``(n_points, n_dims)``.
- **F**: the velocity (speed) map, one value per cell in ``[0, 1]``; 0 inside
  obstacles, ``sat`` far from any demonstration, 1 on the demonstrations.
- **T**: arrival time of a wave started at the goal and moving at speed F;
  units are world length / speed, so in free space at ``F = 1`` T is distance.
- **sat**: saturation, the speed given to cells without experience (FML), or the
  fraction of the largest obstacle distance above which speed is 1 (FM²).
- **aoi**: area of influence, a radius in cells: the tube around each
  demonstration (FML) or the safety distance around obstacles (FM²).
- **kappa** (κ): the mean of F along a planned path (Eq. 6); a path with κ below
  ``kappa_threshold`` is learned automatically.

The core never imports pydrake; the Drake layer is ``fml_drake.systems``.
"""

from __future__ import annotations

import importlib

__version__ = "0.3.0"

# public name -> module that defines it (imported on first use, so that the
# light modules stay importable without the heavy ones)
_EXPORTS = {
    "Grid": "fml_drake.grid",
    "NoPathError": "fml_drake.paths",
    "PlanResult": "fml_drake.learning",
    "Experience": "fml_drake.learning",
    "FastMarchingLearner": "fml_drake.learning",
    "FmlConfig": "fml_drake.config",
    "fm2_velocity_map": "fml_drake.fm2",
    "distance_from": "fml_drake.waves",
    "travel_time": "fml_drake.waves",
    "time_parametrize": "fml_drake.paths",
    "tangent_field": "fml_drake.anisotropic",
    "riemannian_metric": "fml_drake.anisotropic",
    "riemannian_travel_time": "fml_drake.anisotropic",
    "geodesic_path": "fml_drake.anisotropic",
    "GeodesicTracer": "fml_drake.anisotropic",
    "orientations_along": "fml_drake.orientation",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module_name = _EXPORTS.get(name)
    if module_name is None:
        raise AttributeError(f"module 'fml_drake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
