"""The campaign's scene generator: seeded, replayable files, valid goals, obstacles where it says.

Generating a scene builds a whole-arm checker per draw (a few seconds each on a loaded 2-core
machine), so the tests that generate scenes are slow; the fast ones check the pieces on a scene
given by hand.
"""

import filecmp

import numpy as np
import pytest

from fml_drake.systems.campaign import scenes as mut
from fml_drake.systems.scenario.scene import obstacle_shapes
from fml_drake.systems.scenario.schema import load_scenario
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.station.kinematics import check_reach

SEED, COUNT = 3, 3


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scenes")
    return folder, mut.generate_scenes(COUNT, SEED, folder)


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


@pytest.mark.slow
def test_same_seed_same_files_byte_for_byte(written, tmp_path):
    folder, specs = written
    before = {path: (folder / path).read_bytes() for path in _files(folder)}
    mut.generate_scenes(COUNT, SEED, folder)  # written again over the first ones
    assert {path: (folder / path).read_bytes() for path in _files(folder)} == before
    # in another folder only the folder in the obstacles' file URLs differs
    other = tmp_path / "again"
    mut.generate_scenes(COUNT, SEED, other)
    assert _files(other) == _files(folder)
    for path in _files(folder):
        text = (other / path).read_text().replace(str(other.resolve()), str(folder.resolve()))
        assert text == (folder / path).read_text(), path
    assert all(filecmp.cmp(folder / p, other / p, shallow=False) for p in _files(folder) if p.suffix == ".sdf")


@pytest.mark.slow
def test_a_scene_depends_on_seed_and_index_alone(written):
    _, specs = written
    assert mut.make_scene(SEED, 2) == specs[2]  # made alone, without scenes 0 and 1
    assert mut.make_scene(SEED + 1, 2) != specs[2]


@pytest.mark.slow
def test_every_goal_is_reachable_and_collision_free_in_the_full_scene(written):
    folder, specs = written
    for spec in specs:
        workcell = make_workcell(folder / mut.scene_file_name(spec.index))
        reach = check_reach(workcell.controller, workcell.scene.q_home, np.asarray(spec.goal))
        checker = workcell.full_checker
        assert checker.CheckConfigCollisionFree(reach.q_goal), spec.index
        assert checker.CheckConfigCollisionFree(workcell.scene.q_home), spec.index
        assert workcell.grid.contains(np.asarray(spec.goal))[0]
        assert min(o.distance_to(spec.goal) for o in spec.obstacles) >= mut.GOAL_CLEARANCE


@pytest.mark.slow
def test_obstacles_are_where_the_scene_says_and_appear_when_it_says(written):
    folder, specs = written
    for spec in specs:
        assert 1 <= len(spec.obstacles) <= 3
        workcell = make_workcell(folder / mut.scene_file_name(spec.index))
        assert workcell.appearances == {o.name: o.appears_at for o in spec.obstacles}
        # every odd-numbered scene has one obstacle that appears mid-motion, the others none
        assert sum(o.appears_at > 0 for o in spec.obstacles) == spec.index % 2
        for obstacle in spec.obstacles:
            (shape,) = obstacle_shapes(workcell.diagram, workcell.scene, models=[obstacle.name])
            X = np.asarray(shape.X_WS)
            np.testing.assert_allclose(X[:3, 3], obstacle.centre, atol=1e-9)
            if obstacle.shape == "box":
                np.testing.assert_allclose(shape.size, obstacle.size, atol=1e-6)
            else:
                assert shape.radius == pytest.approx(obstacle.size[0], abs=1e-6)
                assert shape.length == pytest.approx(obstacle.size[2], abs=1e-6)
            cells = workcell.late_occupancy[obstacle.name]
            assert cells[tuple(workcell.grid.cell_of(np.asarray(obstacle.centre))[0])]


@pytest.mark.slow
def test_the_scenario_file_loads_and_names_its_replay(written):
    folder, specs = written
    path = folder / mut.scene_file_name(1)
    assert f"fml-drake loop --scenario {path.resolve()}" in path.read_text()
    scenario = load_scenario(path)
    np.testing.assert_array_equal(scenario.task.goal, specs[1].goal)
    assert len(scenario.task.demonstrations) == len(load_scenario("default").task.demonstrations)


def test_bad_seed_or_index_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="seed and the scene index must be >= 0"):
        mut.make_scene(-1, 0)
    with pytest.raises(ValueError, match="number of scenes must be >= 0"):
        mut.generate_scenes(-2, 0, "unused")


HAND_MADE = mut.SceneSpec(seed=0, index=5, base="default", goal=(0.3, 1.3, 0.95), goal_distance_from_ends=0.05,
                          obstacles=(mut.SceneObstacle("late_obstacle_0", "box", (0.1, 0.08, 0.06), (0.25, 1.15, 1.05)),
                                     mut.SceneObstacle("late_obstacle_1", "cylinder", (0.03, 0.03, 0.12),
                                                       (0.2, 1.2, 0.95), appears_at=1.25)))


def test_a_written_scene_is_the_same_bytes_each_time_and_loads_as_it_says(tmp_path):
    first = mut.write_scene(HAND_MADE, tmp_path).read_bytes()
    assert mut.write_scene(HAND_MADE, tmp_path).read_bytes() == first
    scenario = load_scenario(tmp_path / "scene_0005.scenario.yaml")
    np.testing.assert_array_equal(scenario.task.goal, HAND_MADE.goal)
    assert {o.model: o.appears_at for o in scenario.task.late_obstacles} == {"late_obstacle_0": 0.0,
                                                                             "late_obstacle_1": 1.25}
    welds = {d.add_weld.child: np.asarray(d.add_weld.X_PC.translation) for d in scenario.directives
             if d.add_weld is not None}
    np.testing.assert_array_equal(welds["late_obstacle_1::body"], (0.2, 1.2, 0.95))
    assert HAND_MADE.has_mid_motion_obstacle


def test_an_obstacle_measures_its_distance_to_a_point():
    box = HAND_MADE.obstacles[0]
    assert box.distance_to(box.centre) == 0.0
    assert box.distance_to((0.25 + 0.05 + 0.02, 1.15, 1.05)) == pytest.approx(0.02)
    cylinder = HAND_MADE.obstacles[1]
    np.testing.assert_allclose(cylinder.half_extent, (0.03, 0.03, 0.06))
    assert "<cylinder><radius>0.030000</radius><length>0.120000</length></cylinder>" in cylinder.sdf()
