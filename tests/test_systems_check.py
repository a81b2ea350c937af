"""The whole-arm check and what the loop does with a colliding plan."""

import numpy as np
import pytest

from fml_drake.models import scenario_path
from fml_drake.systems import check as mut
from fml_drake.systems.scene import make_collision_checker, workspace_grid


def scenario_with_box(tmp_path, name, centre, box="box_05x05x05", half_height=0.025):
    """The default scene plus one box (known at teaching time) centred at ``centre``."""
    text = scenario_path("default").read_text() + f"""- add_model:
    name: blocker
    file: package://fml_drake_models/{box}.sdf
- add_weld:
    parent: world
    child: blocker::box_link
    X_PC:
      translation: [{centre[0]}, {centre[1]}, {centre[2] - half_height}]
"""
    path = tmp_path / f"{name}.dmd.yaml"
    path.write_text(text)
    return path


def test_edges_between_free_configurations_are_checked(tmp_path):
    from fml_drake.systems.scene import build_scene

    _, scene = build_scene("default")
    context = scene.plant.CreateDefaultContext()
    p_W = scene.plant.GetBodyByName("forearm_link").body_frame().CalcPoseInWorld(context).multiply([-0.10, 0, 0.0273])
    checker, _ = make_collision_checker(scenario_with_box(tmp_path, "forearm", p_W))
    # the elbow swung 0.9 rad either way moves the forearm clear of the box
    q_left, q_right = scene.q_home + [0, 0, 0.9, 0, 0, 0], scene.q_home - [0, 0, 0.9, 0, 0, 0]
    assert not checker.CheckConfigCollisionFree(scene.q_home)
    result = mut.check_joint_path(checker, [q_left, q_right])
    # both ends are free; only the sweep between them passes the forearm through the box
    assert result.colliding_configurations.size == 0
    np.testing.assert_array_equal(result.colliding_edges, [0])
    assert not result.collision_free and not result.goal_collides
    assert mut.check_joint_path(checker, [q_left, q_left + [0, 0, 0.1, 0, 0, 0]]).collision_free
    with pytest.raises(ValueError, match="q_path must have shape"):
        mut.check_joint_path(checker, np.zeros((3, 5)))


def test_colliding_region_is_a_ball_around_each_tool_position():
    grid = workspace_grid(0.01)
    region = mut.colliding_region(grid, [[0.5, 0.5, 0.5], [0.9, 0.9, 0.9]], 0.05)
    expected = 2 * 4 / 3 * np.pi * 0.05 ** 3 / 0.01 ** 3
    assert abs(region.sum() - expected) / expected < 0.1  # cell-centre counting of a 5-cell ball
    assert region[50, 50, 50] and not region[50, 50, 56]


def test_colliding_region_never_walls_in_a_free_goal():
    from scipy.ndimage import label

    grid = workspace_grid(0.01)
    goal = np.array([0.505, 0.505, 0.505])
    # the arm collided with the tool 2 cm before the goal (the goal configuration itself is free)
    colliding = goal + np.array([[-0.02, 0.0, 0.0], [-0.04, 0.0, 0.0], [-0.06, 0.0, 0.0], [-0.10, 0.0, 0.0]])

    def goal_reachable(region):
        components, _ = label(~region)
        cell = tuple(grid.cell_of(goal)[0])
        return components[cell] != 0 and components[cell] == components[0, 0, 0]

    # cutting a free ball out of full 6 cm balls leaves the goal a sealed pocket
    carved = mut.colliding_region(grid, colliding, 0.06) & ~mut.colliding_region(grid, goal, 0.03)
    assert not carved[tuple(grid.cell_of(goal)[0])] and not goal_reachable(carved)
    region = mut.colliding_region(grid, colliding, 0.06, keep_free=[goal], keep_free_radius=0.03)
    assert goal_reachable(region)
    centres = grid.lower + (np.argwhere(region) + 0.5) * grid.resolution
    assert np.min(np.linalg.norm(centres - goal, axis=1)) > 0.03
    # far from the goal the region is the full ball
    far = colliding[-1]
    assert region[tuple(grid.cell_of(far + [0, 0.045, 0])[0])]


def _first_and_last(summary, details):
    first, last = details["motions"][0], details["motions"][-1]
    return summary["attempts"][0], summary["attempts"][-1], first, last


