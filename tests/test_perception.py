"""Perception: cameras render the scene (Drake's RgbdSensor, VTK on EGL, no mock), and the
occupancy they give covers the obstacles, drops the arm, and two cameras see round what hides
from one. Images are 160 x 120 (the default cameras, 1 cm cells at 1 m are about a pixel)."""

import math

import numpy as np
import pytest

pytest.importorskip("pydrake")

from pydrake.common.schema import Transform  # noqa: E402
from pydrake.common.value import AbstractValue  # noqa: E402
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed  # noqa: E402
from pydrake.geometry import RenderLabel  # noqa: E402
from pydrake.math import RigidTransform, RollPitchYaw  # noqa: E402
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective, ModelDirectives  # noqa: E402
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph  # noqa: E402
from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.sensors import CameraConfig, CameraInfo  # noqa: E402

from fml_drake.grid import Grid  # noqa: E402
from fml_drake.obstacles import occupancy  # noqa: E402
from fml_drake.systems.perception import cameras as cameras_mut  # noqa: E402
from fml_drake.systems.perception import occupancy as mut  # noqa: E402
from fml_drake.systems.perception.diagram import make_perception_diagram  # noqa: E402
from fml_drake.systems.scenario.schema import load_scenario  # noqa: E402
from fml_drake.systems.scenario.scene import add_scene, build_scene, obstacle_shapes  # noqa: E402
from fml_drake.systems.scenario.scene import scene_directives, workspace_grid  # noqa: E402
from fml_drake.systems.values import present  # noqa: E402
from fml_drake.waves import distance_from  # noqa: E402

WIDTH, HEIGHT = 160, 120
A, B = "camera_front_left", "camera_back_right"
PARAMS = mut.OccupancyParams(dilation=0.01, support_height=0.80)


def _seen(directives, robot, known=("table",), **options):
    return make_perception_diagram(directives, robot=robot, known=known, params=PARAMS,
                                   configs=cameras_mut.default_camera_configs(width=WIDTH, height=HEIGHT), **options)


def _perceived(seen, context, names):
    return mut.occupancy_from_views(seen.grid, seen.views(context, names), seen.ignore_labels, seen.occupancy.params)


def _box(name: str, file: str, xyz, yaw: float = 0.0) -> list:
    return [ModelDirective(add_model=AddModel(name=name, file=f"package://fml_drake_models/{file}")),
            ModelDirective(add_weld=AddWeld(parent="world", child=f"{name}::box_link",
                                            X_PC=Transform(RigidTransform(RollPitchYaw(0, 0, yaw), xyz))))]


# -- the point cloud and the labels, as Drake 1.51 and 1.58 make them -------------------------------
def test_depth_image_to_point_cloud_keeps_pixel_order_and_makes_invalid_pixels_non_finite():
    info = CameraInfo(width=5, height=4, fov_y=math.radians(60))
    depth = np.full((4, 5), 1.5, dtype=np.float32) + 0.1 * np.arange(20, dtype=np.float32).reshape(4, 5)
    depth[0, 0], depth[1, 2], depth[3, 4] = 0.0, np.inf, np.nan  # too close, too far, unknown
    X_WC = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.4, 0.9, 1.3])
    points = mut.depth_image_to_points(depth, info, X_WC)
    assert points.shape == (20, 3)
    # the pinhole model, pixel (u, v) at row v * width + u
    v, u = np.mgrid[0:4, 0:5]
    z = depth.astype(float)
    with np.errstate(invalid="ignore"):  # inf * 0 on the centre column: an invalid pixel anyway
        p_C = np.stack([(u - info.center_x()) * z / info.focal_x(), (v - info.center_y()) * z / info.focal_y(), z], -1)
    expected = (p_C.reshape(-1, 3) @ X_WC.rotation().matrix().T) + X_WC.translation()
    valid = np.isfinite(depth).reshape(-1) & (depth.reshape(-1) > 0)
    np.testing.assert_allclose(points[valid], expected[valid], atol=1e-5)  # float32 cloud
    assert not np.isfinite(points[~valid]).any(), "every coordinate of an invalid pixel is non-finite"
    assert np.count_nonzero(~valid) == 3


