"""The paper-style figure of one 3-D experiment (matplotlib, Agg), axes in cm in the grid frame,
and the pouring experiment's figure (:func:`pour_figure`, tool frames along the paths).

Colours follow :mod:`fml_drake.style` (the playback's too): demonstrations purple, planned path
green, start gold, goal magenta. (a) the demonstrations, the planned path, the start and the goal
over the obstacles' surface cells: the table top light grey, what stands on it dark grey, an
obstacle added after teaching brown. (b) the 3-D velocity map: the cells with F >= ``high_speed``
coloured by F (its colour bar), the fast "lines" the planner can use. (c) F on the horizontal
slice through the goal (its colour bar), with the demonstrations and the path projected on it;
or, when an obstacle was added after teaching, the fast cells before it was added. Every panel
has a legend of its marks; axes in cm.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_erosion

from fml_drake.orientation import angles_between
from fml_drake.style import hex_colour
from fml_drake.systems.playback.replay import tool_axes

__all__ = ["FigureData", "PourFigureData", "experiment_figure", "pour_figure"]

CM = 100.0
# surface cells of the obstacles: the table top (and below), what stands on it, what was added after teaching
TABLE_GREY, OBSTACLE_GREY, LATE_OBSTACLE = "0.6", "0.3", "#8c564b"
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


def _decorate_3d(axes, lower, upper, label, *, elev: float, azim: float, zoom: float = 1.0) -> None:
    """Limits (the box [lower, upper], m, drawn in cm), axis labels, title, true aspect, view."""
    axes.set_xlim(lower[0] * CM, upper[0] * CM)
    axes.set_ylim(lower[1] * CM, upper[1] * CM)
    axes.set_zlim(lower[2] * CM, upper[2] * CM)
    axes.set_xlabel("x (cm)")
    axes.set_ylabel("y (cm)")
    axes.set_zlabel("z (cm)")
    axes.set_title(label, fontsize=10)
    axes.set_box_aspect(upper - lower, zoom=zoom)
    axes.view_init(elev=elev, azim=azim)


def _surface(mask) -> np.ndarray:
    """The cells of ``mask`` with a neighbour outside it (what is drawn of a solid)."""
    return mask & ~binary_erosion(mask)


class _Figure:
    def __init__(self, data: FigureData, high_speed: float):
        self.data, self.high_speed = data, high_speed
        self.rng = np.random.default_rng(0)
        self.lower, self.upper = _view_box(data.grid, list(data.demonstrations_W) + [data.path_W, data.start_W,
                                                                                     data.goal_W])
        self.surface = _surface(data.obstacles)
        self.late_surface = None if data.late_obstacles is None else _surface(data.late_obstacles)

    def decorate(self, axes, label):
        _decorate_3d(axes, self.lower, self.upper, label, elev=28, azim=-125)

    def obstacles(self, axes):
        grid = self.data.grid
        centres, _ = _cells_in_box(grid, self.surface, self.lower, self.upper, 4000, self.rng)
        if len(centres):
            # the table top (and lower) light, anything standing above it darker
            above = centres[:, 2] > TABLE_TOP_Z + grid.resolution
            axes.scatter(*(centres[~above].T * CM), s=1.5, c=TABLE_GREY, alpha=0.25, depthshade=False,
                         label="table top (surface cells)")
            axes.scatter(*(centres[above].T * CM), s=2.5, c=OBSTACLE_GREY, alpha=0.45, depthshade=False,
                         label="obstacles on the table (surface cells)")
        if self.late_surface is not None:
            centres, _ = _cells_in_box(grid, self.late_surface, self.lower, self.upper, 3000, self.rng)
            axes.scatter(*(centres.T * CM), s=3, c=LATE_OBSTACLE, alpha=0.5, depthshade=False,
                         label="box added after teaching (surface cells)")

    def paths(self, axes, *, demonstrations: bool = True):
        data = self.data
        if demonstrations:
            for i, demo in enumerate(data.demonstrations_W):
                axes.plot(*(np.asarray(demo).T * CM), color=hex_colour("demonstrations"), lw=1.2,
                          label="demonstrations" if i == 0 else None)
        axes.plot(*(np.asarray(data.path_W).T * CM), color=hex_colour("planned"), lw=2.5, label="planned path")
        axes.scatter(*(np.asarray(data.start_W) * CM), color=hex_colour("start"), edgecolors="k", s=45,
                     label="start P0", depthshade=False)
        axes.scatter(*(np.asarray(data.goal_W) * CM), color=hex_colour("goal"), edgecolors="k", marker="*", s=110,
                     label="goal Pf", depthshade=False)

    def fast_cells(self, axes, speed, label):
        centres, cells = _cells_in_box(self.data.grid, speed >= self.high_speed, self.lower, self.upper, 7000, self.rng)
        values = speed[tuple(cells.T)] if len(cells) else np.zeros(0)
        artist = axes.scatter(*(centres.T * CM), s=2, c=values, cmap="autumn_r", vmin=self.high_speed, vmax=1.0,
                              alpha=0.35, depthshade=False, label=f"cells with F >= {self.high_speed:g} (colour: F)")
        self.obstacles(axes)
        self.paths(axes, demonstrations=False)
        self.decorate(axes, label)
        _legend(axes)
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
        for i, demo in enumerate(data.demonstrations_W):
            axes.plot(*(np.asarray(demo)[:, :2].T * CM), color=hex_colour("demonstrations"), lw=0.8,
                      label="demonstrations (projected)" if i == 0 else None)
        axes.plot(*(np.asarray(data.path_W)[:, :2].T * CM), color=hex_colour("planned"), lw=2,
                  label="planned path (projected)")
        axes.scatter(*(np.asarray(data.start_W)[:2] * CM), color=hex_colour("start"), edgecolors="k", s=35, zorder=3,
                     label="start P0")
        axes.scatter(*(np.asarray(data.goal_W)[:2] * CM), color=hex_colour("goal"), edgecolors="k", marker="*", s=90,
                     zorder=3, label="goal Pf")
        axes.legend(loc="upper left", fontsize=7, framealpha=0.85)
        axes.set_xlabel("x (cm)")
        axes.set_ylabel("y (cm)")
        axes.set_title(f"(c) F on the slice z = {(grid.lower[2] + (k + 0.5) * grid.resolution) * CM:.0f} cm "
                       "(paths projected)", fontsize=10)
        figure.colorbar(image, ax=axes, shrink=0.8, label="F (speed, 0-1)")


def _legend(axes) -> None:
    """The axes' legend, its point marks drawn opaque and large enough to read."""
    legend = axes.legend(loc="upper left", fontsize=7, framealpha=0.85, markerscale=1.0)
    for handle in legend.legend_handles:
        if hasattr(handle, "set_alpha"):
            handle.set_alpha(1.0)
        if hasattr(handle, "set_sizes") and len(handle.get_sizes()) and handle.get_sizes()[0] < 20:
            handle.set_sizes([20])


