"""FM² velocity maps: the first wave, from obstacles, turned into a speed F in [0, 1].

Two saturation variants of the paper (section 2, Figs. 4 and 5):

- ``sat`` (a fraction): the distance to the nearest obstacle, normalised by its
  largest value over the grid, is clipped at ``sat`` and rescaled to [0, 1]; speed
  is 1 wherever the obstacle is farther than ``sat`` times the largest distance.
- ``aoi`` (cells): speed grows linearly from 0 on the obstacles to 1 at a safety
  distance of ``aoi`` cells.
"""

from __future__ import annotations

import numpy as np

from fml_drake.waves import distance_from


def fm2_velocity_map(
    obstacles: np.ndarray,
    sat: float | None = None,
    aoi: float | None = None,
    method: str = "edt",
) -> np.ndarray:
    """Velocity map of an occupancy grid.

    Args:
        obstacles: bool array, True on occupied cells.
        sat: saturation as a fraction in (0, 1] of the largest obstacle distance.
        aoi: safety distance in cells (> 0). Exactly one of ``sat`` and ``aoi``.
        method: distance wave, see :func:`fml_drake.waves.distance_from`.

    Returns:
        F, float array of the same shape, 0 on obstacles, in [0, 1]; all ones if there
        is no obstacle.
    """
    if (sat is None) == (aoi is None):
        raise ValueError("give exactly one of sat (a fraction) and aoi (a distance in cells)")
    obstacles = np.asarray(obstacles, dtype=bool)
    if not obstacles.any():
        return np.ones(obstacles.shape)
    distance = distance_from(obstacles, 1.0, method=method)
    if sat is not None:
        if not 0.0 < sat <= 1.0:
            raise ValueError(f"sat must lie in (0, 1], got {sat}")
        largest = float(distance.max())
        return np.minimum(distance / (sat * largest), 1.0)
    if not aoi > 0:
        raise ValueError(f"aoi must be a positive number of cells, got {aoi}")
    return np.minimum(distance / float(aoi), 1.0)


def apply_obstacles(speed: np.ndarray, obstacle_speed: np.ndarray, sat: float) -> np.ndarray:
    """Slow a learned velocity map near obstacles (Eq. 7).

    The obstacles' FM² map ``F_o`` (in [0, 1]) is saturated at ``sat``:
    ``F_o,sat = sat F_o``, which rises from 0 on the obstacles to ``sat`` at the edge of
    their area of influence. ``F := min(F_o,sat, F)`` wherever ``F_o,sat < sat``; elsewhere
    F is kept, so the learned tubes survive away from the obstacles and, near them, F
    falls below the speed of cells without experience.
    """
    saturated = sat * obstacle_speed
    return np.where(saturated < sat, np.minimum(saturated, speed), speed)
