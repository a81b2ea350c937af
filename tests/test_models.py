"""The UR3 model and the scenario files."""

import pathlib

import numpy as np
import pytest

from fml_drake import models as mut

# UR3 standard DH parameters (metres, radians), as published by Universal Robots.
DH_D = (0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819)
DH_A = (0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
SHIPPED = {"default", "box_appears_mid_motion", "empty", "static_box", "box_added_later", "segregated_data",
           "incorrect_data"}


def dh_product(q):
    """X_{0,6} = prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""
    X = np.eye(4)
    for qi, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
        X = X @ np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s], [0, sa, ca, d], [0, 0, 0, 1]])
    return X


def test_package_files_are_found_without_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert mut.find_resource("package.xml").is_file()
    assert mut.find_resource("ur3.urdf").is_file()
    assert set(mut.scenario_names()) >= SHIPPED
    for name in SHIPPED:
        assert mut.scenario_path(name).is_file()
    with pytest.raises(FileNotFoundError, match="shipped scenarios: .*default"):
        mut.scenario_path("no_such_scene")
    with pytest.raises(FileNotFoundError, match="has no file"):
        mut.find_resource("missing.urdf")


def test_register_package_with_a_drake_package_map():
    from pydrake.multibody.parsing import PackageMap

    package_map = PackageMap.MakeEmpty()
    mut.register_package(package_map)
    mut.register_package(package_map)  # idempotent
    assert package_map.GetPath(mut.PACKAGE_NAME) == str(mut.package_directory())


UR3_MODELS = ("ur3.urdf", "ur3_cylinders.urdf")  # the manufacturer's meshes, the light DH cylinders


@pytest.fixture(scope="module", params=UR3_MODELS)
def ur3_plant(request):
    from pydrake.multibody.plant import MultibodyPlant

    from fml_drake.systems.scenario.scene import make_parser

    plant = MultibodyPlant(0.0)
    make_parser(plant).AddModels(url=f"package://fml_drake_models/{request.param}")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    return plant


def test_forward_kinematics_equals_the_dh_product(ur3_plant):
    plant = ur3_plant
    context = plant.CreateDefaultContext()
    flange = plant.GetFrameByName("tool0")
    rng = np.random.default_rng(20240605)
    worst = 0.0
    for q in rng.uniform(-2 * np.pi, 2 * np.pi, size=(150, 6)):
        plant.SetPositions(context, q)
        X_BF = flange.CalcPoseInWorld(context).GetAsMatrix4()
        worst = max(worst, np.abs(X_BF - dh_product(q)).max())
    assert worst < 1e-9


def test_tool_tip_is_four_centimetres_along_the_flange_axis(ur3_plant):
    plant = ur3_plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, [0.3, -1.2, 1.1, -0.7, 0.4, 0.2])
    X_WF = plant.GetFrameByName("tool0").CalcPoseInWorld(context)
    X_WE = plant.GetFrameByName("tool_tip").CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WE.translation(), X_WF.translation() + 0.04 * X_WF.rotation().col(2), atol=1e-12)


def test_masses_limits_and_inertias(ur3_plant):
    plant = ur3_plant
    robot = plant.GetModelInstanceByName("ur3")
    masses = [plant.GetBodyByName(n).default_mass() for n in
              ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")]
    np.testing.assert_allclose(masses, [2.0, 3.42, 1.26, 0.8, 0.8, 0.35])
    np.testing.assert_allclose(plant.GetPositionLowerLimits(), -2 * np.pi)
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), 2 * np.pi)
    context = plant.CreateDefaultContext()
    for body_index in plant.GetBodyIndices(robot):
        body = plant.get_body(body_index)
        if body.default_mass() > 0:
            inertia = body.CalcSpatialInertiaInBodyFrame(context)
            assert inertia.IsPhysicallyValid(), body.name()
    assert plant.num_actuators() == 6


@pytest.mark.parametrize("scenario", sorted(SHIPPED))
def test_home_pose_of_every_scenario_is_collision_free(scenario):
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives

    # every model present, late ones included
    checker, scene = make_collision_checker(scene_directives(load_scenario(scenario)))
    assert checker.CheckConfigCollisionFree(scene.q_home)
    # the arm sits inside the paper's 1.5 m workspace cube
    p_WE = scene.X_WE(scene.q_home).translation()
    assert np.all(p_WE > 0) and np.all(p_WE < 1.5)


def forearm_box_scenario():
    """The default scene plus a box around the forearm's middle at the home pose."""
    from _systems_support import with_box
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import build_scene, scene_directives

    _, scene = build_scene(scene_directives(load_scenario("default")))
    context = scene.plant.CreateDefaultContext()
    forearm = scene.plant.GetBodyByName("forearm_link")
    p_W = forearm.body_frame().CalcPoseInWorld(context).multiply([-0.10, 0.0, 0.0273])
    return with_box("default", "blocker", p_W, box="box_10x10x20", half_height=0.10)


def test_forearm_inside_a_box_is_reported_in_collision():
    from fml_drake.systems.check.whole_arm import describe_collision
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives

    checker, scene = make_collision_checker(scene_directives(forearm_box_scenario()))
    assert not checker.CheckConfigCollisionFree(scene.q_home)
    assert "forearm_link - blocker::box_link" in describe_collision(checker, scene.q_home)
    # the same configuration in the scene without the box is free
    free_checker, _ = make_collision_checker(scene_directives(load_scenario("default")))
    assert free_checker.CheckConfigCollisionFree(scene.q_home)


# Universal Robots' published UR3 link masses (kg), shoulder to wrist 3
UR3_MASSES = (2.0, 3.42, 1.26, 0.8, 0.8, 0.35)
MOVING_LINKS = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")


def _geometries(plant, scene_graph, role):
    """Per link, the shapes of ``role`` (the tool pointer on the flange, ours and not the arm's, left out)."""
    inspector = scene_graph.model_inspector()
    return {name: [inspector.GetShape(g) for g in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(
        plant.GetBodyByName(name).index()), role) if "tool_pointer" not in inspector.GetName(g)]
        for name in ("base_link",) + MOVING_LINKS}


