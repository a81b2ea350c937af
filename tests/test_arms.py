"""Every shipped arm: its description loads offline, every moving link has collision geometry,
and the default task's loop on it reaches the goal collision-free at every 1 ms step.

The arms are data (models/robots/*.robot.yaml, one scenario each: default_<arm>); nothing here
but the list of shipped names says which they are.
"""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from fml_drake.models import robot_names, scenario_names  # noqa: E402
from fml_drake.systems.scenario import load_robot  # noqa: E402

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

    from fml_drake.systems.scene import make_parser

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
    from fml_drake.systems.loop import run_loop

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
