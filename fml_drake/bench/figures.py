"""Figures of the LASA benchmark (matplotlib on the Agg canvas; no display, no pyplot).

- :func:`render_shape_figure`: one panel per method on one shape;
- :func:`render_overview`: every shape on one sheet;
- :func:`render_sweep`: the heat map of a sat x aoi sweep.

Axes in millimetres, like the data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .data import Shape
from .methods import MethodOutcome
from .report import per_shape_means


def _new_figure(width: float, height: float, layout: str | None = None):
    """A matplotlib figure on the Agg canvas (no pyplot, no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # lazy: matplotlib loads only when a figure is drawn
    from matplotlib.figure import Figure  # lazy: matplotlib loads only when a figure is drawn

    figure = Figure(figsize=(width, height), dpi=100, layout=layout)
    FigureCanvasAgg(figure)
    return figure


def _save(figure, path) -> None:
    """Write a figure as PNG to a file name (its folder created) or a binary file object."""
    if not hasattr(path, "write"):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format="png")


def _draw_demonstrations(axes, demonstrations, color="tab:red", size=1.5):
    for demo in demonstrations:
        points = demo.positions[::10]
        axes.scatter(points[:, 0], points[:, 1], s=size, color=color, linewidths=0, zorder=2)


def _speed_colours():
    """Greys from white (F = 0) to mid-grey (F = 1), so that the marks stay visible on fast cells."""
    from matplotlib import colormaps  # lazy: matplotlib loads only when a figure is drawn
    from matplotlib.colors import ListedColormap  # lazy: matplotlib loads only when a figure is drawn

    return ListedColormap(colormaps["Greys"](np.linspace(0.0, 0.5, 256)), name="speed")