@pytest.fixture(scope="module")
def empty_scene():
    """The shipped scene 'empty' (the UR3 on the table) seen by the two default cameras."""
    scenario = load_scenario("empty")
    seen = _seen(scene_directives(scenario), scenario.robot)
    return seen, seen.diagram.CreateDefaultContext()


def test_the_plant_labels_each_visual_geometry_with_its_body_index(empty_scene):
    seen, context = empty_scene
    plant = seen.scene.plant
    arm_bodies = {int(i) for i in plant.GetBodyIndices(seen.scene.robot)}
    arm_labels = mut.scene_labels(plant, seen.scene.scene_graph, [seen.scene.robot])
    # MultibodyPlant's default: RenderLabel(int(body.index())), for the bodies with visuals
    assert arm_labels and arm_labels <= arm_bodies
    table = plant.GetBodyByName("table_link").index()
    assert mut.scene_labels(plant, seen.scene.scene_graph, ["table"]) == {int(table)}
    # and the rendered label image holds exactly those values (and empty pixels)
    values = set()
    for rig in seen.rigs:
        values |= set(np.unique(np.asarray(seen.images(context, rig.name)[1].data)).tolist())
    assert values == arm_labels | {int(table), int(RenderLabel.kEmpty)}
    with pytest.raises(ValueError, match="no model instance named 'no_such_model'"):
        mut.scene_labels(plant, seen.scene.scene_graph, ["no_such_model"])


# -- the pure steps --------------------------------------------------------------------------------
GRID = Grid([0.0, 0.0, 0.0], [0.2, 0.2, 0.2], 0.01)  # 20^3 cells


def test_select_points_keeps_finite_unignored_points_inside_the_grid():
    points = np.array([[0.05, 0.05, 0.05], [0.06, 0.05, 0.05], [np.inf] * 3, [0.07, 0.05, 0.05],
                       [0.05, 0.05, 0.25], [np.nan] * 3])
    labels = np.array([3, 7, 3, int(RenderLabel.kEmpty), 3, 3], dtype=np.int16)
    kept = mut.select_points(points, labels, GRID, ignore_labels={7})
    np.testing.assert_array_equal(kept, points[[0]])  # 7 ignored, empty, non-finite and outside dropped
    with pytest.raises(ValueError, match="6 labels"):
        mut.select_points(points[:5], labels, GRID)


def test_dilation_is_the_distance_transform_threshold():
    rng = np.random.default_rng(7)
    cells = rng.integers(0, 20, size=(12, 3))
    seeds = mut.cells_mask(cells, GRID)
    for radius in (0.0, 0.01, 0.015, 0.024):
        grown = mut.cells_mask(mut.dilate_cells(cells, GRID, radius), GRID)
        expected = distance_from(seeds, GRID.resolution) <= radius + 1e-12
        np.testing.assert_array_equal(grown, expected, err_msg=str(radius))
    assert len(mut.ball_offsets(0.01, 0.01)) == 7 and len(mut.ball_offsets(0.015, 0.01)) == 19


def test_fill_down_fills_each_column_to_the_support():
    cells = np.array([[3, 4, 12], [3, 4, 9], [8, 8, 6], [1, 1, 3]])
    filled = mut.fill_down(cells, GRID, support_height=0.05)  # the support cell is k = 5
    mask = mut.cells_mask(filled, GRID)
    assert mask[3, 4, 5:13].all() and not mask[3, 4, :5].any() and not mask[3, 4, 13:].any()
    assert mask[8, 8, 5:7].all() and mask[8, 8].sum() == 2
    assert mask[1, 1].sum() == 1, "a cell below the support fills nothing"
    assert mask.sum() == 8 + 2 + 1
    np.testing.assert_array_equal(mut.fill_down(cells, GRID, None), cells)


def test_voxel_cells_are_the_distinct_cells_of_the_points_inside():
    points = np.array([[0.005, 0.005, 0.005], [0.009, 0.001, 0.002], [0.195, 0.1, 0.1], [0.2, 0.1, 0.1],
                       [-0.001, 0, 0]])
    np.testing.assert_array_equal(mut.voxel_cells(points, GRID), [[0, 0, 0], [19, 10, 10]])


