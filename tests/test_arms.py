"""Every shipped arm: its description loads offline, every moving link has collision geometry,
and the default task's loop on it reaches the goal collision-free at every 1 ms step.

The arms are data (models/robots/*.robot.yaml, one scenario each: default_<arm>); nothing here
but the list of shipped names says which they are.
"""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from fml_drake.models import robot_names, scenario_names  # noqa: E402
from fml_drake.systems.scenario.schema import load_robot  # noqa: E402

ARMS = [name for name in robot_names() if name != "default"]


def test_the_shipped_arms_are_three_and_more_each_with_a_scenario():
    assert len(ARMS) >= 4  # the UR3, its light variant, the UR5, the Panda
    for arm in ARMS:
        robot = load_robot(arm)
        assert robot.name and robot.model.startswith("package://fml_drake_models/")
        if "cylinders" not in robot.model:
            assert f"default_{robot.name}" in scenario_names() or robot.name == load_robot("default").name, arm


@pytest.mark.parametrize("arm", ARMS)
def test_every_moving_link_of_each_arm_has_collision_geometry(arm):
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from fml_drake.systems.scenario.scene import make_parser

    robot = load_robot(arm)
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    (instance,) = make_parser(plant).AddModels(url=robot.model)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(robot.base_frame, instance))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance) if plant.get_joint(j).num_positions() == 1]
    assert set(robot.home) == {j.name() for j in joints}  # the home names every joint
    assert len(robot.pd_stiffness) == len(robot.pd_damping) == plant.num_actuators() == len(joints)
    assert len(robot.teaching_damping) == len(joints)
    for joint in joints:  # the body each joint moves, and what it carries rigidly, collides
        body = joint.child_body()
        bodies = plant.GetBodiesWeldedTo(body)
        geometries = [g for b in bodies for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(b.index()),
                                                                          Role.kProximity)]
        assert geometries, f"{arm}: the link {body.name()} moved by {joint.name()} has no collision geometry"
        assert sum(b.default_mass() for b in bodies) > 0.1, f"{arm}: {body.name()} has no mass"


@pytest.fixture(scope="module")
def loops(tmp_path_factory):
    from fml_drake.systems.runs.loop import run_loop

    runs = {}
    for arm in ARMS:
        robot = load_robot(arm)
        scenario = f"default_{robot.name}"
        if scenario in scenario_names() and "cylinders" not in robot.model:
            runs[arm] = run_loop(scenario, out_dir=tmp_path_factory.mktemp(arm), html=False, rrd=False).summary
    return runs


def test_each_arms_loop_reaches_collision_free_at_every_step(loops):
    assert len(loops) >= 2  # the UR5 and the Panda (the UR3's default loop is tests/test_systems_loop.py's)
    for arm, summary in loops.items():
        execution = summary["execution"]
        assert summary["reached"] and summary["status"] == "reached", (arm, summary.get("reason"))
        assert execution["collision_free_every_step"] and execution["steps_checked"] > 5000, arm
        assert execution["goal_error_mm"] < 0.1 and execution["tracking_error_max_mm"] < 2.0, arm
        np.testing.assert_allclose(summary["goal"], [0.24, 1.30, 0.88])


OLD_STYLE = """\
# a scenario as 0.1.0 wrote it: the arm added by the directives themselves, no robot block
directives:
- add_model:
    name: table
    file: package://fml_drake_models/table.sdf
- add_weld: {parent: world, child: table::table_link, X_PC: {translation: [0.50, 1.00, 0.80]}}
- add_model:
    name: ur3
    file: package://fml_drake_models/ur3.urdf
    default_joint_positions:
      shoulder_pan_joint: [0.3]
      shoulder_lift_joint: [-1.5707963]
      elbow_joint: [1.5707963]
      wrist_1_joint: [-1.5707963]
      wrist_2_joint: [-1.5707963]
      wrist_3_joint: [0.0]
- add_weld: {parent: world, child: ur3::base_link, X_PC: {translation: [0.55, 1.05, 0.8]}}
task:
  demonstrations:
  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06]]
  goal: [0.25, 1.22, 1.06]
"""


def test_a_scenario_whose_directives_add_the_arm_still_loads_with_the_default_description(tmp_path):
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.station.diagram import make_workcell

    path = tmp_path / "old.scenario.yaml"
    path.write_text(OLD_STYLE)
    scenario = load_scenario(path)
    assert scenario.robot.name == load_robot("default").name
    arms = [d for d in scenario.directives if d.add_model is not None and d.add_model.name == scenario.robot.name]
    assert len(arms) == 1  # not added twice
    workcell = make_workcell(scenario, resolution=0.05)
    np.testing.assert_allclose(workcell.scene.q_home[0], 0.3)  # the directives' placement and home
    np.testing.assert_allclose(workcell.scene.X_WB.translation(), [0.55, 1.05, 0.8])


def test_a_robot_block_that_misses_fields_or_names_nothing_is_refused_by_name(tmp_path):
    from fml_drake.systems.scenario.schema import load_scenario

    path = tmp_path / "bad.scenario.yaml"
    path.write_text(OLD_STYLE.split("directives:")[0] + "robot:\n  description: no_such_arm\n" + "directives:" +
                    OLD_STYLE.split("directives:")[1])
    with pytest.raises(FileNotFoundError, match="no_such_arm.*shipped robot descriptions: .*ur3"):
        load_scenario(path)
    own = tmp_path / "own.robot.yaml"
    own.write_text("model: package://fml_drake_models/ur3.urdf\nname: mine\n")
    path.write_text(f"robot:\n  description: {own}\n" + "task:" + OLD_STYLE.split("task:")[1])
    with pytest.raises(ValueError, match="bad.scenario.yaml: the robot description has no base_frame, tool_frame, home"):
        load_scenario(path)