def test_the_manufacturers_ur3_has_convex_collision_pieces_and_meshes_on_every_link():
    from pydrake.geometry import Convex, Mesh, Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from fml_drake.systems.scenario.scene import make_parser

    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    make_parser(plant).AddModels(url="package://fml_drake_models/ur3.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    collision = _geometries(plant, scene_graph, Role.kProximity)
    visual = _geometries(plant, scene_graph, Role.kIllustration)
    for name in ("base_link",) + MOVING_LINKS:
        assert collision[name] and all(isinstance(shape, Convex) for shape in collision[name]), name
        assert visual[name] and all(isinstance(shape, Mesh) for shape in visual[name]), name
        for shape in collision[name] + visual[name]:
            assert mut.package_directory() in pathlib.Path(shape.source().path()).parents
    assert [plant.GetBodyByName(name).default_mass() for name in MOVING_LINKS] == list(UR3_MASSES)
    for name in MOVING_LINKS:  # a rotational inertia Drake accepts as physical, and not a point mass
        inertia = plant.GetBodyByName(name).default_rotational_inertia()
        assert inertia.CouldBePhysicallyValid() and min(inertia.CalcPrincipalMomentsOfInertia()) > 1e-6


def test_the_ur3s_limits_are_its_own_on_both_models():
    import xml.etree.ElementTree as ET

    limits = []
    for model in UR3_MODELS:
        root = ET.parse(mut.find_resource(model)).getroot()
        limits.append([(j.get("name"), j.find("limit").get("effort"), j.find("limit").get("velocity"))
                       for j in root.findall("joint") if j.get("type") == "revolute"])
    assert limits[0] == limits[1]
    assert [float(effort) for _, effort, _ in limits[0]] == [56, 56, 28, 12, 12, 12]
    np.testing.assert_allclose([float(v) for _, _, v in limits[0]], np.radians([180, 180, 180, 360, 360, 360]),
                               atol=4e-3)  # 3.14 and 6.28 rad/s as written