def experiment_figure(path, data: FigureData, *, high_speed: float = 0.8) -> pathlib.Path:
    """Draw the figure described in the module docstring to ``path`` (PNG)."""
    import matplotlib  # lazy: matplotlib is heavy; only a run that draws a figure loads it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: as matplotlib, after the headless backend is chosen

    drawing = _Figure(data, high_speed)
    figure = plt.figure(figsize=(17, 5.6))
    figure.suptitle(data.title)
    axes = figure.add_subplot(1, 3, 1, projection="3d")
    drawing.obstacles(axes)
    drawing.paths(axes)
    _legend(axes)
    drawing.decorate(axes, "(a) learned data and generated path")
    axes = figure.add_subplot(1, 3, 2, projection="3d")
    artist = drawing.fast_cells(axes, data.velocity_map, f"(b) velocity map: cells with F >= {high_speed}")
    figure.colorbar(artist, ax=axes, shrink=0.6, label="F (speed, 0-1)")
    if data.velocity_map_before is not None:
        axes = figure.add_subplot(1, 3, 3, projection="3d")
        artist = drawing.fast_cells(axes, data.velocity_map_before, "(c) the same cells before the box was added (Eq. 7)")
        figure.colorbar(artist, ax=axes, shrink=0.6, label="F (speed, 0-1)")
    else:
        drawing.goal_slice(figure, figure.add_subplot(1, 3, 3))
    figure.tight_layout()
    path = pathlib.Path(path)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


