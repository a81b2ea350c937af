"""One colour scheme and one viewpoint for every drawing of a motion (figures, meshcat, rerun).

A mark means the same thing in every output: the demonstrations, the planned path, a plan the
whole-arm check rejected, a plan stopped while running, the executed tool path, the start and
the goal. Colours are 8-bit RGB; :func:`rgb01` and :func:`hex_colour` convert them.

The colours keep clear of the scene's own (the arm's steel blue, hue about 205 degrees; the
table's and box's browns, hue 20-36 degrees), so each mark can be told apart in a screenshot.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLOURS", "LABELS", "VIEW_AZIMUTH_DEG", "VIEW_ELEVATION_DEG", "hex_colour", "rgb01", "view_direction"]

COLOURS = {
    "demonstrations": (148, 103, 189),  # purple
    "planned": (44, 160, 44),  # green
    "executed": (23, 190, 207),  # cyan
    "rejected": (214, 39, 40),  # red
    "stopped": (188, 189, 34),  # olive
    "start": (255, 200, 0),  # gold
    "goal": (255, 0, 255),  # magenta
    "perceived": (227, 119, 194),  # pink
}

LABELS = {
    "demonstrations": "demonstrations",
    "planned": "planned path",
    "executed": "executed tool path",
    "rejected": "plan rejected by the whole-arm check",
    "stopped": "plan stopped while running",
    "start": "start",
    "goal": "goal",
    "perceived": "cells the cameras saw",
}

# the 3-D view of figures and playback: matplotlib's (elevation, azimuth) convention, degrees
VIEW_ELEVATION_DEG = 28.0
VIEW_AZIMUTH_DEG = -125.0


def rgb01(name: str) -> tuple:
    """The colour of ``name`` as three floats in [0, 1]."""
    return tuple(c / 255.0 for c in COLOURS[name])


def hex_colour(name: str) -> str:
    """The colour of ``name`` as ``#rrggbb``."""
    return "#" + "".join(f"{c:02x}" for c in COLOURS[name])


def view_direction(elevation_deg: float = VIEW_ELEVATION_DEG, azimuth_deg: float = VIEW_AZIMUTH_DEG) -> np.ndarray:
    """Unit vector from the scene's centre towards the eye (z up), for the given view angles."""
    elevation, azimuth = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
