"""Scene builder and the occupancy grid of a scenario."""

import os

import numpy as np
import pytest

from fml_drake.systems import scene as mut


def test_workspace_is_the_papers_150_cube():
    grid = mut.workspace_grid()
    assert grid.shape == (150, 150, 150)
    np.testing.assert_allclose(grid.upper, 1.5)


def test_occupancy_of_the_default_scene_excludes_the_robot_and_is_fast():
    import time

    grid = mut.workspace_grid()
    started = time.perf_counter()
    occupied = mut.obstacle_occupancy("default", grid)
    elapsed = time.perf_counter() - started
    assert elapsed < 3.0  # boxes take the exact analytic path (~0.1 s here)
    # table top: 0.95 x 0.90 m, 4 cm thick, top at z = 0.80, centred at (0.50, 1.00)
    top = occupied[:, :, 76:80]
    assert top[3:97, 55:145].all()
    # the UR3 base stands at (0.55, 1.05, 0.80): its cells above the table are free
    base = grid.cell_of([0.55, 1.05, 0.85])[0]
    assert not occupied[tuple(base)]
    # the 10 x 10 x 20 cm box at (0.30, 1.10) on the table
    assert occupied[tuple(grid.cell_of([0.30, 1.10, 0.90])[0])]
    assert occupied[25:35, 105:115, 80:100].all()
    assert not occupied[25:35, 105:115, 101:].any()


def test_late_obstacles_appear_only_when_asked():
    grid = mut.workspace_grid(0.02)
    taught = mut.obstacle_occupancy("box_added_later", grid, include_late=False)
    later = mut.obstacle_occupancy("box_added_later", grid, include_late=True)
    box_cell = tuple(grid.cell_of([0.26, 1.05, 0.90])[0])
    assert not taught[box_cell] and later[box_cell]
    assert np.all(later >= taught)


def test_parsing_never_downloads_even_with_networking_disabled(monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    diagram, scene = mut.build_scene("default")
    assert scene.plant.num_positions() == 6
    assert os.environ["DRAKE_ALLOW_NETWORK"] == "none"


def test_unknown_scenario_and_missing_robot_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="unknown scenario 'nowhere'"):
        mut.build_scene("nowhere")
    path = tmp_path / "table_only.dmd.yaml"
    path.write_text("""directives:
- add_model:
    name: table
    file: package://fml_drake_models/table.sdf
- add_weld:
    parent: world
    child: table::table_link
""")
    with pytest.raises(ValueError, match="no model instance named 'ur3'"):
        mut.build_scene(path)


def test_controller_plant_holds_only_the_arm_at_the_same_pose():
    plant, scene = mut.make_controller_plant("default")
    _, full = mut.build_scene("default")
    assert plant.num_model_instances() == 3  # world, default, ur3
    assert plant.num_positions() == 6
    np.testing.assert_allclose(scene.X_WB.GetAsMatrix4(), full.X_WB.GetAsMatrix4())
    np.testing.assert_allclose(scene.q_home, full.q_home)
    q = full.q_home + 0.3
    a, b = plant.CreateDefaultContext(), full.plant.CreateDefaultContext()
    plant.SetPositions(a, q)
    full.plant.SetPositions(b, q)
    np.testing.assert_allclose(scene.tool_frame.CalcPoseInWorld(a).GetAsMatrix4(),
                               full.tool_frame.CalcPoseInWorld(b).GetAsMatrix4(), atol=1e-14)


def test_loop_without_meshcat_still_writes_the_rest(tmp_path, monkeypatch):
    from fml_drake.systems.loop import run_loop

    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    summary = run_loop("default", out_dir=tmp_path, resolution=0.03, rrd=False)
    assert summary["executed"] and "html" not in summary["files"]
    assert "Meshcat has been disabled" in summary["html_skipped"]
