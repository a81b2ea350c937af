"""The check's world of perceived cells: voxels merged into boxes in a Drake collision checker."""

import dataclasses

import numpy as np
import pytest

from fml_drake.grid import Grid
from fml_drake.systems.check import perceived as mut
from fml_drake.systems.perception.occupancy import PerceivedMap


def _cover(boxes, shape):
    cover = np.zeros(shape, dtype=int)
    for lower, upper in boxes:
        cover[lower[0]:upper[0], lower[1]:upper[1], lower[2]:upper[2]] += 1
    return cover


@pytest.mark.parametrize("fill", [0.0, 0.01, 0.1, 0.5])
def test_voxel_boxes_cover_exactly_the_cells_once(fill):
    grid = Grid([0, 0, 0], [0.2, 0.3, 0.25], 0.01)
    mask = np.random.default_rng(7).random(grid.shape) < fill
    mask[3:9, 4:20, 2:18] = True
    boxes = mut.voxel_boxes(mask, grid)
    np.testing.assert_array_equal(_cover(boxes, grid.shape), mask.astype(int))
    # flat indices give the same boxes as the mask
    flat = mut.voxel_boxes(np.flatnonzero(mask.reshape(-1)), grid)
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(boxes, flat))


def test_a_solid_block_is_one_box_and_nothing_is_no_box():
    grid = Grid([0, 0, 0], [0.3, 0.3, 0.3], 0.01)
    mask = np.zeros(grid.shape, dtype=bool)
    assert mut.voxel_boxes(mask, grid) == []
    mask[2:12, 3:11, 0:30] = True
    [(lower, upper)] = mut.voxel_boxes(mask, grid)
    assert lower.tolist() == [2, 3, 0] and upper.tolist() == [12, 11, 30]
    with pytest.raises(ValueError, match="3-D grid"):
        mut.voxel_boxes(np.zeros((4, 4), dtype=bool), Grid([0, 0], [0.04, 0.04], 0.01))


def test_the_map_remembers_what_it_saw_and_when():
    shape = (4, 4, 4)
    first = np.zeros(shape, dtype=bool)
    first[1, 1, 1] = True
    second = np.zeros(shape, dtype=bool)
    second[2, 2, 2] = True  # the first cell hidden now, a new one seen
    a = PerceivedMap(mask=first, time=0.0, seen=np.zeros(shape, dtype=bool)).followed_by(
        PerceivedMap(mask=first, time=0.0))
    b = a.followed_by(PerceivedMap(mask=second, time=0.5))
    c = b.followed_by(PerceivedMap(mask=second, time=1.0))
    assert (a.version, b.version, c.version) == (1, 2, 2)
    assert b.seen[1, 1, 1] and b.seen[2, 2, 2] and not b.mask[1, 1, 1]
    assert len(c.changes) == 2 and all(np.array_equal(x[1], y[1]) for x, y in zip(b.changes, c.changes))
    assert b.seen_at(0.25).tolist() == [np.ravel_multi_index((1, 1, 1), shape)]


@pytest.fixture(scope="module")
def world():
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives, workspace_grid

    scenario = load_scenario("box_appears_mid_motion")
    checker, scene = make_collision_checker(scene_directives(scenario, ()), robot=scenario.robot)
    return mut.PerceivedWorld(checker, workspace_grid()), scene


def test_the_checker_holds_the_perceived_cells_of_the_map_it_is_asked_for(world):
    """A block of cells where the forearm is at home makes home collide; the checker asked for
    a map without it (or none) is free again: it answers for the map it is given."""
    world, scene = world
    grid = world.grid
    q = scene.q_home
    assert world.checker_for(None).CheckConfigCollisionFree(q)
    # a 6 cm cube of cells round the elbow at home
    context = scene.plant.CreateDefaultContext()
    scene.plant.SetPositions(context, scene.robot, q)
    elbow = scene.plant.EvalBodyPoseInWorld(context, scene.plant.GetBodyByName("forearm_link")).translation()
    mask = np.zeros(grid.shape, dtype=bool)
    i, j, k = grid.cell_of(elbow)[0]
    mask[i - 3:i + 3, j - 3:j + 3, k - 3:k + 3] = True
    seen = PerceivedMap(mask=mask, time=0.5, seen=np.zeros(grid.shape, dtype=bool)).followed_by(
        PerceivedMap(mask=mask, time=0.5))
    checker = world.checker_for(seen)
    assert world.boxes == 1 and not checker.CheckConfigCollisionFree(q)
    assert world.checker_for(seen) is checker and world.boxes == 1  # the same map: nothing added again
    assert world.checker_for(None).CheckConfigCollisionFree(q) and world.boxes == 0
    other = dataclasses.replace(seen, changes=((0.7, seen.changes[0][1]),))
    assert not world.checker_for(other).CheckConfigCollisionFree(q) and world.boxes == 1


def _scenario_file(tmp_path, text_from, edit):
    from fml_drake.models import scenario_path

    text = edit(scenario_path(text_from).read_text())
    path = tmp_path / f"{text_from}_edited.scenario.yaml"
    path.write_text(text)
    return path


def test_late_obstacles_to_perceive_need_cameras(tmp_path):
    from fml_drake.systems.scenario.schema import load_scenario

    def no_cameras(text):
        return text[:text.index("\ncameras:")] + text[text.index("\n# How the station learns"):]

    path = _scenario_file(tmp_path, "box_appears_mid_motion", no_cameras)
    with pytest.raises(ValueError, match=r"edited.scenario.yaml: the late obstacles \['late_post'\] are to be perceived"):
        load_scenario(path)
    announced = _scenario_file(tmp_path, "box_appears_mid_motion",
                               lambda text: no_cameras(text).replace("late_obstacles: perceived", "late_obstacles: announced"))
    assert not load_scenario(announced).perception.perceives


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("late_obstacles: perceived", "late_obstacles: seen"), "perception.late_obstacles must be one of"),
    (lambda t: t.replace("dilation: 0.01", "dilation: -0.01"), "perception.dilation must be a finite number >= 0"),
    (lambda t: t.replace("support_height: 0.80", "support_height: .nan"), "perception.support_height must be a finite"),
    (lambda t: t.replace("dilation: 0.01", "dilation: 0.01\n  announced_dilation: -0.04"),
     "perception.announced_dilation must be a finite number >= 0"),
])
def test_a_bad_perception_block_is_refused_naming_the_field(tmp_path, edit, message):
    from fml_drake.systems.scenario.schema import load_scenario

    with pytest.raises(ValueError, match=message):
        load_scenario(_scenario_file(tmp_path, "default", edit))
