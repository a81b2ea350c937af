"""The paper-style figure of one 3-D experiment (matplotlib, Agg), axes in cm in the grid frame.

(a) demonstrations (blue), planned path (green), start point (red dot), goal (red star),
obstacle surface cells (grey; an obstacle added after teaching in brown). (b) the 3-D velocity
map: the cells with F >= ``high_speed`` coloured by F, the fast "lines" the planner can use.
(c) F on the horizontal slice through the goal, with the demonstrations and the path projected
on it; or, when an obstacle was added after teaching, the fast cells before it was added.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

__all__ = ["FigureData", "experiment_figure"]

CM = 100.0
TABLE_TOP_Z = 0.80  # m, in every shipped scenario (the pedestal's top too)


@dataclass
class FigureData:
    """What the figure shows (W frame, m).

    Attributes:
        title: the figure's title. grid: the planner's Grid.
        demonstrations_W: list of (N_i, 3). path_W: (M, 3) the planned path.
        start_W, goal_W: (3,). velocity_map: F. obstacles: bool, every obstacle cell.
        late_obstacles: bool, cells of obstacles added after teaching (or None).
        velocity_map_before: F before they were added (or None).
    """

    title: str
    grid: object
    demonstrations_W: list
    path_W: np.ndarray
    start_W: np.ndarray
    goal_W: np.ndarray
    velocity_map: np.ndarray
    obstacles: np.ndarray
    late_obstacles: np.ndarray | None = None
    velocity_map_before: np.ndarray | None = None


def _view_box(grid, paths, pad: float = 0.08):
    points = np.concatenate([np.asarray(p).reshape(-1, 3) for p in paths])
    return np.maximum(points.min(axis=0) - pad, grid.lower), np.minimum(points.max(axis=0) + pad, grid.upper)


def _cells_in_box(grid, mask, lower, upper, limit: int, rng):
    """Centres (n, 3) of the True cells of ``mask`` inside [lower, upper], subsampled to ``limit``."""
    lo = np.clip(np.floor((lower - grid.lower) / grid.resolution).astype(int), 0, np.asarray(grid.shape))
    hi = np.clip(np.ceil((upper - grid.lower) / grid.resolution).astype(int), 0, np.asarray(grid.shape))
    cells = np.argwhere(mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]) + lo
    if len(cells) > limit:
        cells = cells[np.sort(rng.choice(len(cells), limit, replace=False))]
    return grid.lower + (cells + 0.5) * grid.resolution, cells


class _Figure:
    def __init__(self, data: FigureData, high_speed: float):
        from scipy.ndimage import binary_erosion

        self.data, self.high_speed = data, high_speed
        self.rng = np.random.default_rng(0)
        self.lower, self.upper = _view_box(data.grid, list(data.demonstrations_W) + [data.path_W, data.start_W,
                                                                                     data.goal_W])
        self.surface = data.obstacles & ~binary_erosion(data.obstacles)
        self.late_surface = None if data.late_obstacles is None else data.late_obstacles & ~binary_erosion(data.late_obstacles)

    def decorate(self, axes, label):
        lower, upper = self.lower, self.upper
        axes.set_xlim(lower[0] * CM, upper[0] * CM)
        axes.set_ylim(lower[1] * CM, upper[1] * CM)
        axes.set_zlim(lower[2] * CM, upper[2] * CM)
        axes.set_xlabel("x (cm)")
        axes.set_ylabel("y (cm)")
        axes.set_zlabel("z (cm)")
        axes.set_title(label, fontsize=10)
        axes.set_box_aspect(upper - lower)
        axes.view_init(elev=28, azim=-125)

    def obstacles(self, axes):
        grid = self.data.grid
        centres, _ = _cells_in_box(grid, self.surface, self.lower, self.upper, 4000, self.rng)
        if len(centres):
            # the table top (and lower) light, anything standing above it darker
            above = centres[:, 2] > TABLE_TOP_Z + grid.resolution
            axes.scatter(*(centres[~above].T * CM), s=1.5, c="0.6", alpha=0.25, depthshade=False)
            axes.scatter(*(centres[above].T * CM), s=2.5, c="0.3", alpha=0.45, depthshade=False)
        if self.late_surface is not None:
            centres, _ = _cells_in_box(grid, self.late_surface, self.lower, self.upper, 3000, self.rng)
            axes.scatter(*(centres.T * CM), s=3, c="#8c564b", alpha=0.5, depthshade=False)

    def paths(self, axes):
        data = self.data
        for i, demo in enumerate(data.demonstrations_W):
            axes.plot(*(np.asarray(demo).T * CM), color="tab:blue", lw=1.2, label="demonstrations" if i == 0 else None)
        axes.plot(*(np.asarray(data.path_W).T * CM), color="tab:green", lw=2.5, label="planned path")
        axes.scatter(*(np.asarray(data.start_W) * CM), color="red", s=40, label="start P0", depthshade=False)
        axes.scatter(*(np.asarray(data.goal_W) * CM), color="red", marker="*", s=90, label="goal Pf", depthshade=False)

    def fast_cells(self, axes, speed, label):
        centres, cells = _cells_in_box(self.data.grid, speed >= self.high_speed, self.lower, self.upper, 7000, self.rng)
        values = speed[tuple(cells.T)] if len(cells) else np.zeros(0)
        artist = axes.scatter(*(centres.T * CM), s=2, c=values, cmap="autumn_r", vmin=self.high_speed, vmax=1.0,
                              alpha=0.35, depthshade=False)
        self.obstacles(axes)
        axes.plot(*(np.asarray(self.data.path_W).T * CM), color="tab:green", lw=2.5)
        axes.scatter(*(np.asarray(self.data.start_W) * CM), color="red", s=40, depthshade=False)
        self.decorate(axes, label)
        return artist

    def goal_slice(self, figure, axes):
        data, grid = self.data, self.data.grid
        k = int(grid.cell_of(data.goal_W)[0][2])
        lo = np.clip(np.floor((self.lower - grid.lower) / grid.resolution).astype(int), 0, None)
        hi = np.ceil((self.upper - grid.lower) / grid.resolution).astype(int)
        window = data.velocity_map[lo[0]:hi[0], lo[1]:hi[1], k]
        extent = [(grid.lower[0] + lo[0] * grid.resolution) * CM, (grid.lower[0] + hi[0] * grid.resolution) * CM,
                  (grid.lower[1] + lo[1] * grid.resolution) * CM, (grid.lower[1] + hi[1] * grid.resolution) * CM]
        image = axes.imshow(window.T, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
        for demo in data.demonstrations_W:
            axes.plot(*(np.asarray(demo)[:, :2].T * CM), color="tab:blue", lw=0.8)
        axes.plot(*(np.asarray(data.path_W)[:, :2].T * CM), color="tab:green", lw=2)
        axes.scatter(*(np.asarray(data.start_W)[:2] * CM), color="red", s=30, zorder=3)
        axes.scatter(*(np.asarray(data.goal_W)[:2] * CM), color="red", marker="*", s=70, zorder=3)
        axes.set_xlabel("x (cm)")
        axes.set_ylabel("y (cm)")
        axes.set_title(f"(c) F on the slice z = {(grid.lower[2] + (k + 0.5) * grid.resolution) * CM:.0f} cm "
                       "(paths projected)", fontsize=10)
        figure.colorbar(image, ax=axes, shrink=0.8, label="F")


def experiment_figure(path, data: FigureData, *, high_speed: float = 0.8) -> pathlib.Path:
    """Draw the figure described in the module docstring to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drawing = _Figure(data, high_speed)
    figure = plt.figure(figsize=(17, 5.6))
    figure.suptitle(data.title)
    axes = figure.add_subplot(1, 3, 1, projection="3d")
    drawing.obstacles(axes)
    drawing.paths(axes)
    axes.legend(loc="upper left", fontsize=8)
    drawing.decorate(axes, "(a) learned data (blue) and generated path (green)")
    axes = figure.add_subplot(1, 3, 2, projection="3d")
    artist = drawing.fast_cells(axes, data.velocity_map, f"(b) velocity map: cells with F >= {high_speed}")
    figure.colorbar(artist, ax=axes, shrink=0.6, label="F")
    if data.velocity_map_before is not None:
        axes = figure.add_subplot(1, 3, 3, projection="3d")
        drawing.fast_cells(axes, data.velocity_map_before, "(c) the same cells before the box was added (Eq. 7)")
    else:
        drawing.goal_slice(figure, figure.add_subplot(1, 3, 3))
    figure.tight_layout()
    path = pathlib.Path(path)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path
