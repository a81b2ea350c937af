import numpy as np
import pytest

from fml_drake import FastMarchingLearner, Grid
from fml_drake.fm2 import apply_obstacles, fm2_velocity_map


def _wall():
    obstacles = np.zeros((40, 30), dtype=bool)
    obstacles[0, :] = True  # a wall along x = 0: distance to it is the row index
    return obstacles


def test_aoi_variant_rises_linearly_to_one_at_the_safety_distance():
    speed = fm2_velocity_map(_wall(), aoi=8)
    np.testing.assert_allclose(speed[:, 10], np.minimum(np.arange(40) / 8, 1.0))


def test_sat_variant_saturates_at_a_fraction_of_the_largest_distance():
    speed = fm2_velocity_map(_wall(), sat=0.25)
    # largest distance 39 cells: speed is 1 beyond 0.25 * 39 = 9.75 cells
    np.testing.assert_allclose(speed[:, 5], np.minimum(np.arange(40) / 9.75, 1.0))
    assert np.all(speed[_wall()] == 0)


def test_no_obstacle_means_full_speed_and_bad_parameters_are_named():
    assert np.all(fm2_velocity_map(np.zeros((5, 5), bool), aoi=3) == 1)
    with pytest.raises(ValueError, match="exactly one"):
        fm2_velocity_map(_wall())
    with pytest.raises(ValueError, match="sat must lie"):
        fm2_velocity_map(_wall(), sat=1.5)


def test_eq7_slows_only_within_the_obstacles_area_of_influence():
    learned = np.array([0.9, 0.9, 0.9, 0.9, 0.02])
    obstacle = np.array([0.0, 0.5, 0.99, 1.0, 0.5])  # FM² map: 1 beyond the area of influence
    # F_o,sat = 0.1 F_o replaces F where it is below sat (and below F)
    np.testing.assert_allclose(apply_obstacles(learned, obstacle, sat=0.1), [0.0, 0.05, 0.099, 0.9, 0.02])


def test_max_depth_scale_is_the_literal_linear_rescale():
    grid = Grid((0, 0), (1, 1), 0.01)
    wide = np.stack([np.linspace(0.1, 0.9, 50), np.full(50, 0.5)], axis=1)
    demos = [wide + [0, dy] for dy in np.linspace(-0.1, 0.1, 9)] + [np.array([[0.1, 0.9], [0.9, 0.9]])]
    literal = FastMarchingLearner(grid, sat=0.1, aoi=3, depth_scale="max").learn(demos)
    tube = FastMarchingLearner(grid, sat=0.1, aoi=3).learn(demos)
    lone_line = grid.cell_of([[0.5, 0.9]])[0]
    # the merged band is much deeper than the lone line, so the literal rescale slows the line
    assert literal.velocity_map[tuple(lone_line)] < 0.5
    assert tube.velocity_map[tuple(lone_line)] == pytest.approx(1.0)
    assert literal.velocity_map.max() == pytest.approx(1.0)