# -- (a) a box in view is perceived ---------------------------------------------------------------
def test_a_box_in_view_of_a_camera_is_perceived():
    """The shipped late post (10 x 8 x 30 cm, 2640 cells) seen by camera A alone: at most 1 % of its
    cells missed (none at 160 x 120 and Drake 1.51 or 1.58; the fill below the seen top reaches
    the table), and every invented cell within 3 cm of it (the 1 cm dilation's shell and the
    surface's quantisation)."""
    scenario = load_scenario("box_appears_mid_motion")
    seen = _seen(scene_directives(scenario), scenario.robot)
    context = seen.diagram.CreateDefaultContext()
    truth = seen.true_occupancy(["late_post"])
    errors = mut.compare_occupancy(_perceived(seen, context, [A]), truth, seen.grid, away=0.03)
    assert errors.true > 1000, errors  # the post is in the scene
    assert errors.missed <= 0.01 * errors.true, errors
    assert errors.invented_away == 0, errors
    # what the camera sees without the support fill is the surface facing it: far from the whole box
    surface = mut.occupancy_from_views(seen.grid, seen.views(context, [A]), seen.ignore_labels,
                                       mut.OccupancyParams(dilation=0.0))
    assert mut.compare_occupancy(surface, truth, seen.grid).missed > 0.3 * errors.true


# -- (b) the arm's own points are removed ---------------------------------------------------------
def test_the_arms_own_points_are_removed(empty_scene):
    seen, context = empty_scene
    # the arm is in view of both cameras at home: ignoring the table only, it fills cells
    table_only = mut.scene_labels(seen.scene.plant, seen.scene.scene_graph, ["table"])
    for name in (A, B):
        with_arm = mut.occupancy_from_views(seen.grid, seen.views(context, [name]), table_only, PARAMS)
        assert with_arm.sum() > 500, f"{name} sees the arm"
        # ... and with the arm's labels ignored, not one cell is left
        assert not _perceived(seen, context, [name]).any(), name


# -- (c) two cameras see what one does not --------------------------------------------------------
def test_two_cameras_see_an_object_hidden_from_one():
    """A 5 cm cube with a 16 x 10 x 25 cm box 10 cm before it on camera A's line of sight: A sees
    none of the cube, B all of it, and so does the union of both."""
    scenario = load_scenario("empty")
    cube = np.array([0.75, 0.80, 0.80])
    sight = cube[:2] - np.array([-0.05, 0.45])  # camera A's position in the plane of the table
    sight /= np.linalg.norm(sight)
    wall = np.r_[cube[:2] - 0.10 * sight, 0.80]
    directives = ModelDirectives(directives=list(scene_directives(scenario).directives)
                                 + _box("hidden", "box_05x05x05.sdf", cube)
                                 + _box("wall", "box_16x10x25.sdf", wall, math.atan2(sight[1], sight[0]) + math.pi / 2))
    seen = _seen(directives, scenario.robot)
    context = seen.diagram.CreateDefaultContext()
    truth = seen.true_occupancy(["hidden"])
    walls = seen.true_occupancy(["wall"])
    assert truth.sum() == 180
    seen_by = {name: _perceived(seen, context, names) for name, names in ((A, [A]), (B, [B]), ("both", None))}
    assert not (seen_by[A] & truth).any(), "the wall hides the cube from camera A"
    assert (seen_by[A] & walls).sum() > 0.9 * walls.sum(), "... which sees the wall"
    assert (truth & ~seen_by[B]).sum() == 0
    assert (truth & ~seen_by["both"]).sum() == 0
    np.testing.assert_array_equal(seen_by["both"], seen_by[A] | seen_by[B])


# -- (d) bad input ---------------------------------------------------------------------------------
def _config(**fields) -> CameraConfig:
    config = cameras_mut.default_camera_configs(width=WIDTH, height=HEIGHT)[0]
    config.name = "bad_camera"
    for name, value in fields.items():
        setattr(config, name, value)
    return config


def _a_plant():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    plant.Finalize()
    return builder, plant, scene_graph


