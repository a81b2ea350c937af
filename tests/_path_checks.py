"""Whether a planned path keeps out of obstacle cells along its segments, not only at its points.

The test is the planner's own exact crossing test, :func:`fml_drake._cells.segment_clear`
(Amanatides-Woo cell traversal; conservative: a segment through an obstacle's edge or
corner, or along one of its faces, counts as crossing it), which ``tests/test_segment.py``
checks against the definition. Every step of a descent is taken only if that test passes,
so every segment of a returned path passes it. A check of the path's points alone lets a
step that cuts an obstacle's corner between two free points through.
"""

from __future__ import annotations

import numpy as np

from fml_drake._cells import segment_clear, shape3_of


def crossing_segments(path, grid, obstacles) -> list[int]:
    """Indices of the segments of ``path`` ((m, d) world points on ``grid``) that meet an
    obstacle cell (``obstacles``: bool, the grid's shape) by the planner's exact test."""
    path = np.asarray(path, dtype=float)
    d = path.shape[1]
    edges = np.full((len(path), 3), 0.5)  # edge coordinates: cell i spans [i, i + 1)
    edges[:, :d] = (path - np.asarray(grid.lower, dtype=float)) / grid.resolution
    blocked = np.ascontiguousarray(obstacles, dtype=bool).reshape(-1)
    shape3 = shape3_of(np.asarray(obstacles).shape)
    return [s for s in range(len(path) - 1) if not segment_clear(edges[s], edges[s + 1], blocked, shape3)]


def assert_segments_clear(path, grid, obstacles, what: str = "the path") -> None:
    """Every segment of ``path`` keeps out of the obstacle cells (and so does every point)."""
    crossing = crossing_segments(path, grid, obstacles)
    assert not crossing, (f"{len(crossing)} segments of {what} cross obstacle cells, the first "
                          f"{np.asarray(path)[crossing[0]].tolist()} -> {np.asarray(path)[crossing[0] + 1].tolist()}")