def _draw_field(axes, field_data, arrows: int = 24):
    """The velocity map F as a grey background (darker is faster) and the
    descent direction -∇T as unit arrows on a coarse lattice; returns the image."""
    grid, speed_map, directions = field_data
    extent = (grid.lower[0], grid.upper[0], grid.lower[1], grid.upper[1])
    image = axes.imshow(speed_map.T, origin="lower", extent=extent, cmap=_speed_colours(), vmin=0, vmax=1.0,
                        zorder=0)  # fmt: skip
    step = max(1, int(round(max(grid.shape) / arrows)))
    xs, ys = grid.axes()
    sub = (slice(step // 2, None, step), slice(step // 2, None, step))
    gx, gy = np.meshgrid(xs[sub[0]], ys[sub[1]], indexing="ij")
    length = 0.7 * step * grid.resolution
    axes.quiver(gx, gy, directions[sub + (0,)] * length, directions[sub + (1,)] * length,
                color="dimgray", angles="xy", scale_units="xy", scale=1.0, width=0.003, zorder=1)  # fmt: skip
    return image


def _panel_size(width_mm: float, height_mm: float, longest: float = 3.2) -> tuple[float, float]:
    """Inches of a panel whose axes keep the data's aspect ratio (no blank band between rows)."""
    aspect = height_mm / width_mm
    if aspect <= 1.0:
        return longest, max(longest * aspect, 0.8)
    return max(longest / aspect, 0.8), longest


def render_shape_figure(path, shape: Shape, outcomes: Sequence[MethodOutcome], rows: Sequence[dict]) -> None:
    """One panel per method: demonstrations (red points), reproductions (blue),
    starts (black dots), goal (black star); FML panels show the velocity map F
    (colour bar) and the descent direction ``-∇T`` as unit arrows. Axes in mm."""
    from matplotlib.lines import Line2D  # lazy: matplotlib loads only when a figure is drawn

    means = per_shape_means(rows, "sea")
    n = len(outcomes)
    columns = min(4, max(n, 1))
    lines_count = int(math.ceil(n / columns))
    low, high = shape.bounds()
    pad = 0.08 * float(np.max(high - low))
    span = (high - low) + 2 * pad
    panel_w, panel_h = _panel_size(float(span[0]), float(span[1]))
    # room for titles and tick labels round each panel, the title, the legend and the colour bar
    figure = _new_figure(columns * (panel_w + 0.45) + 1.1, lines_count * (panel_h + 0.55) + 1.0, layout="constrained")
    image = None
    grid_axes = []
    for index, outcome in enumerate(outcomes):
        axes = figure.add_subplot(lines_count, columns, index + 1)
        grid_axes.append(axes)
        if outcome.field is not None:
            image = _draw_field(axes, outcome.field)
        _draw_demonstrations(axes, shape.demonstrations)
        for reproduction in outcome.reproductions:
            axes.plot(reproduction.positions[:, 0], reproduction.positions[:, 1], color="tab:blue", lw=1.0, zorder=3)
        starts = shape.starts
        axes.scatter(starts[:, 0], starts[:, 1], s=10, color="black", zorder=4)
        axes.scatter([shape.goal[0]], [shape.goal[1]], marker="*", s=60, color="black", zorder=4)
        if outcome.error is None:
            title = f"{outcome.name}  SEA {means.get((shape.name, outcome.name), math.nan):.0f} mm²"
        else:
            title = f"{outcome.name}: did not run"
            axes.text(0.5, 0.5, outcome.error[:80], transform=axes.transAxes, ha="center", fontsize=6, wrap=True)
        axes.set_title(title, fontsize=8)
        axes.set_xlim(low[0] - pad, high[0] + pad)
        axes.set_ylim(low[1] - pad, high[1] + pad)
        axes.set_aspect("equal")
        axes.tick_params(labelsize=6)
        if index // columns == lines_count - 1 or index + columns >= n:
            axes.set_xlabel("x (mm)", fontsize=7)
        if index % columns == 0:
            axes.set_ylabel("y (mm)", fontsize=7)
    marks = [
        Line2D([], [], ls="none", marker="o", ms=3, color="tab:red", label="demonstration (every 10th sample)"),
        Line2D([], [], color="tab:blue", lw=1.0, label="reproduction"),
        Line2D([], [], ls="none", marker="o", ms=4, color="black", label="start"),
        Line2D([], [], ls="none", marker="*", ms=9, color="black", label="goal"),
    ]
    if image is not None:
        marks.append(Line2D([], [], ls="none", marker=r"$\rightarrow$", ms=9, color="dimgray",
                            label="FML: direction -∇T (unit arrows)"))  # fmt: skip
        figure.colorbar(image, ax=grid_axes, shrink=0.7, label="FML velocity map F")
    figure.legend(handles=marks, loc="outside lower center", ncol=len(marks), fontsize=7, frameon=False)
    figure.suptitle(f"LASA {shape.name}", fontsize=10)
    _save(figure, path)


def render_overview(path: Path, reproductions_dir: Path, shapes: Sequence[str], highlight: str, second: str | None) -> None:
    """All shapes on one sheet: demonstrations (red), ``highlight`` method
    (blue) and ``second`` method (orange, dashed), read from the saved
    reproduction files."""
    columns = 6
    lines_count = int(math.ceil(len(shapes) / columns))
    figure = _new_figure(2.2 * columns, 2.2 * lines_count + 0.4)
    for index, name in enumerate(shapes):
        axes = figure.add_subplot(lines_count, columns, index + 1)
        with np.load(reproductions_dir / f"{name}.npz", allow_pickle=False) as data:
            k = 0
            while f"demo_{k}_positions" in data.files:
                points = data[f"demo_{k}_positions"][::10]
                axes.scatter(points[:, 0], points[:, 1], s=0.8, color="tab:red", linewidths=0)
                k += 1
            for method, style in ((second, dict(color="tab:orange", lw=0.8, ls="--")),
                                  (highlight, dict(color="tab:blue", lw=0.9))):  # fmt: skip
                if method is None or method not in data["methods"].tolist():
                    continue
                for j in range(k):
                    positions = data[f"{method}__{j}__positions"]
                    axes.plot(positions[:, 0], positions[:, 1], **style)
        axes.set_title(name, fontsize=7)
        axes.set_aspect("equal")
        axes.set_xticks([])
        axes.set_yticks([])
    label = f"{highlight} (blue)" + (f", {second} (orange dashed)" if second else "")
    figure.suptitle(f"LASA: demonstrations (red), {label}", fontsize=10)
    figure.tight_layout()
    _save(figure, path)


def render_sweep(path: Path, sats: Sequence[float], aois_mm: Sequence[float], table: np.ndarray, title: str,
                 marks: Mapping[tuple[int, int], str] | None = None) -> None:  # fmt: skip
    """Heat map of mean SEA, ``table`` shape (len(sats), len(aois_mm)); ``marks`` frames and names cells."""
    figure = _new_figure(1.1 * len(aois_mm) + 2.5, 0.7 * len(sats) + 1.8)
    axes = figure.add_subplot(1, 1, 1)
    image = axes.imshow(np.log10(table), cmap="viridis_r", aspect="auto", origin="lower")  # NaN stays blank
    low, high = image.get_clim()
    for i in range(len(sats)):
        for j in range(len(aois_mm)):
            value = table[i, j]
            light = not math.isnan(value) and (math.log10(value) - low) < 0.5 * (high - low)
            axes.text(j, i, "–" if math.isnan(value) else f"{value:.0f}", ha="center", va="center", fontsize=8,
                      color="black" if light else "white")  # fmt: skip
    from matplotlib.patches import Rectangle  # lazy: matplotlib loads only when a figure is drawn

    for (i, j), name in (marks or {}).items():
        axes.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="red", lw=2))
        axes.text(j, i - 0.32, name, ha="center", va="center", fontsize=6, color="red")
    axes.set_xticks(range(len(aois_mm)), [f"{a:g}" for a in aois_mm])
    axes.set_yticks(range(len(sats)), [f"{s:g}" for s in sats])
    axes.set_xlabel("aoi (mm)")
    axes.set_ylabel("sat")
    axes.set_title(title, fontsize=9)
    figure.colorbar(image, ax=axes, label="log10 mean SEA (mm²)")
    figure.tight_layout()
    _save(figure, path)