@pytest.mark.parametrize("fields, message", [
    (dict(X_PB=Transform(base_frame="no_model::no_frame")),
     r"camera 'bad_camera': X_PB.base_frame 'no_model::no_frame' is no frame"),
    (dict(width=0), r"camera 'bad_camera': the image must have a positive size, got 0 x 120"),
    (dict(height=0), r"camera 'bad_camera': the image must have a positive size, got 160 x 0"),
    (dict(z_near=2.0, z_far=2.0),
     r"camera 'bad_camera': the depth range needs 0 < z_near < z_far, got z_near 2.0, z_far 2.0"),
    (dict(z_near=3.0, z_far=1.0), r"camera 'bad_camera': the depth range needs 0 < z_near < z_far"),
    (dict(clipping_near=0.5, clipping_far=0.2), r"camera 'bad_camera': the clipping range needs"),
    (dict(z_near=0.001), r"camera 'bad_camera': the depth range \[0.001, 3.0\] must lie within the clipping range"),
    (dict(fps=0.0), r"camera 'bad_camera': fps must be a positive number"),
    (dict(X_BD=Transform(RigidTransform([0.05, 0, 0]))), r"camera 'bad_camera': X_BC must equal X_BD"),
    (dict(renderer_class="RenderEngineGl"),
     r"camera 'bad_camera': renderer_class 'RenderEngineGl' is not a VTK renderer"),
])
def test_a_bad_camera_config_is_refused_naming_the_camera(fields, message):
    builder, plant, scene_graph = _a_plant()
    with pytest.raises(ValueError, match=message):
        cameras_mut.add_cameras(builder, plant, scene_graph, [_config(**fields)])


def test_camera_names_must_be_distinct_and_present():
    builder, plant, scene_graph = _a_plant()
    with pytest.raises(ValueError, match=r"camera names must be distinct, repeated: \['bad_camera'\]"):
        cameras_mut.add_cameras(builder, plant, scene_graph, [_config(), _config()])
    with pytest.raises(ValueError, match="a camera config needs a name"):
        cameras_mut.add_cameras(builder, plant, scene_graph, [_config(name="")])


# -- the cameras --------------------------------------------------------------------------------
def test_the_default_cameras_look_at_the_table_centre_and_read_back_from_yaml():
    configs = cameras_mut.default_camera_configs()
    assert [c.name for c in configs] == [A, B]
    target = np.array(cameras_mut.DEFAULT_CAMERA_TARGET)
    for config in configs:
        assert (config.width, config.height, config.z_near, config.z_far) == (640, 480, 0.1, 3.0)
        X_WC = config.X_PB.GetDeterministicValue()
        axis = X_WC.rotation().matrix()[:, 2]
        to_target = target - X_WC.translation()
        np.testing.assert_allclose(axis, to_target / np.linalg.norm(to_target), atol=1e-12)
        assert 1.0 < np.linalg.norm(to_target) < 1.1
        assert X_WC.rotation().matrix()[2, 1] < 0, "image +y points down"
        back = yaml_load_typed(schema=CameraConfig, data=yaml_dump_typed(config))
        assert back.name == config.name and back.X_PB.GetDeterministicValue().IsNearlyEqualTo(X_WC, 1e-9)


def test_a_camera_on_a_link_moves_with_it():
    """X_PB's base frame is resolved against the plant: a camera on the tool flange is attached to
    its body (the render engine is added once per name however many cameras share it)."""
    scenario = load_scenario("empty")
    builder = DiagramBuilder()
    scene = add_scene(builder, scene_directives(scenario), robot=scenario.robot, time_step=0.0)
    X_PB = RigidTransform([0.0, 0.0, 0.05])
    wrist = _config(name="wrist", X_PB=Transform(X_PB))
    wrist.X_PB.base_frame = "ur3::tool0"
    (rig,) = cameras_mut.add_cameras(builder, scene.plant, scene.scene_graph, [wrist])
    assert cameras_mut.add_render_engine(scene.scene_graph, "default") == "default"  # already there
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    scene.plant.SetPositions(plant_context, scene.robot, scene.q_home + 0.3)
    X_WB = rig.sensor.body_pose_in_world_output_port().Eval(rig.sensor.GetMyContextFromRoot(context))
    X_expected = scene.plant.GetFrameByName("tool0").CalcPoseInWorld(plant_context) @ X_PB
    assert X_WB.IsNearlyEqualTo(X_expected, 1e-12)


