"""Plants from model directives, and the workcell a scenario builds once."""

import os

import numpy as np
import pytest

from fml_drake.systems.scenario import scene as mut
from fml_drake.systems.scenario.schema import load_scenario
from fml_drake.systems.station.diagram import make_workcell


def test_workspace_is_the_papers_150_cube():
    grid = mut.workspace_grid()
    assert grid.shape == (150, 150, 150)
    np.testing.assert_allclose(grid.upper, 1.5)


def test_occupancy_of_the_default_scene_excludes_the_robot():
    workcell = make_workcell("default")
    occupied = workcell.taught_occupancy
    grid = workcell.grid
    # table top: 0.95 x 0.90 m, 4 cm thick, top at z = 0.80, centred at (0.50, 1.00)
    assert occupied[:, :, 76:80][3:97, 55:145].all()
    # the UR3 base stands at (0.55, 1.05, 0.80): its cells above the table are free
    assert not occupied[tuple(grid.cell_of([0.55, 1.05, 0.85])[0])]
    # the 10 x 10 x 20 cm box at (0.30, 1.10) on the table
    assert occupied[25:35, 105:115, 80:100].all()
    assert not occupied[25:35, 105:115, 101:].any()
    assert workcell.late_occupancy == {}
    np.testing.assert_array_equal(workcell.all_obstacles, occupied)


def test_late_obstacles_are_absent_while_taught_and_present_from_their_time():
    workcell = make_workcell("box_added_later", resolution=0.02)
    box_cell = tuple(workcell.grid.cell_of([0.26, 1.05, 0.90])[0])
    assert not workcell.taught_occupancy[box_cell] and workcell.late_occupancy["late_box"][box_cell]
    assert workcell.appearances == {"late_box": 0.0}
    assert [stage.late_models for stage in workcell.stages] == [("late_box",)]
    assert workcell.taught.late_models == ()
    # the taught scene's checker does not see the box, the motion's does
    q = workcell.scene.q_home
    assert workcell.taught.checker.CheckConfigCollisionFree(q) and workcell.full_checker.CheckConfigCollisionFree(q)
    names = [d.add_model.name for d in mut.scene_directives(workcell.scenario, ()).directives if d.add_model]
    assert "late_box" not in names and "ur3" in names


def test_a_late_obstacle_with_an_appearance_time_adds_a_stage():
    workcell = make_workcell("box_appears_mid_motion", resolution=0.03)
    assert [(stage.start, stage.late_models) for stage in workcell.stages] == [(0.0, ()), (1.0, ("late_post",))]
    assert workcell.stage_at(0.99).late_models == () and workcell.stage_at(1.0).late_models == ("late_post",)
    # the stages are the ground truth; the station is told of the post only when it is announced
    assert workcell.perceives and workcell.obstacle_schedule() == ()
    [placement] = workcell.placements
    assert (placement.model, placement.appears_at, placement.body) == ("late_post", 1.0, "box_link")
    np.testing.assert_allclose(placement.X_WB.translation(), [0.215, 1.15, 0.80], atol=1e-12)
    announced = make_workcell(_announced("box_appears_mid_motion"), resolution=0.03)
    (schedule,) = announced.obstacle_schedule()
    assert schedule[:2] == (1.0, "late_post") and schedule[2].any()


def _announced(name):
    import dataclasses

    from fml_drake.systems.scenario.schema import PerceptionConfig

    return dataclasses.replace(load_scenario(name), perception=PerceptionConfig(late_obstacles="announced"))


def test_parsing_never_downloads_even_with_networking_disabled(monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    _, scene = mut.build_scene(mut.scene_directives(load_scenario("default")))
    assert scene.plant.num_positions() == 6
    assert os.environ["DRAKE_ALLOW_NETWORK"] == "none"


def test_a_scene_without_the_robot_is_named(tmp_path):
    from pydrake.multibody.parsing import AddModel, ModelDirective, ModelDirectives

    table_only = ModelDirectives(directives=[
        ModelDirective(add_model=AddModel(name="table", file="package://fml_drake_models/table.sdf"))])
    with pytest.raises(ValueError, match="no model instance named 'ur3'"):
        mut.build_scene(table_only)


def test_controller_plant_holds_only_the_arm_at_the_same_pose():
    _, full = mut.build_scene(mut.scene_directives(load_scenario("segregated_data")))
    plant, scene = mut.make_controller_plant(full)
    assert plant.num_model_instances() == 3  # world, default, ur3
    assert plant.num_positions() == 6
    np.testing.assert_allclose(scene.X_WB.GetAsMatrix4(), full.X_WB.GetAsMatrix4())
    np.testing.assert_allclose(scene.q_home, full.q_home)
    q = full.q_home + 0.3
    np.testing.assert_allclose(scene.X_WE(q).GetAsMatrix4(), full.X_WE(q).GetAsMatrix4(), atol=1e-14)
    np.testing.assert_allclose(scene.tool_positions([q])[0], full.X_WE(q).translation(), atol=1e-14)
