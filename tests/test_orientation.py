"""Tool orientation along planned paths, from the orientations of the experience near them."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from fml_drake import FastMarchingLearner, Grid
from fml_drake import orientation as mut

GRID = Grid((0.0, 0.0, 0.0), (0.6, 0.4, 0.4), 0.01)
T = np.linspace(0.0, 1.0, 200)[:, None]
# a hop over x = 0.3 at y = 0.2
DEMO = (1 - T) * np.array([0.05, 0.2, 0.15]) + T * np.array([0.55, 0.2, 0.15]) + [0, 0, 0.12] * np.sin(np.pi * T)
# ... turning 75 degrees about y between 30 % and 50 % of the way, and back between 70 % and 90 %
TILT = np.radians(75) * np.interp(T[:, 0], [0, 0.3, 0.5, 0.7, 0.9, 1], [0, 0, 1, 1, 0, 0])
DOWN = Rotation.from_euler("x", 180, degrees=True)  # a tool pointing down
TURNING = (DOWN * Rotation.from_rotvec(TILT[:, None] * [0.0, 1.0, 0.0])).as_quat(scalar_first=True)
STARTS = [(0.06, 0.21, 0.16), (0.08, 0.25, 0.2), (0.2, 0.1, 0.3)]  # on, beside, and far from the demonstration


def _learner(orientations, demos=(DEMO,), **options):
    return FastMarchingLearner(GRID, sat=0.25, aoi=3, auto_learning=False, **options).learn(
        list(demos), orientations=orientations)


def _nearest_demonstration_error(path, quaternions, demo=DEMO, demo_quaternions=TURNING):
    """Degrees between each path point's orientation and the nearest demonstration sample's."""
    _, nearest = cKDTree(demo).query(path)
    return np.degrees(mut.angles_between(quaternions, demo_quaternions[nearest]))


@pytest.mark.parametrize("start", STARTS)
def test_a_constant_orientation_stays_constant_along_any_path(start):
    held = Rotation.from_euler("xyz", [170, 20, 80], degrees=True).as_quat(scalar_first=True)
    dut = _learner([np.tile(held, (len(DEMO), 1))])
    path = dut.plan(start).path
    along = dut.orientations_along(path)
    assert along.shape == (len(path), 4)
    # the weighted mean of equal rotations is that rotation, up to rounding
    assert np.degrees(mut.angles_between(along, held)).max() < 1e-6


def test_quaternion_sign_flips_in_the_input_do_not_change_the_result():
    flipped = TURNING * np.where(np.arange(len(TURNING)) % 3 == 0, -1.0, 1.0)[:, None]
    reference, dut = _learner([TURNING]), _learner([flipped])
    start_orientation = -TURNING[0]
    for start in STARTS:
        path = reference.plan(start).path
        expected = reference.orientations_along(path, start=TURNING[0])
        np.testing.assert_array_equal(dut.orientations_along(path, start=start_orientation), expected)
    # the output is a continuous quaternion sequence, its first with w >= 0
    assert expected[0, 0] >= 0 and np.all(np.sum(expected[1:] * expected[:-1], axis=1) > 0)


def test_a_path_along_the_demonstration_turns_as_it_did():
    dut = _learner([TURNING])
    path = dut.plan(STARTS[0]).path
    error = _nearest_demonstration_error(path, dut.orientations_along(path))
    # the smoothing (1 cell) rounds the corners of a turn of 15 degrees per cm
    assert error.mean() < 1.5 and error.max() < 5.0
    tilt = np.degrees(mut.angles_between(dut.orientations_along(path), DOWN.as_quat(scalar_first=True)))
    assert tilt.max() == pytest.approx(75.0, abs=1.0)


def test_outside_all_experience_the_orientation_is_slerped_between_start_and_goal():
    dut = _learner([TURNING])
    path = np.stack([np.linspace(0.1, 0.5, 41), np.full(41, 0.35), np.full(41, 0.35)], axis=1)  # 15 cm from DEMO
    start = Rotation.from_euler("z", 0, degrees=True).as_quat(scalar_first=True)
    goal = Rotation.from_euler("z", 90, degrees=True).as_quat(scalar_first=True)
    along = dut.orientations_along(path, start=start, goal=goal, smoothing_cells=0, blend_cells=0)
    # a uniform slerp by arc length on a uniformly sampled path: the angle from start grows linearly
    np.testing.assert_allclose(np.degrees(mut.angles_between(along, start)), np.linspace(0, 90, 41), atol=1e-9)
    # smoothed and blended (the defaults) it still turns steadily from the one to the other, about z only
    turned = Rotation.from_quat(dut.orientations_along(path, start=start, goal=goal), scalar_first=True)
    angles = turned.as_euler("xyz", degrees=True)
    assert np.all(np.diff(angles[:, 2]) > 0) and np.abs(angles[:, :2]).max() < 1e-9


def test_a_gap_in_the_experience_is_bridged_by_slerp_between_its_edges():
    arc = np.arange(7.0)
    quaternions = Rotation.from_euler("z", np.array([[0, 0, 99, 99, 99, 60, 60]]).T, degrees=True).as_quat(scalar_first=True)
    inside = np.array([True, True, False, False, False, True, True])
    filled = mut.fill_outside_experience(arc, quaternions, inside)
    angles = Rotation.from_quat(filled, scalar_first=True).as_euler("xyz", degrees=True)[:, 2]
    np.testing.assert_allclose(angles, [0, 0, 15, 30, 45, 60, 60], atol=1e-9)


def test_the_ends_take_the_start_and_goal_orientations_exactly():
    dut = _learner([TURNING])
    path = dut.plan(STARTS[1]).path
    start = Rotation.from_euler("xyz", [180, 10, 0], degrees=True).as_quat(scalar_first=True)
    goal = Rotation.from_euler("xyz", [160, 0, 30], degrees=True).as_quat(scalar_first=True)
    along = dut.orientations_along(path, start=start, goal=goal)
    assert np.degrees(mut.angles_between(along[0], start))[0] < 1e-9
    assert np.degrees(mut.angles_between(along[-1], goal))[0] < 1e-9
    # without a goal, the demonstrations' mean final orientation
    np.testing.assert_allclose(np.degrees(mut.angles_between(dut.orientations_along(path)[-1], TURNING[-1])), 0,
                               atol=1e-6)


def test_the_blend_turns_smoothly_and_only_near_the_ends():
    arc = np.linspace(0.0, 1.0, 101)
    held = np.tile([1.0, 0.0, 0.0, 0.0], (101, 1))
    goal = Rotation.from_euler("y", 40, degrees=True).as_quat(scalar_first=True)
    blended = mut.blend_ends(arc, held, blend=0.2, goal=goal)
    angle = np.degrees(mut.angles_between(blended, held))
    assert np.all(angle[arc <= 0.8 + 1e-12] < 1e-9) and angle[-1] == pytest.approx(40)
    assert np.all(np.diff(angle) >= -1e-12)  # monotone
    # a smooth ramp: the last step is small, not a jump
    assert angle[-1] - angle[-2] < 0.01 * 40


def test_smoothing_averages_a_jump_over_its_window():
    arc = np.linspace(0.0, 1.0, 201)
    angles = np.where(arc < 0.5, 0.0, 30.0)
    quaternions = Rotation.from_euler("z", angles[:, None], degrees=True).as_quat(scalar_first=True)
    smooth = Rotation.from_quat(mut.smooth_along(arc, quaternions, 0.05), scalar_first=True).as_euler("xyz", True)[:, 2]
    assert smooth[0] == pytest.approx(0, abs=1e-9) and smooth[-1] == pytest.approx(30, abs=1e-9)
    assert smooth[100] == pytest.approx(15, abs=1.0)  # the middle of the jump: half-way
    assert np.all(np.diff(smooth) >= -1e-9)


def test_an_auto_learned_path_stores_the_orientations_it_was_given():
    dut = FastMarchingLearner(GRID, sat=0.25, aoi=3, kappa_threshold=0.99).learn([DEMO], orientations=[TURNING])
    result = dut.auto_learn(dut.plan(STARTS[2]))
    assert result.auto_learned and dut.experience.auto_learned == [False, True]
    stored = dut.experience.orientations[1]
    assert stored.shape == (len(result.path), 4)
    # the orientations the experience gave the path before it joined it (normalised once more when stored)
    before = _learner([TURNING], kappa_threshold=0.99)
    np.testing.assert_allclose(stored, before.orientations_along(result.path), rtol=0, atol=1e-15)


def test_a_learner_without_orientations_is_as_before():
    dut = FastMarchingLearner(GRID, sat=0.25, aoi=3, kappa_threshold=0.99).learn([DEMO])
    assert not dut.carries_orientations and dut.experience.orientations == [None]
    dut.auto_learn(dut.plan(STARTS[2]))
    assert dut.experience.orientations == [None, None]
    with pytest.raises(ValueError, match="no learned path carries orientations"):
        dut.orientations_along(DEMO)


def test_orientations_survive_save_and_load_in_format_version_3(tmp_path):
    dut = FastMarchingLearner(GRID, sat=0.25, aoi=3, kappa_threshold=0.99).learn([DEMO, DEMO + [0, 0.05, 0]],
                                                                                   orientations=[TURNING, None])
    dut.auto_learn(dut.plan(STARTS[2]))
    file = tmp_path / "experience.npz"
    dut.save(file)
    assert int(np.load(file)["version"]) == 3
    loaded = FastMarchingLearner.load(file)
    assert loaded.experience.orientations[1] is None
    for a, b in ((0, 0), (2, 2)):
        np.testing.assert_array_equal(loaded.experience.orientations[a], dut.experience.orientations[b])
    path = dut.plan(STARTS[1]).path
    np.testing.assert_array_equal(loaded.orientations_along(path), dut.orientations_along(path))
    # without orientations a file is still version 2, without orientation entries
    FastMarchingLearner(GRID, sat=0.25, aoi=3).learn([DEMO]).save(file)
    with np.load(file) as archive:
        assert int(archive["version"]) == 2 and not [n for n in archive.files if n.startswith("orientations")]


@pytest.mark.parametrize("orientations, match", [
    ([TURNING[:-1]], "orientations 0 has 199 quaternions for 200 points"),
    ([TURNING[:, :3]], r"shape \(n >= 1, 4\)"),
    ([np.zeros((200, 4))], "non-finite or zero quaternions"),
    ([TURNING, TURNING], "2 entries for 1 paths"),
])
def test_malformed_orientations_are_refused_and_change_nothing(orientations, match):
    dut = _learner([TURNING])
    before = [q.copy() for q in dut.experience.orientations]
    with pytest.raises(ValueError, match=match):
        dut.learn([DEMO], orientations=orientations)
    with pytest.raises(ValueError):
        dut.add_path(DEMO + [0, 0.05, 0], orientations=orientations[0] if len(orientations) == 1 else TURNING[:5])
    assert len(dut.experience) == 1
    np.testing.assert_array_equal(dut.experience.orientations[0], before[0])