# -- the pouring experiment (tool orientation) ---------------------------------------------------------
@dataclass
class PourFigureData:
    """What the pouring figure shows (W frame, m; orientations as unit quaternions w, x, y, z).

    Attributes:
        grid: the planner's Grid. obstacles: bool ``grid.shape``. goal_W: (3,).
        demonstrations_W, demonstration_orientations_W: lists of (N_i, 3), (N_i, 4).
        fml_W, fml_orientations_W: the FML reproductions (planned). dmp_W, dmp_orientations_W: the DMP's.
        starts_W: (3,) each reproduction's start; start_kinds: ``"demonstration start"`` / ``"new start"``.
        R_reference: (4,) the orientation the turn is measured from (the tool pointing down).
        title: the figure's title.
    """

    grid: object
    obstacles: np.ndarray
    goal_W: np.ndarray
    demonstrations_W: list
    demonstration_orientations_W: list
    fml_W: list
    fml_orientations_W: list
    dmp_W: list
    dmp_orientations_W: list
    starts_W: list
    start_kinds: list
    R_reference: np.ndarray
    title: str = ""


# demonstrations and FML's plans as in every output (fml_drake.style); the DMP peer in a colour of its own
POUR_COLOURS = {"demonstrations": hex_colour("demonstrations"), "fml": hex_colour("planned"), "dmp": "tab:orange"}
POUR_FRAME_SPACING = 0.05  # m of path between the tool frames drawn
AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")


def _tool_frames(axes, positions, orientations, spacing: float = POUR_FRAME_SPACING, length: float = 0.04):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection  # lazy: matplotlib's, loaded with the figure

    origins, vectors = tool_axes(positions, orientations, spacing=spacing, length=length)
    for vector, colour in zip(vectors, AXIS_COLOURS):
        segments = np.stack([origins, origins + vector], axis=1) * CM
        axes.add_collection3d(Line3DCollection(segments, colors=colour, linewidths=1.8))


def _turn_deg(orientations, reference) -> np.ndarray:
    return np.degrees(angles_between(orientations, reference))