# -- the system ----------------------------------------------------------------------------------
def test_perceived_occupancy_updates_at_the_camera_rate_and_repeats_bit_for_bit():
    scenario = load_scenario("box_appears_mid_motion")
    seen = _seen(scene_directives(scenario), scenario.robot, period=0.1)
    system = seen.occupancy
    context = seen.diagram.CreateDefaultContext()
    port = system.GetOutputPort("occupancy")
    assert present(port.Eval(system.GetMyContextFromRoot(context))) is None  # before initialization
    maps = []
    for _ in range(2):
        simulator = Simulator(seen.diagram, seen.diagram.CreateDefaultContext())
        simulator.AdvanceTo(0.25)
        value = present(port.Eval(system.GetMyContextFromRoot(simulator.get_context())))
        maps.append(value)
    first, second = maps
    assert isinstance(first, mut.PerceivedMap) and first.time == pytest.approx(0.2)
    assert first.cameras == (A, B) and all(n > 0 for n in first.points)
    assert not first.mask.flags.writeable
    np.testing.assert_array_equal(first.mask, second.mask)
    # the system's map is the functions' union of both views
    expected = _perceived(seen, simulator.get_context(), None)
    np.testing.assert_array_equal(first.mask, expected)
    truth = seen.true_occupancy(["late_post"])
    assert mut.compare_occupancy(first.mask, truth, seen.grid).missed == 0
    # an abstract value of it survives Drake's copies without copying the mask
    assert AbstractValue.Make(first).Clone().get_value() is first


def test_the_system_refuses_bad_construction():
    with pytest.raises(ValueError, match="distinct, non-empty camera names"):
        mut.PerceivedOccupancy(grid=GRID, cameras=["a", "a"], period=0.1)
    with pytest.raises(ValueError, match="period > 0"):
        mut.PerceivedOccupancy(grid=GRID, cameras=["a"], period=0.0)
    with pytest.raises(ValueError, match="dilation must be a finite number >= 0"):
        mut.OccupancyParams(dilation=-0.01)


def test_a_parked_free_body_is_seen_only_once_placed():
    """How a late obstacle can appear to the cameras at its time (not wired into the station yet):
    its model added without its weld (a free body), gravity off for it, parked 10 m below the
    table, then posed where the scenario welds it, between two AdvanceTo calls."""
    scenario = load_scenario("box_appears_mid_motion")
    kept, X_WPost = [], None
    for directive in scene_directives(scenario).directives:
        if directive.add_weld is not None and directive.add_weld.child.startswith("late_post::"):
            X_WPost = directive.add_weld.X_PC.GetDeterministicValue()
            continue
        kept.append(directive)

    def park(plant, robot):
        post = plant.GetModelInstanceByName("late_post")
        plant.set_gravity_enabled(post, False)
        plant.set_gravity_enabled(robot, False)  # nothing holds the arm in this diagram
        parked = RigidTransform([0.5, 1.0, -10.0])
        plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName("box_link", post), parked)

    builder = DiagramBuilder()
    scene = add_scene(builder, ModelDirectives(directives=kept), robot=scenario.robot, time_step=0.0,
                      before_finalize=park)
    rigs = cameras_mut.add_cameras(builder, scene.plant, scene.scene_graph,
                                   cameras_mut.default_camera_configs(width=WIDTH, height=HEIGHT))
    grid = workspace_grid()
    ignore = mut.scene_labels(scene.plant, scene.scene_graph, [scene.robot, "table"])
    system, _ = mut.add_perceived_occupancy(builder, rigs, grid=grid, ignore_labels=ignore, params=PARAMS, period=0.1)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    port = system.GetOutputPort("occupancy")
    simulator.AdvanceTo(0.55)
    before = port.Eval(system.GetMyContextFromRoot(context))
    assert before.time == pytest.approx(0.5) and before.cells == 0
    post = scene.plant.GetBodyByName("box_link", scene.plant.GetModelInstanceByName("late_post"))
    scene.plant.SetFreeBodyPose(scene.plant.GetMyMutableContextFromRoot(context), post, X_WPost)
    simulator.AdvanceTo(1.05)
    after = port.Eval(system.GetMyContextFromRoot(context))
    assert after.time == pytest.approx(1.0)
    truth = occupancy(grid, obstacle_shapes(*build_scene(scene_directives(scenario), robot=scenario.robot),
                                            models=["late_post"]))
    assert mut.compare_occupancy(after.mask, truth, grid).missed == 0
