"""Typed scenario files: the scene and the task in one file, validated at load time."""

import dataclasses

import numpy as np
import pytest

from fml_drake import FmlConfig
from fml_drake.models import scenario_names, scenario_path
from fml_drake.systems.scenario import schema as mut

SHIPPED = ("default", "box_appears_mid_motion", "box_slides_across", "sweeping_arm", "empty", "static_box", "box_added_later", "segregated_data",
           "incorrect_data", "pour", "default_ur5", "default_panda")


def test_every_shipped_scenario_loads_with_its_task_inside_the_workspace():
    from fml_drake.systems.scenario.scene import workspace_grid

    assert set(scenario_names()) == set(SHIPPED)
    grid = workspace_grid()
    for name in SHIPPED:
        dut = mut.load_scenario(name)
        assert dut.name == name
        # the robot block's arm comes first in the directives, added once
        assert [d.add_model.name for d in dut.directives if d.add_model is not None].count(dut.robot.name) == 1
        assert dut.directives[0].add_model is not None and dut.directives[0].add_model.name == dut.robot.name
        assert grid.contains(dut.task.goal)[0], name
        for demo in dut.task.demonstrations:
            assert demo.via_points.shape[1] == 3 and np.all(grid.contains(demo.via_points)), name
            assert demo.via_rpy_deg is None or demo.via_rpy_deg.shape == demo.via_points.shape, name
        # only the pouring task turns the tool; the others hold it, as the paper's tasks do
        assert (dut.task.orientation == "learned") == (name == "pour"), name
        if dut.task.start is not None:
            assert grid.contains(dut.task.start)[0]


def test_the_experiments_tasks_are_the_papers_points():
    from fml_drake.systems.runs.experiments import EXPERIMENTS, PAPER_POINTS_CM

    for number, experiment in EXPERIMENTS.items():
        task = mut.load_scenario(experiment.scenario).task
        start_cm, goal_cm = PAPER_POINTS_CM[number]
        # the paper's grid frame is W: cm / 100 is metres
        np.testing.assert_allclose(task.start, np.asarray(start_cm) / 100.0, atol=1e-12)
        np.testing.assert_allclose(task.goal, np.asarray(goal_cm) / 100.0, atol=1e-12)
        assert task.teach_from == "first_via_point"
        scenario = mut.load_scenario(experiment.scenario)
        # the paper's parameters; direction-aware FML (a = 4), except experiment 5, whose point is
        # ignoring the data's turns
        assert scenario.learner == FmlConfig(sat=0.25, aoi=5, kappa_threshold=0.6, anisotropy=1 if number == 5 else 4)
        assert scenario.workspace == mut.WorkspaceConfig(resolution=0.01, eq7_margin="paper")


def test_experiment_3_is_taught_experiment_1s_moves_in_the_same_scene():
    from fml_drake.systems.runs.experiments import teaching_key

    empty, later = mut.load_scenario("empty"), mut.load_scenario("box_added_later")
    for a, b in zip(empty.task.demonstrations, later.task.demonstrations, strict=True):
        np.testing.assert_array_equal(a.via_points, b.via_points)
    assert teaching_key(empty) == teaching_key(later)
    assert teaching_key(empty) != teaching_key(mut.load_scenario("static_box"))


def test_experiment_5_moves_turn_sharply_at_every_via_point():
    for demo in mut.load_scenario("incorrect_data").task.demonstrations:
        steps = np.diff(demo.via_points, axis=0)
        cosine = np.sum(steps[:-1] * steps[1:], axis=1) / (np.linalg.norm(steps[:-1], axis=1)
                                                            * np.linalg.norm(steps[1:], axis=1))
        assert np.all(np.degrees(np.arccos(np.clip(cosine, -1, 1))) >= 70 - 1e-9)


def test_late_obstacles_get_their_appearance_times():
    dut = mut.load_scenario("box_appears_mid_motion")
    assert mut.late_model_names(dut) == ["late_post"]
    assert [(o.model, o.appears_at) for o in dut.task.late_obstacles] == [("late_post", 1.0)]
    assert mut.late_model_names(mut.load_scenario("default")) == []


def _write(tmp_path, text):
    path = tmp_path / "mine.scenario.yaml"
    path.write_text(text)
    return path


def _with_task(task_lines):
    directives = scenario_path("default").read_text().split("task:")[0]
    return directives + "task:\n" + task_lines


def test_a_file_of_ones_own_loads_by_path(tmp_path):
    dut = mut.load_scenario(_write(tmp_path, _with_task(
        "  demonstrations:\n  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06]]\n  goal: [0.24, 1.30, 0.88]\n")))
    assert dut.name == "mine"
    assert dut.task.teach_from == "home" and dut.task.start is None
    assert dut.motion == mut.MotionConfig() and dut.workspace == mut.WorkspaceConfig()
    # without a learner block, the learner's own defaults: one schema for the learner
    assert dut.learner == FmlConfig()


@pytest.mark.parametrize("task, message", [
    ("  goal: [0.2, 1.3, 0.9]\n", "at least one demonstration"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05]]\n  goal: [0.2, 1.3, 0.9]\n", "via_points as a list"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1]]\n  goal: [0.2, 1.3]\n", "task.goal must be three"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1]]\n  goal: [0.2, 1.3, 0.9]\n  teach_from: hand\n",
     "teach_from must be one of"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1]]\n  goal: [0.2, 1.3, 0.9]\n  late_obstacles:\n"
     "  - {model: late_ghost, appears_at: 1.0}\n", "no such 'late_' model"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1]]\n  goal: [0.2, 1.3, 0.9]\n  gaol: [1, 2, 3]\n",
     "gaol"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1], [0.25, 1.2, 1.1]]\n    via_rpy_deg: [[180, 0, 90]]\n"
     "  goal: [0.2, 1.3, 0.9]\n", r"via_rpy_deg as one \[roll, pitch, yaw\] \(degrees\) per via-point \(2\)"),
    ("  demonstrations:\n  - via_points: [[0.25, 1.05, 1.1]]\n  goal: [0.2, 1.3, 0.9]\n  orientation: turned\n",
     "task.orientation must be one of"),
])
def test_a_bad_task_is_rejected_naming_the_file_and_the_problem(tmp_path, task, message):
    path = _write(tmp_path, _with_task(task))
    with pytest.raises(ValueError, match=message) as error:
        mut.load_scenario(path)
    assert str(path) in str(error.value)