def test_a_plan_whose_goal_configuration_collides_is_not_executed(tmp_path):
    """A small box where the forearm rests at the goal: the tool-point planner cannot see it."""
    from fml_drake.systems.loop import load_task, run_loop

    box_centre = np.array([0.4654, 1.2119, 1.1125])
    scenario = scenario_with_box(tmp_path, "goal_blocked", box_centre)
    summary, details = run_loop(scenario, out_dir=tmp_path / "out", resolution=0.02, html=False, rrd=False,
                                task=load_task("default"), return_details=True)
    first_attempt, last_attempt, first, last = _first_and_last(summary, details)
    # the first plan: its tool path stays far from the box, yet the arm collides at the goal
    assert np.min(np.linalg.norm(first.waypoints - box_centre, axis=1)) > 0.2
    assert first_attempt["goal_configuration_collides"] and not first_attempt["collision_free"]
    assert "forearm_link - blocker::box_link" in first_attempt["first_collision"]
    checker, _ = make_collision_checker(scenario)
    assert not checker.CheckConfigCollisionFree(first.q[-1])
    # the replan turns the tool at the goal; that joint path is free and is the one executed
    assert summary["replans"] >= 1 and "tool tilted" in first_attempt["repair"]
    assert last_attempt["collision_free"] and details["executed_motion"] is last
    assert mut.check_joint_path(checker, last.q).collision_free
    assert summary["executed"]
    execution = details["execution"]
    assert not np.array_equal(execution.q_desired[-1], first.q[-1])
    assert np.all(checker.CheckConfigsCollisionFree(list(execution.q)))
    assert execution.goal_error < 5e-3


def test_a_colliding_path_is_replanned_around_the_colliding_region(tmp_path):
    """A box overhead that the wrist, not the tool, runs into half-way."""
    from fml_drake.systems.loop import load_task, run_loop

    box_centre = np.array([0.2559, 1.129, 1.2469])
    scenario = scenario_with_box(tmp_path, "overhead", box_centre)
    summary, details = run_loop(scenario, out_dir=tmp_path / "out", resolution=0.02, html=False, rrd=False,
                                task=load_task("default"), return_details=True)
    first_attempt, last_attempt, first, last = _first_and_last(summary, details)
    assert not first_attempt["collision_free"] and not first_attempt["goal_configuration_collides"]
    assert "wrist" in first_attempt["first_collision"] and "blocker::box_link" in first_attempt["first_collision"]
    # the tool itself never came near: only the whole-arm check could catch this
    assert np.min(np.linalg.norm(first.waypoints - box_centre, axis=1)) > 0.1
    grid = details["grid"]
    cells = tuple(grid.cell_of(first.waypoints).T)
    assert not details["learner"].obstacles[cells].any() or summary["replans"] > 0
    checker, _ = make_collision_checker(scenario)
    assert not mut.check_joint_path(checker, first.q).collision_free
    # the replanned path differs, is collision-free, and is what ran
    assert summary["replans"] >= 1 and last_attempt["collision_free"]
    assert not np.array_equal(first.waypoints.shape, last.waypoints.shape) or np.abs(first.waypoints - last.waypoints).max() > 0.01
    assert mut.check_joint_path(checker, last.q).collision_free
    assert summary["executed"] and details["execution"].goal_error < 5e-3


def test_distance_to_polyline():
    polyline = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], dtype=float)
    points = np.array([[0.5, 0.2, 0], [2, 0, 0], [1.1, 0.5, 0.3], [-1, 0, 0]])
    np.testing.assert_allclose(mut.distance_to_polyline(points, polyline), [0.2, 1.0, np.hypot(0.1, 0.3), 1.0])


def test_a_colliding_start_is_reported(tmp_path):
    from fml_drake.systems.loop import load_task, run_loop
    from fml_drake.systems.scene import build_scene

    _, scene = build_scene("default")
    context = scene.plant.CreateDefaultContext()
    p_W = scene.plant.GetBodyByName("forearm_link").body_frame().CalcPoseInWorld(context).multiply([-0.10, 0, 0.0273])
    path = scenario_with_box(tmp_path, "late_blocked", p_W)
    # the box appears after teaching (late_ prefix), right where the forearm rests at home
    path.write_text(path.read_text().replace("blocker", "late_blocker"))
    summary = run_loop(path, out_dir=tmp_path / "out", resolution=0.03, html=False, rrd=False,
                       task=load_task("default"))
    assert not summary["executed"] and summary["attempts"] == []
    assert "start configuration collides (forearm_link - late_blocker::box_link" in summary["reason"]
