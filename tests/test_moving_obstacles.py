"""Moving obstacles: the scenario timeline, the plant that moves the body, perception that forgets,
the check's world that drops boxes, and scoring against the body's true pose."""

import dataclasses

import numpy as np
import pytest

from fml_drake.grid import Grid
from fml_drake.systems.perception import occupancy as mut
from fml_drake.systems.perception.occupancy import PerceivedMap

BOX_SLIDES = "box_slides_across"


# -- the timeline ----------------------------------------------------------------------------------
def test_the_timeline_runs_through_the_waypoints_at_the_speed_and_stops_at_the_last():
    from pydrake.math import RigidTransform, RollPitchYaw
    from fml_drake.systems.scenario.schema import MovingObstacle
    from fml_drake.systems.station.moving import MovingTimeline

    X0 = RigidTransform(RollPitchYaw(0, 0, 0.3), [0.4, 1.0, 0.8])
    obstacle = MovingObstacle(model="late_box", appears_at=2.0, waypoints=np.array([[0.4, 1.3, 0.8], [0.0, 1.3, 0.8]]),
                              speed=0.1)
    dut = MovingTimeline.of(obstacle, "box_link", X0)
    np.testing.assert_allclose(dut.times, [2.0, 5.0, 9.0])  # 0.3 m then 0.4 m at 0.1 m/s
    assert np.all(np.isnan(dut.position_at(1.9)))
    assert dut.pose_at(1.9) is None and dut.segment_at(1.9) is None
    np.testing.assert_allclose(dut.position_at(3.5), [0.4, 1.15, 0.8], atol=1e-12)
    np.testing.assert_allclose(dut.position_at(7.0), [0.2, 1.3, 0.8], atol=1e-12)
    np.testing.assert_allclose(dut.position_at(20.0), [0.0, 1.3, 0.8], atol=1e-12)
    np.testing.assert_allclose(dut.velocity_at(2.0), [0, 0.1, 0], atol=1e-12)
    np.testing.assert_allclose(dut.velocity_at(5.0), [-0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(dut.velocity_at(9.0), 0.0)
    np.testing.assert_allclose(dut.pose_at(7.0).rotation().matrix(), X0.rotation().matrix(), atol=1e-12)
    assert dut.event_times == (2.0, 5.0, 9.0)


def _scenario_text():
    from fml_drake.models import scenario_path

    return scenario_path(BOX_SLIDES).read_text()


@pytest.mark.parametrize("old, new, match", [
    ("model: late_post\n    appears_at: 1.0\n    waypoints", "model: late_nothing\n    appears_at: 1.0\n    waypoints",
     r"task.moving_obstacles\[0\].model names 'late_nothing'"),
    ("speed: 0.04", "speed: -1.0", r"task.moving_obstacles\[0\].speed must be a finite speed > 0"),
    ("waypoints: [[0.02, 1.22, 0.802]]", "waypoints: [[0.02, 1.22]]", r"task.moving_obstacles\[0\].waypoints must be"),
    ("appears_at: 1.0\n    waypoints", "appears_at: -1.0\n    waypoints", r"task.moving_obstacles\[0\].appears_at must"),
    ("late_obstacles: perceived", "late_obstacles: announced", "moving_obstacles need perception.late_obstacles"),
])
def test_a_bad_moving_obstacle_is_refused_at_load_naming_the_file_and_the_field(tmp_path, old, new, match):
    from fml_drake.systems.scenario.schema import load_scenario

    text = _scenario_text()
    assert old in text
    path = tmp_path / "mine.scenario.yaml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ValueError, match="mine.scenario.yaml: .*" + match):
        load_scenario(path)


def test_a_moving_obstacle_listed_twice_is_refused(tmp_path):
    from fml_drake.systems.scenario.schema import load_scenario

    text = _scenario_text().replace("  moving_obstacles:\n", "  late_obstacles:\n  - {model: late_post, appears_at: 0.5}\n"
                                                           "  moving_obstacles:\n")
    path = tmp_path / "twice.scenario.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"twice.scenario.yaml: task.moving_obstacles\[0\].model: 'late_post' is "
                                         "listed more than once"):
        load_scenario(path)


def test_the_plant_moves_the_body_along_its_timeline():
    """The station's own way of moving a body (a free body, gravity off; pose and spatial velocity
    set at each segment's start): its pose at given times is the timeline's."""
    from pydrake.multibody.parsing import ModelDirectives
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from fml_drake.systems.scenario.schema import MovingObstacle, load_scenario
    from fml_drake.systems.scenario.scene import add_scene, scene_directives
    from fml_drake.systems.station.diagram import set_moving_body
    from fml_drake.systems.station.moving import MovingTimeline

    scenario = load_scenario(BOX_SLIDES)
    directives = ModelDirectives(directives=[d for d in scene_directives(scenario).directives
                                             if d.add_weld is None or not d.add_weld.child.startswith("late_post")])

    def no_gravity(plant, robot):
        plant.set_gravity_enabled(plant.GetModelInstanceByName("late_post"), False)

    builder = DiagramBuilder()
    scene = add_scene(builder, directives, robot=scenario.robot, time_step=0.001, before_finalize=no_gravity)
    plant = scene.plant
    scene.plant.SetDefaultPositions(scene.robot, scene.q_home)
    diagram = builder.Build()
    obstacle = MovingObstacle(model="late_post", appears_at=0.0,
                              waypoints=np.array([[0.45, 1.32, 0.802], [0.30, 1.32, 0.802]]), speed=0.05)
    from pydrake.math import RigidTransform
    timeline = MovingTimeline.of(obstacle, "box_link", RigidTransform([0.45, 1.22, 0.802]))
    body = plant.GetBodyByName("box_link", plant.GetModelInstanceByName("late_post"))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    set_moving_body(plant, plant_context, body, timeline, 0.0)
    simulator.Initialize()
    samples = {}
    for t in (0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0):
        for event in [e for e in timeline.event_times if simulator.get_context().get_time() < e <= t]:
            simulator.AdvanceTo(event)
            set_moving_body(plant, plant_context, body, timeline, event)
        simulator.AdvanceTo(t)
        samples[t] = plant.EvalBodyPoseInWorld(plant_context, body).translation()
    for t, p in samples.items():
        # within one plant step of travel (0.05 m/s x 1 ms): the velocity set at a segment's start
        # moves the body from the step after; the pose set at each segment's end removes the lag
        np.testing.assert_allclose(p, timeline.position_at(t), atol=0.05 * 0.001 + 1e-9, err_msg=f"t = {t}")
    np.testing.assert_allclose(samples[6.0], [0.30, 1.32, 0.802], atol=1e-6)  # at rest at the last waypoint


# -- forgetting ------------------------------------------------------------------------------------
def _camera():
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    info = CameraInfo(80, 60, np.radians(60.0))
    X_WD = RigidTransform([0.25, 0.25, -0.5])  # looking along +z of W (the camera's z is W's)
    return info, X_WD


def _wall_cloud(info, X_WD, depth):
    """The pixel-order point cloud (W) of a wall at ``depth`` m in front of the camera; ``depth``
    may be an array (height, width) per pixel (+inf: nothing returned)."""
    u, v = np.meshgrid(np.arange(info.width()), np.arange(info.height()))
    depth = np.broadcast_to(np.asarray(depth, dtype=float), u.shape)
    with np.errstate(invalid="ignore"):
        x = (u - info.center_x()) * depth / info.focal_x()
        y = (v - info.center_y()) * depth / info.focal_y()
    in_camera = np.stack([x, y, depth], axis=-1).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        points = in_camera @ X_WD.rotation().matrix().T + X_WD.translation()
    flat = depth.reshape(-1)
    bad = ~np.isfinite(flat)
    points[bad] = np.where(np.isnan(flat[bad]), np.nan, np.inf)[:, None]
    return points


def test_a_camera_sees_past_a_cell_in_front_of_the_wall_and_not_one_behind_it_or_out_of_view():
    info, X_WD = _camera()
    grid = Grid([0, 0, 0], [1.0, 1.0, 1.0], 0.01)
    centre = np.ravel_multi_index((25, 25, 20), grid.shape)  # z 0.205: 0.705 m ahead
    behind = np.ravel_multi_index((25, 25, 45), grid.shape)  # z 0.455: 0.955 m ahead
    aside = np.ravel_multi_index((99, 25, 0), grid.shape)  # x 0.995, z 0.005: outside the image
    cells = np.array([centre, behind, aside])
    wall = _wall_cloud(info, X_WD, 0.9)
    np.testing.assert_array_equal(mut.freed_cells(cells, grid, wall, info, X_WD, 0.025), [True, False, False])
    # the margin: a wall 2 cm behind the centre does not free it at a 2.5 cm margin
    near = _wall_cloud(info, X_WD, 0.725)
    assert not mut.freed_cells(cells[:1], grid, near, info, X_WD, 0.025)[0]
    # no return (+inf) sees past; an invalid pixel (NaN) cannot tell
    assert mut.freed_cells(cells[:1], grid, _wall_cloud(info, X_WD, np.inf), info, X_WD, 0.025)[0]
    assert not mut.freed_cells(cells[:1], grid, _wall_cloud(info, X_WD, np.nan), info, X_WD, 0.025)[0]
    # where the pixel sees the known scene (the table under a cell), past the centre is enough
    known = np.ones(info.width() * info.height(), dtype=bool)
    assert mut.freed_cells(cells[:1], grid, near, info, X_WD, 0.025, known=known)[0]
    nearer = _wall_cloud(info, X_WD, 0.70)  # known geometry in front of the centre hides it
    assert not mut.freed_cells(cells[:1], grid, nearer, info, X_WD, 0.025, known=known)[0]


def test_a_forgetting_map_drops_what_is_seen_past_keeps_what_is_hidden_and_changes_its_version():
    shape = (4, 4, 4)
    cells = np.zeros(shape, dtype=bool)
    cells[1, 1, 1] = cells[2, 2, 2] = True
    first = PerceivedMap(mask=cells, time=0.0, seen=np.zeros(shape, dtype=bool)).followed_by(
        PerceivedMap(mask=cells, time=0.0))
    now = np.zeros(shape, dtype=bool)
    now[3, 3, 3] = True
    later = first.followed_by(PerceivedMap(mask=now, time=0.5))
    freed = np.zeros(shape, dtype=bool)
    freed[1, 1, 1] = freed[3, 3, 3] = True  # (3, 3, 3) is in this frame: it stays whatever
    dut = later.forgetting(freed)
    assert not dut.seen[1, 1, 1] and dut.seen[2, 2, 2] and dut.seen[3, 3, 3]
    assert (first.version, later.version, dut.version) == (1, 2, 3)
    assert dut.forgotten[0][0] == 0.5 and dut.forgotten[0][1].tolist() == [np.ravel_multi_index((1, 1, 1), shape)]
    assert dut.forgetting(freed) is dut  # nothing more to drop: the same map
    assert dut.followed_by(PerceivedMap(mask=now, time=0.6)).forgotten == dut.forgotten


def test_the_system_forgets_only_when_asked_and_only_what_a_camera_sees_past():
    """Two updates of a PerceivedOccupancy fed by hand: a box seen, then the wall behind where
    it was; the forgetting system drops the box's cells, the remembering one keeps them; a
    second camera that sees nothing there (an empty cloud out of view) changes nothing."""
    from pydrake.common.value import AbstractValue
    from pydrake.perception import BaseField, Fields, PointCloud
    from pydrake.systems.sensors import ImageLabel16I

    info, X_WD = _camera()
    grid = Grid([0, 0, 0], [0.5, 0.5, 0.5], 0.01)
    depth = np.full((info.height(), info.width()), 0.9)
    with_box = depth.copy()
    with_box[27:33, 37:43] = 0.7  # a patch about 4 cm wide at 0.7 m, round the optical axis
    params = mut.OccupancyParams(dilation=0.0)

    def feed(system, context, depth_image):
        points = _wall_cloud(info, X_WD, depth_image)
        cloud = PointCloud(len(points), Fields(BaseField.kXYZs))
        cloud.mutable_xyzs()[:] = points.T.astype(np.float32)
        labels = ImageLabel16I(info.width(), info.height())
        labels.mutable_data[:] = 5  # one unknown body everywhere
        system.GetInputPort("cam_point_cloud").FixValue(context, AbstractValue.Make(cloud))
        system.GetInputPort("cam_label_image").FixValue(context, AbstractValue.Make(labels))
        if system.forget is not None:
            system.GetInputPort("cam_X_WD").FixValue(context, AbstractValue.Make(X_WD))

    maps = {}
    for forget in (None, {"cam": info}):
        system = mut.PerceivedOccupancy(grid=grid, cameras=["cam"], period=0.1, params=params, forget=forget)
        context = system.CreateDefaultContext()
        feed(system, context, with_box)
        first = system.perceive(context)
        context.SetAbstractState(0, first)
        feed(system, context, depth)
        context.SetTime(0.1)
        maps[forget is not None] = (first, system.perceive(context))
    first, remembered = maps[False]
    _, forgot = maps[True]
    box = first.mask & ~remembered.mask
    assert box.sum() > 10  # the box's cells, seen in the first frame only
    assert remembered.seen[box].all() and not remembered.forgotten
    assert not forgot.seen[box].any() and forgot.version == first.version + 2 and len(forgot.forgotten) == 1
    assert np.array_equal(forgot.seen, forgot.mask)  # what is left is what this frame sees


def test_the_checks_world_drops_the_boxes_of_forgotten_cells():
    from fml_drake.systems.check.perceived import PerceivedWorld
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives, workspace_grid

    scenario = load_scenario(BOX_SLIDES)
    checker, scene = make_collision_checker(scene_directives(scenario, ()), robot=scenario.robot)
    grid = workspace_grid()
    world = PerceivedWorld(checker, grid)
    q = scene.q_home
    context = scene.plant.CreateDefaultContext()
    scene.plant.SetPositions(context, scene.robot, q)
    elbow = scene.plant.EvalBodyPoseInWorld(context, scene.plant.GetBodyByName("forearm_link")).translation()
    i, j, k = grid.cell_of(elbow)[0]
    block = np.zeros(grid.shape, dtype=bool)
    block[i - 3:i + 3, j - 3:j + 3, k - 3:k + 3] = True
    far = np.zeros(grid.shape, dtype=bool)
    far[5:8, 5:8, 5:8] = True
    seen = PerceivedMap(mask=block | far, time=0.0, seen=np.zeros(grid.shape, dtype=bool)).followed_by(
        PerceivedMap(mask=block | far, time=0.0))
    assert not world.checker_for(seen).CheckConfigCollisionFree(q)
    moved = seen.followed_by(PerceivedMap(mask=far, time=0.1)).forgetting(block)
    assert world.checker_for(moved).CheckConfigCollisionFree(q) and world.boxes == 1
    assert not world.checker_for(seen).CheckConfigCollisionFree(q)  # the earlier map again


# -- scoring against the true pose -----------------------------------------------------------------
def test_scoring_finds_the_arm_in_the_moving_body_where_it_is_and_not_where_it_was_welded():
    from pydrake.math import RigidTransform
    from fml_drake.systems.check.moving import MovingBodiesTruth
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import build_scene, scene_directives

    scenario = load_scenario(BOX_SLIDES)
    dut = MovingBodiesTruth(scenario, ["late_post"])
    _, scene = build_scene(scene_directives(scenario, ()), robot=scenario.robot)
    q = scene.q_home
    tool = scene.X_WE(q).translation()
    on_tool = RigidTransform(tool - [0, 0, 0.15])  # the post's origin is its bottom face centre
    assert dut.distances(q, {"late_post": on_tool}) < 0
    assert dut.distances(q, {"late_post": RigidTransform([0.02, 1.22, 0.802])}) > 0.05
    assert dut.distances(q, {"late_post": None}) == np.inf
    state = np.zeros((3, 13))
    state[:, 0] = 1.0
    state[:, 4:7] = [on_tool.translation(), [0.02, 1.22, 0.802], on_tool.translation()]
    velocities = np.zeros((3, len(q)))
    velocities[0, 0] = 0.5
    score = dut.score([0.0, 1.0, 2.0], np.tile(q, (3, 1)), {"late_post": state}, velocities,
                      present_from={"late_post": 0.0})
    assert score.colliding.tolist() == [True, False, True]
    assert (score.while_moving, score.while_stopped) == (1, 1)