def pour_figure(path, data: PourFigureData) -> pathlib.Path:
    """(a) the demonstrations, (b) the FML reproductions and (c) the Cartesian DMP's, each with tool
    frames every 5 cm (x red, y green, z blue: the pointer), seen from the side (+x); (d) the tool's
    turn from pointing down along y, the direction the tool travels. Axes in cm, W frame; the box
    as its surface cells."""
    import matplotlib  # lazy: matplotlib is heavy; only a run that draws a figure loads it

    matplotlib.use("Agg")
    # lazy: as matplotlib, after the headless backend is chosen
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    start_colour, goal_colour = hex_colour("start"), hex_colour("goal")
    figure = plt.figure(figsize=(19, 12.5))
    figure.suptitle(data.title, fontsize=11)
    everything = list(data.demonstrations_W) + list(data.fml_W) + list(data.dmp_W) + [data.goal_W]
    lower, upper = _view_box(data.grid, everything, pad=0.05)
    lower[2] = TABLE_TOP_Z + data.grid.resolution  # down to the table, so the box shows whole
    box, _ = _cells_in_box(data.grid, _surface(data.obstacles), lower, upper, 3000, np.random.default_rng(0))
    box = box[box[:, 2] > TABLE_TOP_Z + data.grid.resolution]  # the box, not the table top
    panels = (("(a) the three demonstrations", data.demonstrations_W, data.demonstration_orientations_W,
               POUR_COLOURS["demonstrations"]),
              ("(b) FML: the planned motions, orientation from the experience near the path", data.fml_W,
               data.fml_orientations_W, POUR_COLOURS["fml"]),
              ("(c) Cartesian DMP (movement_primitives) from the same starts", data.dmp_W, data.dmp_orientations_W,
               POUR_COLOURS["dmp"]))
    for index, (label, paths, orientations, colour) in enumerate(panels, start=1):
        axes = figure.add_subplot(2, 2, index, projection="3d")
        axes.scatter(*(box.T * CM), s=2, c="0.55", alpha=0.35, depthshade=False)
        if index > 1:
            for demo in data.demonstrations_W:
                axes.plot(*(np.asarray(demo).T * CM), color="0.7", lw=0.8)
        for p, q in zip(paths, orientations):
            axes.plot(*(np.asarray(p).T * CM), color=colour, lw=1.6)
            _tool_frames(axes, p, q)
        for start, kind in zip(data.starts_W, data.start_kinds):
            axes.scatter(*(np.asarray(start) * CM), color=start_colour, edgecolors="k",
                         marker="o" if kind == "demonstration start" else "^", s=40, depthshade=False)
        axes.scatter(*(np.asarray(data.goal_W) * CM), color=goal_colour, edgecolors="k", marker="*", s=120, depthshade=False)
        # seen from the side: the tool turns about -x, so the pointer swings in the y-z plane
        _decorate_3d(axes, lower, upper, label, elev=14, azim=-28, zoom=1.25)
    handles = [Line2D([], [], color=POUR_COLOURS["demonstrations"], lw=1.6, label="demonstration"),
               Line2D([], [], color=POUR_COLOURS["fml"], lw=1.6, label="FML reproduction"),
               Line2D([], [], color=POUR_COLOURS["dmp"], lw=1.6, label="DMP reproduction"),
               Line2D([], [], color="0.7", lw=0.8, label="demonstrations (for comparison)")]
    handles += [Line2D([], [], color=c, lw=1.3, label=f"tool {a} axis" + (" (the pointer)" if a == "z" else ""))
                for a, c in zip("xyz", AXIS_COLOURS)]
    handles += [Line2D([], [], color=start_colour, mec="k", marker="o", ls="", label="start of a demonstration"),
                Line2D([], [], color=start_colour, mec="k", marker="^", ls="", label="new start"),
                Line2D([], [], color=goal_colour, mec="k", marker="*", ms=11, ls="", label="goal"),
                Line2D([], [], color="0.55", marker=".", ls="", label="box (surface cells)")]
    figure.legend(handles=handles, loc="lower left", ncol=6, fontsize=9, bbox_to_anchor=(0.02, 0.005))
    axes = figure.add_subplot(2, 2, 4)
    for kind, paths, orientations, style in (
            ("demonstrations", data.demonstrations_W, data.demonstration_orientations_W, {}),
            ("fml", data.fml_W, data.fml_orientations_W, {}), ("dmp", data.dmp_W, data.dmp_orientations_W, {})):
        for i, (p, q) in enumerate(zip(paths, orientations)):
            new = kind != "demonstrations" and data.start_kinds[i] == "new start"
            axes.plot(np.asarray(p)[:, 1] * CM, _turn_deg(q, data.R_reference), color=POUR_COLOURS[kind], lw=1.4,
                      ls="--" if new else "-", **style)
    axes.legend(handles=[Line2D([], [], color=POUR_COLOURS["demonstrations"], label="demonstrations"),
                         Line2D([], [], color=POUR_COLOURS["fml"], label="FML from a demonstration's start"),
                         Line2D([], [], color=POUR_COLOURS["fml"], ls="--", label="FML from a new start"),
                         Line2D([], [], color=POUR_COLOURS["dmp"], label="DMP from a demonstration's start"),
                         Line2D([], [], color=POUR_COLOURS["dmp"], ls="--", label="DMP from a new start")],
                fontsize=9, loc="upper left")
    axes.set_xlabel("y (cm), the direction the tool travels")
    axes.set_ylabel("tool turned from pointing down (deg)")
    axes.set_title("(d) the turn along the way: where the tool pours", fontsize=10)
    axes.grid(alpha=0.3)
    figure.tight_layout(rect=(0, 0.05, 1, 0.97))
    path = pathlib.Path(path)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path

