"""The playback's drawing helpers: tubes round paths, a camera framed on the scene, the legend, the colours."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fml_drake import style
from fml_drake.systems.playback import replay as mut
from fml_drake.systems.playback.replay import frame_view, legend_html, tube_mesh


def _project(points, eye, target):
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    relative = points - eye
    depth = relative @ forward
    return relative @ right / depth, relative @ up / depth, depth


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(0, 10_000), st.floats(5.0, 80.0), st.floats(-180.0, 180.0))
def test_the_framed_camera_holds_every_point_and_fills_the_frame(seed, elevation, azimuth):
    points = np.random.default_rng(seed).normal(size=(50, 3)) * [0.4, 0.3, 0.2] + [0.5, 1.0, 1.0]
    direction = style.view_direction(elevation, azimuth)
    eye, target = frame_view(points, direction, fov_deg=40.0, aspect=1.4, fill=0.9)
    np.testing.assert_allclose((eye - target) / np.linalg.norm(eye - target), direction, atol=1e-9)
    x, y, depth = _project(points, eye, target)
    half = np.tan(np.radians(20.0)) * 0.9
    assert np.all(depth > 0)
    assert np.max(np.abs(y)) <= half * (1 + 1e-6) and np.max(np.abs(x)) <= 1.4 * half * (1 + 1e-6)
    # and it is not framed loosely: the points reach the frame's edge on one axis
    assert max(np.max(np.abs(y)) / half, np.max(np.abs(x)) / (1.4 * half)) > 0.9


def test_a_tube_lies_at_its_radius_round_the_path_and_skips_repeated_points():
    t = np.linspace(0.0, 1.0, 50)
    path = np.stack([t, np.sin(3 * t), 0.2 * t], axis=1)
    path = np.repeat(path, 2, axis=0)  # every point twice
    vertices, faces = tube_mesh(path, 0.01, sides=6)
    assert vertices.shape == (3, 50 * 6) and vertices.flags.f_contiguous and faces.dtype == np.int32
    assert faces.shape == (3, 2 * 49 * 6) and faces.min() == 0 and faces.max() == 50 * 6 - 1
    from scipy.spatial import cKDTree

    dense = np.stack([np.interp(np.linspace(0, 1, 5000), t, c) for c in path[::2].T], axis=1)
    distance, _ = cKDTree(dense).query(vertices.T)
    np.testing.assert_allclose(distance, 0.01, rtol=0.05)
    assert tube_mesh(np.ones((5, 3)), 0.01) is None


def test_the_legend_names_each_mark_in_its_colour():
    page = legend_html("a <title>", [("planned", "line"), ("goal", "dot")])
    assert "a &lt;title&gt;" in page
    assert style.hex_colour("planned") in page and style.LABELS["planned"] in page
    assert style.hex_colour("goal") in page and style.hex_colour("start") not in page


def test_the_colours_of_the_marks_are_distinct_and_clear_of_the_scene():
    import colorsys

    hues = {k: 360 * colorsys.rgb_to_hsv(*style.rgb01(k))[0] for k in style.COLOURS}
    arm, table = 205.0, (20.0, 36.0)
    for key, hue in hues.items():
        assert abs((hue - arm + 180) % 360 - 180) >= 15, key
        assert not table[0] - 5 <= hue <= table[1] + 5, key
    names = sorted(hues)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert abs((hues[a] - hues[b] + 180) % 360 - 180) >= 9, (a, b)


# the palette docs/playback.md documents (matplotlib's tab10 for the paths and the perceived cells, gold and
# magenta for the ends)
DOCUMENTED_HEX = {"demonstrations": "#9467bd", "planned": "#2ca02c", "executed": "#17becf", "rejected": "#d62728",
                  "stopped": "#bcbd22", "start": "#ffc800", "goal": "#ff00ff", "perceived": "#e377c2"}


@pytest.mark.parametrize("name", sorted(DOCUMENTED_HEX))
def test_hex_and_float_colours_are_the_documented_palette(name):
    import pathlib

    from matplotlib.colors import to_hex

    assert style.hex_colour(name) == DOCUMENTED_HEX[name]
    # the floats, converted by matplotlib (not by the module's own arithmetic), give the same colour
    assert to_hex(style.rgb01(name)) == DOCUMENTED_HEX[name]
    assert all(0.0 <= c <= 1.0 for c in style.rgb01(name))
    docs = (pathlib.Path(__file__).parents[1] / "docs" / "playback.md").read_text()
    assert f"`{DOCUMENTED_HEX[name]}`" in docs


def test_every_mark_has_a_documented_colour():
    assert set(style.COLOURS) == set(DOCUMENTED_HEX) == set(style.LABELS)


def test_the_view_leaves_out_eyes_from_which_the_arm_hides_a_marker():
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.3, 0.3, size=(40, 3))
    start, goal = np.array([0.25, 0.0, 0.1]), np.array([-0.2, 0.1, 0.0])
    eye, _ = mut.best_view(points, markers=[start, goal])
    # an arm link put across the line of sight from that eye to the start
    across = start + 0.4 * (eye - start)
    side = np.cross(eye - start, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    chain = np.array([across - 0.2 * side, across + 0.2 * side])
    assert mut._sight_blocked(eye, start, chain)
    blocked_eye, _ = mut.best_view(points, markers=[start, goal], chain=chain)
    assert not mut._sight_blocked(blocked_eye, start, chain)
    assert not mut._sight_blocked(blocked_eye, goal, chain)
    assert not np.allclose(blocked_eye, eye)
    # the last part of a line of sight may be left out (a tool touching a marker)
    touching = np.array([goal + [0.0, 0.0, 0.3], goal + [0.0, 0.0, 0.01]])
    assert mut._sight_blocked(eye, goal, touching) and not mut._sight_blocked(eye, goal, touching, keep_clear=0.2)
