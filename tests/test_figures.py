"""The experiment figure: a legend entry for every mark, a colour bar for every map, units on every axis."""

import numpy as np
import pytest

from fml_drake.grid import Grid


def _figure(monkeypatch, tmp_path, late: bool):
    import matplotlib.pyplot as plt

    from fml_drake.systems.playback.figures import FigureData, experiment_figure

    grid = Grid((0.0, 0.0, 0.0), (1.5, 1.5, 1.5), 0.03)
    obstacles = np.zeros(grid.shape, dtype=bool)
    obstacles[:, :, :26] = True  # the table, up to z = 0.78 m
    obstacles[10:14, 34:38, 26:33] = True  # a box on it
    added = np.zeros(grid.shape, dtype=bool)
    if late:
        added[8:11, 36:40, 26:36] = True
    t = np.linspace(0.0, 1.0, 40)[:, None]
    demos = [(1 - t) * [0.30, 1.30, 1.10] + t * [0.45, 0.90, 0.92] + [0.0, 0.0, 0.01 * i] for i in range(3)]
    speed = np.random.default_rng(0).random(grid.shape)
    kept = {}
    monkeypatch.setattr(plt, "close", lambda figure: kept.setdefault("figure", figure))
    experiment_figure(tmp_path / "figure.png", FigureData(
        title="t", grid=grid, demonstrations_W=demos, path_W=demos[0] + 0.02, start_W=demos[0][0] + 0.02,
        goal_W=demos[0][-1] + 0.02, velocity_map=speed, obstacles=obstacles | added,
        late_obstacles=added if late else None, velocity_map_before=speed if late else None))
    assert (tmp_path / "figure.png").stat().st_size > 10_000
    return kept["figure"]


@pytest.mark.parametrize("late", [False, True])
def test_every_mark_has_a_legend_entry_every_map_a_colour_bar_every_axis_a_unit(monkeypatch, tmp_path, late):
    figure = _figure(monkeypatch, tmp_path, late)
    panels = [a for a in figure.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in figure.axes if a.get_label() == "<colorbar>"]
    assert len(panels) == 3 and len(bars) == 2
    assert all("F (speed, 0-1)" in bar.get_ylabel() for bar in bars)
    first = [t.get_text() for t in panels[0].get_legend().get_texts()]
    for label in ("demonstrations", "planned path", "start P0", "goal Pf", "table top (surface cells)",
                  "obstacles on the table (surface cells)"):
        assert label in first
    assert ("box added after teaching (surface cells)" in first) == late
    second = [t.get_text() for t in panels[1].get_legend().get_texts()]
    assert "cells with F >= 0.8 (colour: F)" in second and "planned path" in second
    third = [t.get_text() for t in panels[2].get_legend().get_texts()]
    assert ("cells with F >= 0.8 (colour: F)" in third) == late and ("planned path (projected)" in third) != late
    for axes in panels:
        labels = [axes.get_xlabel(), axes.get_ylabel()] + ([axes.get_zlabel()] if hasattr(axes, "get_zlabel") else [])
        assert all(label.endswith("(cm)") for label in labels), labels
