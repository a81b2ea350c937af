"""The scenario's cameras: Drake CameraConfig blocks in the file, RgbdSensors in the station that
render the cell headless (VTK on EGL), a camera the station could not make refused at load."""

import os

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
pytest.importorskip("pydrake")

from fml_drake import FastMarchingLearner  # noqa: E402
from fml_drake.models import scenario_names, scenario_path  # noqa: E402
from fml_drake.systems.perception.cameras import default_camera_configs  # noqa: E402
from fml_drake.systems.perception.occupancy import scene_labels  # noqa: E402
from fml_drake.systems.scenario import load_scenario  # noqa: E402
from fml_drake.systems.station import MakeStation, make_workcell  # noqa: E402

NAMES = ["camera_front_left", "camera_back_right"]


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scene_with_the_table_has_the_two_cameras_that_see_it(name):
    scenario = load_scenario(name)
    has_table = any(d.add_model is not None and d.add_model.name == "table" for d in scenario.directives)
    assert [c.name for c in scenario.cameras] == (NAMES if has_table else [])
    for loaded, expected in zip(scenario.cameras, default_camera_configs()):
        assert loaded.X_PB.GetDeterministicValue().IsNearlyEqualTo(expected.X_PB.GetDeterministicValue(), 1e-9)
        assert (loaded.width, loaded.height, loaded.fps, loaded.z_near, loaded.z_far) == (640, 480, 15.0, 0.1, 3.0)


@pytest.fixture(scope="module")
def station():
    workcell = make_workcell(load_scenario("default"))
    learner = FastMarchingLearner(workcell.grid, anisotropy=4).learn([np.array([[0.3, 1.0, 1.1], [0.3, 1.2, 1.0]])])
    return MakeStation(workcell, learner=learner)


@pytest.mark.parametrize("camera", NAMES)
def test_the_stations_cameras_see_the_table_and_the_arm_from_where_the_file_puts_them(station, camera):
    context = station.diagram.CreateDefaultContext()
    depth = np.asarray(station.diagram.GetOutputPort(f"{camera}_depth_image").Eval(context).data).squeeze()
    label = np.asarray(station.diagram.GetOutputPort(f"{camera}_label_image").Eval(context).data).squeeze()
    X_WD = station.diagram.GetOutputPort(f"{camera}_X_WD").Eval(context)
    assert depth.shape == label.shape == (480, 640)
    rig = {r.name: r for r in station.cameras}[camera]
    assert X_WD.IsNearlyEqualTo(rig.config.X_PB.GetDeterministicValue(), 1e-9)
    plant, scene_graph = station.scene.plant, station.scene.scene_graph
    table = np.isin(label, sorted(scene_labels(plant, scene_graph, ["table"])))
    arm = np.isin(label, sorted(scene_labels(plant, scene_graph, [station.scene.robot])))
    assert table.mean() > 0.15 and arm.mean() > 0.01, (table.mean(), arm.mean())
    # the table's pixels' depths span its near and far edges, all within the depth range
    assert np.all(np.isfinite(depth[table])) and 0.6 < depth[table].min() < depth[table].max() < 1.8
    if camera == "camera_front_left":
        # its axis meets the table top at the table's centre, 1.05 m away (the top's surface sits a
        # few mm above the aimed-at 0.80 m)
        assert table[240, 320] and abs(depth[240, 320] - 1.05) < 0.01
    else:
        # the arm's base stands between this camera and the table's centre
        assert arm[240, 320] and depth[240, 320] < 1.0


def test_a_camera_the_station_could_not_make_is_refused_at_load_naming_the_file_and_the_camera(tmp_path):
    text = scenario_path("default").read_text()
    bad = text.replace("  z_near: 0.1\n", "  z_near: 5.0\n", 1)
    assert bad != text
    path = tmp_path / "bad_camera.scenario.yaml"
    path.write_text(bad)
    with pytest.raises(ValueError, match=r"bad_camera\.scenario\.yaml: cameras: camera 'camera_front_left': "
                                         r"the depth range needs 0 < z_near < z_far"):
        load_scenario(path)
    twice = text.replace("- name: camera_back_right\n", "- name: camera_front_left\n", 1)
    path.write_text(twice)
    with pytest.raises(ValueError, match=r"cameras: names must be distinct, repeated: \['camera_front_left'\]"):
        load_scenario(path)
