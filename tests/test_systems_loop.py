"""The whole loop on the default scene, headless, and its command line."""

import base64
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from _execution_checks import recompute_execution, sampled_clearances
from _systems_support import brisk, brisk_file, check_screenshot, save_default_demonstrations
from fml_drake.systems.runs import loop as mut


@pytest.fixture(scope="module")
def default_loop(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    return out, mut.run_loop("default", out_dir=out)


def test_default_loop_reaches_a_goal_no_demonstration_ends_at(default_loop):
    out, result = default_loop
    summary = result.summary
    assert summary["status"] == "reached" and summary["reached"] and summary["collision_free"]
    goal = np.asarray(summary["goal"])
    ends = np.asarray(summary["demonstrations"]["ends"])
    assert summary["demonstrations"]["count"] == 3
    assert np.min(np.linalg.norm(ends - goal, axis=1)) > 0.03
    assert summary["demonstrations"]["min_clearance_while_teaching_m"] > 0.005  # the taught arm touched nothing
    # the configuration the run used: the scenario's learner block as an FmlConfig, the workspace
    from fml_drake.systems.scenario.schema import load_scenario

    assert summary["parameters"]["learner"] == load_scenario("default").learner.to_dict()
    assert summary["parameters"]["workspace"] == {"grid_shape": [150, 150, 150], "resolution_m": 0.01,
                                                  "eq7_margin": "core", "obstacle_aoi_cells": 5.0}
    execution = summary["execution"]
    # targets of the loop: tool tracking within 2 mm, the goal within 1 mm, every step collision-free;
    # on the errors and clearances recomputed here from the run's logged joints, which the summary reports
    recomputed = recompute_execution(result.workcell, result.run.execution, goal)
    assert recomputed.tracking_error_max <= 2e-3
    assert recomputed.goal_error <= 1e-3 and recomputed.final_error <= 1e-3
    _, clearances = sampled_clearances(result.workcell.scenario, result.run.execution)
    assert clearances.min() > 0.0
    for key, value in (("tracking_error_max_mm", recomputed.tracking_error_max), ("goal_error_mm", recomputed.goal_error),
                       ("final_error_mm", recomputed.final_error)):
        assert execution[key] == pytest.approx(value * 1000, rel=0, abs=1e-9), key
    assert execution["min_clearance_m"] == pytest.approx(clearances.min(), rel=0, abs=1e-9)
    assert execution["collision_free_every_step"] and execution["steps_checked"] > 5000
    (plan,) = summary["plans"]
    assert plan["check"]["code"] == "free" and plan["released_at_s"] > plan["check"]["time_s"]
    assert summary["replans"] == [] and summary["late_obstacles"] == []
    assert 0.0 <= summary["kappa"] <= 1.0 and summary["auto_learned"] == (summary["kappa"] < 0.6)
    assert summary["rollout_error_rad"] < 1e-9
    for stage in ("scene", "reach", "teach", "learn", "plan_check_execute", "auto_learn", "playback", "total"):
        assert summary["wall_time_s"][stage] >= 0.0
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary))


def test_recorded_demonstrations_load_back(default_loop):
    from fml_drake.systems.teaching.demonstrations import load_demonstrations

    out, result = default_loop
    loaded = load_demonstrations(out / "demonstrations.csv")
    assert [len(p) for p in loaded.paths] == result.summary["demonstrations"]["points"]
    np.testing.assert_allclose(loaded.in_world()[0][-1], result.summary["demonstrations"]["ends"][0], atol=1e-8)


def _meshcat_commands(html: str) -> bytes:
    blobs = re.findall(r"data:application/octet-[a-z]+;base64,([A-Za-z0-9+/=]+)", html)
    return b"".join(base64.b64decode(blob) for blob in blobs)


def test_html_file_contains_the_animation(default_loop):
    out, _ = default_loop
    commands = _meshcat_commands((out / "loop.html").read_text())
    # the recording arrives as a msgpack "set_animation" command with keyframe tracks
    assert b"set_animation" in commands and b"animations" in commands
    assert commands.count(b"tracks") >= 7  # one per moving link at least
    assert b"planned_path" in commands