def test_via_point_orientations_are_roll_pitch_yaw_in_degrees(tmp_path):
    from pydrake.math import RollPitchYaw, RotationMatrix

    dut = mut.load_scenario(_write(tmp_path, _with_task(
        "  demonstrations:\n  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06]]\n"
        "    via_rpy_deg: [[180, 0, 90], [180, 60, 90]]\n  orientation: learned\n  goal: [0.24, 1.30, 0.88]\n")))
    turned = dut.task.demonstrations[0].via_orientations()
    # [180, 0, 90] is the home pose's tool, pointing down; a pitch of 60 tips the pointer 60 degrees towards -y
    np.testing.assert_allclose(turned[0].matrix(), RotationMatrix(RollPitchYaw(np.radians([180, 0, 90]))).matrix())
    np.testing.assert_allclose(turned[0].matrix()[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(turned[1].matrix()[:, 2], [0, -np.sin(np.pi / 3), -0.5], atol=1e-12)
    assert mut.load_scenario("default").task.demonstrations[0].via_orientations() is None


TASK = "  demonstrations:\n  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06]]\n  goal: [0.24, 1.30, 0.88]\n"


def test_the_shipped_scenarios_ask_for_direction_aware_fml_but_one(tmp_path):
    assert mut.load_scenario("default").learner.anisotropy == 4.0
    assert mut.load_scenario("incorrect_data").learner.anisotropy == 1.0  # its point is ignoring the data
    assert mut.load_scenario(_write(tmp_path, _with_task(TASK) + "learner:\n  anisotropy: 25\n")).learner.anisotropy == 25


def test_the_learner_block_is_an_fml_config_of_the_same_fields(tmp_path):
    """Every field of FmlConfig, and only those, loads from the block into the config itself."""
    block = {"sat": 0.3, "aoi": 4, "kappa_threshold": 0.55, "auto_learning": False, "obstacle_aoi": 3.5, "step": 0.5,
             "depth_scale": "max", "anisotropy": 6, "tangent_neighbours": 5, "stencil_radius": 1, "exact_budget": 1000,
             "coarsening": 4, "region_budget": 2000, "planner": "bounded"}
    assert set(block) == {f.name for f in dataclasses.fields(FmlConfig)}
    lines = "".join(f"  {name}: {str(value).lower() if isinstance(value, bool) else value}\n"
                    for name, value in block.items())
    dut = mut.load_scenario(_write(tmp_path, _with_task(TASK) + "learner:\n" + lines))
    assert isinstance(dut.learner, FmlConfig) and dut.learner == FmlConfig(**block)


@pytest.mark.parametrize("learner, message", [
    ("  sat: 1.5\n", r"learner\.sat must lie in \[1e-09, 1\), got 1.5"),
    ("  anisotropy: 0.5\n", r"learner\.anisotropy must be a number >= 1, got 0.5"),
    ("  depth_scale: deep\n", r"learner\.depth_scale must be 'tube' or 'max'"),
    ("  stencil_radius: 2\n", r"learner: in 3-D the stencil is the 26 neighbours"),
    ("  sat: fast\n", r"could not convert string to float: 'fast'"),
    ("  speed: 3\n", r"speed"),
    ("  resolution: 0.02\n", r"resolution and eq7_margin belong to the workspace block"),
])
def test_a_bad_learner_value_is_refused_naming_the_file_and_the_field(tmp_path, learner, message):
    path = _write(tmp_path, _with_task(TASK) + "learner:\n" + learner)
    with pytest.raises(ValueError, match=message) as error:
        mut.load_scenario(path)
    assert str(error.value).startswith(f"{path}: ") or str(path) in str(error.value)


@pytest.mark.parametrize("workspace, message", [
    ("workspace:\n  eq7_margin: wide\n", r"workspace\.eq7_margin must be one of \('core', 'paper'\), got 'wide'"),
    ("workspace:\n  resolution: 0\n", r"workspace\.resolution must be a cell size > 0 m"),
    ("learner:\n  obstacle_aoi: 4\nworkspace:\n  eq7_margin: paper\n", r"learner\.obstacle_aoi and workspace\.eq7_margin"),
])
def test_a_bad_workspace_is_refused_naming_the_file_and_the_field(tmp_path, workspace, message):
    path = _write(tmp_path, _with_task(TASK) + workspace)
    with pytest.raises(ValueError, match=message) as error:
        mut.load_scenario(path)
    assert str(error.value).startswith(f"{path}: ")


@pytest.mark.parametrize("name", SHIPPED)
def test_a_scenario_written_out_loads_back_the_same(tmp_path, name):
    dut = mut.load_scenario(name)
    again = mut.load_scenario(_write(tmp_path, mut.dump_scenario(dut)))
    assert again.learner == dut.learner and again.workspace == dut.workspace and again.motion == dut.motion
    assert mut.dump_scenario(again) == mut.dump_scenario(dut)


def test_unknown_names_list_the_shipped_scenarios():
    with pytest.raises(FileNotFoundError, match="shipped scenarios: .*box_appears_mid_motion"):
        mut.load_scenario("no_such_scene")
