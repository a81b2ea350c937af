"""Direction-aware FML through the learner (anisotropy > 1)."""

import numpy as np
import pytest

from fml_drake import FastMarchingLearner, Grid
from _path_checks import assert_segments_clear

GRID = Grid((0.0, 0.0), (1.0, 0.6), 0.01)


def _half_circle(n=200):
    """Half a circle of radius 0.35 m from (0.15, 0.1) over the top to (0.85, 0.1)."""
    angle = np.linspace(np.pi, 0.0, n)
    return np.stack([0.5 + 0.35 * np.cos(angle), 0.1 + 0.35 * np.sin(angle)], axis=1)


def _mean_distance(path, demo):
    return np.linalg.norm(path[:, None] - demo[None], axis=2).min(axis=1).mean()


def test_direction_aware_paths_keep_the_demonstrations_corners():
    # an L-shaped demonstration: the isotropic path cuts the corner like a taut string
    corner = np.array([0.6, 0.5])
    demo = np.vstack([np.linspace([0.1, 0.5], corner, 100), np.linspace(corner, [0.6, 0.05], 90)[1:]])
    kwargs = dict(sat=0.1, aoi=10, auto_learning=False)
    isotropic = FastMarchingLearner(GRID, **kwargs).learn([demo]).plan(demo[0])
    directional = FastMarchingLearner(GRID, anisotropy=10, **kwargs).learn([demo]).plan(demo[0])
    np.testing.assert_array_equal(directional.path[-1], demo[-1])
    # measured: isotropic passes 47 mm from the corner, 8.1 mm from the demonstration on
    # average; direction-aware 12 mm and 2.0 mm
    cut = np.linalg.norm(isotropic.path - corner, axis=1).min()
    kept = np.linalg.norm(directional.path - corner, axis=1).min()
    assert kept < 0.5 * cut
    assert _mean_distance(directional.path, demo) < 0.5 * _mean_distance(isotropic.path, demo)
    assert directional.length > isotropic.length


def test_direction_aware_auto_learning_avoids_obstacles_and_is_deterministic():
    demo = _half_circle()
    obstacles = np.zeros(GRID.shape, dtype=bool)
    obstacles[70:76, 5:25] = True
    start = [0.65, 0.1]  # the obstacle lies between it and the goal (the straight line crosses it)
    paths = []
    for _ in range(2):
        dut = FastMarchingLearner(GRID, sat=0.1, aoi=2, anisotropy=8, obstacles=obstacles).learn([demo])
        first = dut.auto_learn(dut.plan(start))
        assert first.auto_learned and first.kappa < 0.6
        assert_segments_clear(first.path, GRID, obstacles)
        again = dut.auto_learn(dut.plan(start))
        assert again.kappa >= 0.6 and not again.auto_learned
        paths.append(first.path)
    np.testing.assert_array_equal(paths[0], paths[1])


def test_direction_aware_learner_saves_and_loads(tmp_path):
    demo = _half_circle()
    dut = FastMarchingLearner(GRID, sat=0.1, aoi=2, anisotropy=6, tangent_neighbours=4).learn([demo])
    dut.save(tmp_path / "e.npz")
    loaded = FastMarchingLearner.load(tmp_path / "e.npz")
    assert (loaded.config.anisotropy, loaded.config.tangent_neighbours) == (6.0, 4)
    np.testing.assert_array_equal(loaded.metric, dut.metric)
    assert loaded.metric.shape == GRID.shape + (2, 2)
    assert FastMarchingLearner(GRID).metric is None
    np.testing.assert_array_equal(loaded.plan([0.3, 0.3]).path,
                                  dut.plan([0.3, 0.3]).path)


def test_anisotropy_below_one_is_refused():
    with pytest.raises(ValueError, match="anisotropy must be a number >= 1"):
        FastMarchingLearner(GRID, anisotropy=0.5)