def test_html_opens_framed_on_the_scene_with_marks_and_a_legend(default_loop):
    from fml_drake.style import COLOURS

    out, _ = default_loop
    page = (out / "loop.html").read_text()
    commands = _meshcat_commands(page)
    assert "<title>fml-drake loop: scenario 'default'</title>" in page
    assert 'id="fml-legend"' in page and "planned path" in page and "demonstrations" in page
    for name in (b"markers/start", b"markers/goal", b"paths/demonstration_0", b"paths/planned_path"):
        assert name in commands
    assert b"/Cameras/default/rotated" in commands and b"top_color" in commands
    assert set(COLOURS) >= {"demonstrations", "planned", "rejected", "executed", "start", "goal"}


@pytest.mark.slow
def test_html_screenshot_shows_the_scene_large_with_start_goal_and_paths(default_loop):
    out, _ = default_loop
    result = check_screenshot(out / "loop.html")
    # the manufacturer's UR3 drawn large: its grey body and steel-blue caps (11 % of the frame when
    # measured; the table, the box, the paths and the white background have other colours)
    assert result["arm_fraction"] >= 0.05 and result["arm_caps"] >= 2000, result


@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun command line is not installed")
def test_rrd_passes_rerun_verify(default_loop, tmp_path):
    out, _ = default_loop
    environment = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path))  # a private config: analytics off
    subprocess.run(["rerun", "analytics", "disable"], env=environment, check=True, capture_output=True)
    result = subprocess.run(["rerun", "rrd", "verify", str(out / "loop.rrd")], env=environment,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def _rrd_printed(path, config_home) -> str:
    """What ``rerun rrd print`` says of a recording (analytics off, in a private config)."""
    environment = dict(os.environ, XDG_CONFIG_HOME=str(config_home))
    subprocess.run(["rerun", "analytics", "disable"], env=environment, check=True, capture_output=True)
    return subprocess.run(["rerun", "rrd", "print", str(path)], env=environment, capture_output=True, text=True,
                          check=True).stdout


@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun command line is not installed")
def test_rrd_opens_on_a_blueprint_framed_on_the_scene_beside_the_joints(default_loop, tmp_path):
    out, result = default_loop
    printed = _rrd_printed(out / "loop.rrd", tmp_path)
    assert "EyeControls3D:position" in printed and "EyeControls3D:look_target" in printed
    assert printed.count("ViewBlueprint:space_origin") == 3  # the scene, the joints, the velocity slice
    assert "ViewportBlueprint:root_container" in printed


@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun command line is not installed")
def test_rrd_draws_the_arms_own_meshes_moving_with_it(default_loop, tmp_path):
    import re
    import xml.etree.ElementTree as ET

    from fml_drake.models import find_resource

    out, _ = default_loop
    printed = _rrd_printed(out / "loop.rrd", tmp_path)
    visuals = [m.get("filename") for m in ET.parse(find_resource("ur3.urdf")).getroot().iter("mesh")
               if "/visual/" in m.get("filename")]
    meshes = re.findall(r"/world/arm_meshes/body_(\d+)/mesh_\d+ - data columns: \[.*Mesh3D:vertex_positions", printed)
    assert len(meshes) == len(visuals) == 17  # every visual OBJ of the manufacturer's UR3, once
    assert set(map(int, meshes)) == set(range(7))  # base to wrist 3
    moved = re.findall(r"with (\d+) rows .* - /world/arm_meshes/body_(\d+) - data columns: \[Transform3D", printed)
    assert {int(body) for _, body in moved} == set(range(7)) and len({rows for rows, _ in moved}) == 1


def test_arm_meshes_sit_on_their_bodies():
    from pydrake.systems.framework import DiagramBuilder

    from fml_drake.systems.playback.replay import arm_meshes
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import add_scene, scene_directives

    scene = add_scene(DiagramBuilder(), scene_directives(load_scenario("default")))
    meshes = arm_meshes(scene)
    assert len(meshes) == 17 and {m.body for m in meshes} == set(range(7))
    for mesh in meshes:  # in the body's own frame (world points lie a metre and more away): near its joint
        assert mesh.triangles.max() < len(mesh.vertices) and np.linalg.norm(mesh.vertices, axis=1).max() < 0.4
        assert np.all((0 <= mesh.rgba) & (mesh.rgba <= 1))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return save_default_demonstrations(tmp_path_factory.mktemp("recorded") / "demonstrations.csv")


def test_command_line_runs_and_prints_the_summary(tmp_path, capsys, recorded):
    from fml_drake.cli import main

    scenario = brisk_file(tmp_path / "brisk.scenario.yaml")  # the default scene and task, faster motions
    code = main(["loop", "--scenario", str(scenario), "--out", str(tmp_path / "cli"), "--resolution", "0.03",
                 "--demonstrations", str(recorded), "--no-html", "--no-rrd"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "tracking error max" in captured.out and "wall time" in captured.out
    # stderr: the long stages' progress, a line as each starts and a summary as it ends; nothing from Drake
    assert "learning them with FML on the 50x50x50 grid" in captured.err and "  learned in" in captured.err
    assert "  read 3 demonstrations" in captured.err and "  reached: 1 plan(s), a " in captured.err
    assert "INFO" not in captured.err and "Traceback" not in captured.err
    assert json.loads((tmp_path / "cli" / "summary.json").read_text())["reached"]


@pytest.mark.parametrize("arguments, message", [
    (["--goal", "2.0", "0.5", "0.5"], "outside the workspace"),
    (["--scenario", "no_such_scene"], "unknown scenario 'no_such_scene'"),
    (["--demonstrations", "no_such_file.csv"], "no_such_file.csv"),
])
def test_command_line_rejects_bad_input_on_stderr_leaving_no_folder(tmp_path, capsys, arguments, message):
    from fml_drake.cli import main

    out = tmp_path / "rejected"
    assert main(["loop", "--out", str(out), "--no-html", "--no-rrd"] + arguments) == 2
    captured = capsys.readouterr()
    assert message in captured.err and captured.out == ""
    assert "Traceback" not in captured.err
    assert not out.exists()


def test_an_unreachable_goal_fails_before_teaching_and_says_why(tmp_path, capsys):
    from fml_drake.cli import main

    out = tmp_path / "far"
    assert main(["loop", "--goal", "1.4", "0.1", "1.4", "--out", str(out), "--no-html", "--no-rrd"]) == 2
    captured = capsys.readouterr()
    assert "out of the arm's reach" in captured.err and "Traceback" not in captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "goal_out_of_reach" and not summary["reached"]
    assert "out of the arm's reach" in summary["reason"] and summary["plans"] == []
    assert "teach" not in summary["wall_time_s"] and not (out / "demonstrations.csv").exists()


def test_a_goal_within_reach_but_at_the_edge_is_tried_with_a_tilted_tool():
    from fml_drake.systems.station.kinematics import REACH_TILTS, GoalOutOfReach, arm_reach, check_reach
    from fml_drake.systems.station.diagram import make_workcell

    workcell = make_workcell("default", resolution=0.05)
    controller, q_home = workcell.controller, workcell.scene.q_home
    shoulder, radius = arm_reach(controller)
    assert 0.5 < radius < 0.8  # the UR3: 0.24 + 0.21 m of links, the wrist and the 4 cm tool
    reach = check_reach(controller, q_home, workcell.scenario.task.goal)
    assert reach.tilt == 0.0 and reach.R_WE_goal is None  # the default goal: tool pointing down
    with pytest.raises(GoalOutOfReach, match="0.70 m from the shoulder"):
        check_reach(controller, q_home, shoulder + [0.0, 0.0, 0.70])
    # 57 cm from the shoulder, level with it: the tool pointing down does not get there, a tilted one does
    edge = shoulder + 0.57 * np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0)
    reach = check_reach(controller, q_home, edge)
    assert reach.tilt > 0.0 and reach.R_WE_goal is not None
    smaller = [t for t in REACH_TILTS if t < reach.tilt]
    with pytest.raises(GoalOutOfReach, match="no joint configuration found"):
        check_reach(controller, q_home, edge, tilts=smaller)
    # the configuration found puts the tool at the goal turned by that tilt from the held
    # orientation, in the orientation it reports (forward kinematics here)
    X_WE = controller.X_WE(reach.q_goal)
    np.testing.assert_allclose(X_WE.translation(), edge, atol=2e-4)
    held = controller.X_WE(q_home).rotation()
    assert held.InvertAndCompose(X_WE.rotation()).ToAngleAxis().angle() == pytest.approx(reach.tilt, abs=1e-4)
    assert X_WE.rotation().InvertAndCompose(reach.R_WE_goal).ToAngleAxis().angle() < 1e-9


def test_loop_uses_demonstrations_recorded_elsewhere_and_runs_without_meshcat(tmp_path, monkeypatch, recorded):
    from fml_drake.systems.teaching.demonstrations import Demonstrations, load_demonstrations, save_demonstrations

    loaded = load_demonstrations(recorded)
    # as a real arm's log would come: base frame, no base pose, no times
    stripped = save_demonstrations(tmp_path / "arm_log.csv", Demonstrations(paths=loaded.paths, frame="base"))
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")  # Meshcat switched off: the rest is still written
    replay = mut.run_loop(brisk("default"), out_dir=tmp_path / "replay", resolution=0.03, rrd=False,
                          demonstrations_file=stripped).summary
    assert replay["reached"]
    assert "html" not in replay["files"] and "Meshcat has been disabled" in replay["html_skipped"]
    assert replay["demonstrations"]["points"] == [len(p) for p in loaded.paths]
    np.testing.assert_allclose(replay["demonstrations"]["ends"], [p[-1] for p in loaded.in_world()], atol=1e-8)
    assert replay["demonstrations"]["min_clearance_while_teaching_m"] is None
    assert replay["execution"]["goal_error_mm"] <= 1.0


def test_a_goal_inside_an_obstacle_is_reported_not_executed(tmp_path, recorded):
    summary = mut.run_loop(brisk("default"), goal=[0.30, 1.10, 0.90], out_dir=tmp_path, resolution=0.03, html=False,
                           rrd=False, demonstrations_file=recorded).summary
    assert summary["status"] == "no_plan" and not summary["reached"]
    assert "goal" in summary["reason"] and "obstacle" in summary["reason"]
    assert json.loads((tmp_path / "summary.json").read_text())["reason"] == summary["reason"]
    # the plan that failed is timed, not dropped
    assert summary["plans"] == [] and len(summary["failed_plan_wall_time_s"]) == 1
    assert summary["failed_plan_wall_time_s"][0] > 0


def _stuck_after_half(rollout):
    """The same rollout with differential IK stuck half-way (its joints frozen)."""
    import dataclasses

    half = len(rollout.q) // 2
    q, tool = rollout.q.copy(), rollout.tool_W.copy()
    q[half:], tool[half:] = q[half], tool[half]
    return dataclasses.replace(rollout, q=q, tool_W=tool)


@pytest.mark.parametrize("stuck_calls", [1, 99])
def test_a_joint_path_that_strays_from_the_planned_path_is_not_released(tmp_path, monkeypatch, stuck_calls, recorded):
    from fml_drake.systems.check.whole_arm import WholeArmCheck
    from fml_drake.systems.planner.system import ReplanPolicy

    real, calls = WholeArmCheck.rollout, []

    def stuck(self, *args, **kwargs):
        rollout = real(self, *args, **kwargs)
        calls.append(rollout)
        return _stuck_after_half(rollout) if len(calls) <= stuck_calls else rollout

    monkeypatch.setattr(WholeArmCheck, "rollout", stuck)
    result = mut.run_loop(brisk("default"), out_dir=tmp_path, resolution=0.03, html=False, rrd=False,
                          demonstrations_file=recorded, policy=ReplanPolicy(max_replans=2))
    summary = result.summary
    first = summary["plans"][0]
    assert first["check"]["code"] == "ik_strays" and first["released_at_s"] is None
    assert first["check"]["ik_error_mm"] > 1000 * ReplanPolicy().max_ik_deviation
    if stuck_calls == 1:
        # the stuck plan was replaced by one the arm followed, and only that one ran
        assert summary["reached"] and [r["code"] for r in summary["replans"]] == ["ik_strays"]
        assert summary["plans"][-1]["check"]["code"] == "free" and summary["plans"][-1]["released_at_s"] is not None
        assert summary["execution"]["goal_error_mm"] <= 1.0
    else:
        assert summary["status"] == "ik_strays" and len(summary["plans"]) == 3  # the first plan and 2 replans
        assert "differential IK did not follow the planned tool path" in summary["reason"]
        assert "not resolved after 2 replans" in summary["reason"]


def test_command_line_defaults_are_the_functions_own():
    import argparse
    import inspect

    from fml_drake.systems.planner.system import ReplanPolicy

    parser = argparse.ArgumentParser()
    mut.add_arguments(parser)
    args = parser.parse_args([])
    signature = inspect.signature(mut.run_loop).parameters
    assert (args.scenario, args.out, args.goal, args.resolution) == (
        signature["scenario"].default, signature["out_dir"].default, signature["goal"].default,
        signature["resolution"].default)
    policy = ReplanPolicy()
    assert (args.max_replans, args.region_radius, args.max_ik_deviation) == (
        policy.max_replans, policy.region_radius, policy.max_ik_deviation)


def test_arm_chain_runs_from_the_base_to_the_tool_tip():
    from fml_drake.systems.playback.replay import arm_chain
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import build_scene, scene_directives

    _, scene = build_scene(scene_directives(load_scenario("default")))
    times = np.arange(0.0, 1.0, 0.01)
    q = scene.q_home + np.outer(times, [0.5, -0.2, 0.3, 0.0, 0.4, 0.1])
    sampled, points = arm_chain(scene, times, q, period=0.05)
    np.testing.assert_allclose(sampled, times[::5])
    assert points.shape[0] == len(sampled) and points.shape[2] == 3
    np.testing.assert_allclose(points[-1, -1], scene.X_WE(q[-5]).translation(), atol=1e-12)
    np.testing.assert_allclose(points[0, 0], scene.X_WB.translation(), atol=1e-12)


@pytest.mark.slow
def test_command_line_box_appears_mid_motion(tmp_path, capsys):
    """`fml-drake loop --scenario box_appears_mid_motion`: the post avoided online, in summary.json."""
    from fml_drake.cli import main

    assert main(["loop", "--scenario", "box_appears_mid_motion", "--out", str(tmp_path), "--no-rrd"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["late_obstacles"] == [{"model": "late_post", "appears_at_s": 1.0}]
    assert any(r["code"] == "obstacle_appeared" and r["time_s"] > 1.0 for r in summary["replans"])
    execution = summary["execution"]
    assert execution["collision_free_every_step"] and execution["goal_error_mm"] <= 1.0
    assert execution["min_clearance_after_appearance_m"]["late_post"] > 0.0
    assert "replan at" in capsys.readouterr().out
    # the recording shows the post from its appearance on: a visibility track on its meshcat path
    commands = _meshcat_commands((tmp_path / "loop.html").read_text())
    assert b"/drake/visualizer/late_post" in commands and b".visible" in commands
    # the cells the cameras saw, from the time they were first seen (perceived: the shipped setting)
    assert b"/drake/perceived/0" in commands
    assert summary["perceived"]["first_seen_s"] == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["empty", "static_box", "box_added_later", "segregated_data", "incorrect_data",
                                      "pour"])
def test_loop_runs_on_every_shipped_scenario(scenario, tmp_path):
    summary = mut.run_loop(scenario, out_dir=tmp_path, html=False, rrd=False).summary
    assert summary["reached"], summary["reason"]
    assert summary["execution"]["goal_error_mm"] <= 1.0
    assert summary["execution"]["tracking_error_max_mm"] <= 2.0
