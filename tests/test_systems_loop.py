"""The whole loop on the default scene, headless, and its command line."""

import base64
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from fml_drake.systems import loop as mut


@pytest.fixture(scope="module")
def default_loop(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    summary, details = mut.run_loop("default", out_dir=out, return_details=True)
    return out, summary, details


def test_default_loop_reaches_a_goal_no_demonstration_ends_at(default_loop):
    out, summary, details = default_loop
    assert summary["executed"] and summary["collision_free"]
    goal = np.asarray(summary["goal"])
    ends = np.asarray(summary["demonstrations"]["ends"])
    assert summary["demonstrations"]["count"] == 3
    assert np.min(np.linalg.norm(ends - goal, axis=1)) > 0.03
    assert summary["demonstrations"]["min_clearance_while_teaching_m"] > 0.005  # the taught arm touched nothing
    assert summary["grid"]["shape"] == [150, 150, 150]
    execution = summary["execution"]
    assert execution["goal_error_mm"] < 5.0
    # targets of the loop: tool tracking within 2 mm during the motion, 1 mm at the end
    assert execution["tracking_error_max_mm"] <= 2.0
    assert execution["final_error_mm"] <= 1.0
    assert execution["min_clearance_m"] > 0.0
    assert 0.0 <= summary["kappa"] <= 1.0
    for stage in ("teach", "occupancy", "learn", "plan_ik", "check", "execute", "playback_html", "playback_rrd", "total"):
        assert summary["wall_time_s"][stage] >= 0.0
    # the whole loop is meant to take under 30 s here; allow headroom for a loaded machine
    assert summary["wall_time_s"]["total"] < 60.0
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["execution"] == execution


def test_recorded_demonstrations_load_back(default_loop):
    from fml_drake.systems.demonstrations import load_demonstrations

    out, summary, details = default_loop
    loaded = load_demonstrations(out / "demonstrations.csv")
    assert [len(p) for p in loaded.paths] == summary["demonstrations"]["points"]
    np.testing.assert_allclose(loaded.in_world()[0][-1], summary["demonstrations"]["ends"][0], atol=1e-8)


def _meshcat_commands(html: str) -> bytes:
    blobs = re.findall(r"data:application/octet-[a-z]+;base64,([A-Za-z0-9+/=]+)", html)
    return b"".join(base64.b64decode(blob) for blob in blobs)


def test_html_file_contains_the_animation(default_loop):
    out, summary, details = default_loop
    html = (out / "loop.html").read_text()
    commands = _meshcat_commands(html)
    # the recording arrives as a msgpack "set_animation" command with keyframe tracks
    assert b"set_animation" in commands and b"animations" in commands
    assert commands.count(b"tracks") >= 7  # one per moving link at least
    assert b"planned_path" in commands


@pytest.mark.skipif(shutil.which("rerun") is None, reason="the rerun command line is not installed")
def test_rrd_passes_rerun_verify(default_loop, tmp_path):
    out, summary, details = default_loop
    environment = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path))  # a private config: analytics off
    subprocess.run(["rerun", "analytics", "disable"], env=environment, check=True, capture_output=True)
    result = subprocess.run(["rerun", "rrd", "verify", str(out / "loop.rrd")], env=environment,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_command_line_runs_and_rejects_a_bad_goal(tmp_path, capsys):
    from fml_drake.cli import main

    code = main(["loop", "--out", str(tmp_path / "cli"), "--resolution", "0.02", "--no-html", "--no-rrd"])
    text = capsys.readouterr().out
    assert code == 0
    assert "tracking error max" in text and "wall time" in text
    assert (tmp_path / "cli" / "summary.json").is_file()
    code = main(["loop", "--out", str(tmp_path / "bad"), "--goal", "2.0", "0.5", "0.5", "--no-html", "--no-rrd"])
    assert code == 2
    assert "outside the workspace" in capsys.readouterr().out
    code = main(["loop", "--scenario", "no_such_scene", "--out", str(tmp_path / "bad2")])
    assert code == 2
    assert "unknown scenario 'no_such_scene'" in capsys.readouterr().out


@pytest.mark.parametrize("scenario", ["default", "empty", "static_box", "box_added_later", "segregated_data", "incorrect_data"])
def test_every_shipped_scenario_has_a_task_inside_the_workspace(scenario):
    from fml_drake.systems.scene import workspace_grid

    task = mut.load_task(scenario)
    grid = workspace_grid()
    assert grid.contains(task["goal"])[0]
    for demo in task["demonstrations"]:
        assert np.all(grid.contains(demo["via_points"]))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["empty", "static_box", "box_added_later", "segregated_data", "incorrect_data"])
def test_loop_runs_on_every_shipped_scenario(scenario, tmp_path):
    summary = mut.run_loop(scenario, out_dir=tmp_path, html=False, rrd=False)
    assert summary["executed"], summary["reason"]
    assert summary["execution"]["goal_error_mm"] < 5.0
    assert summary["execution"]["tracking_error_max_mm"] <= 2.0


def test_loop_uses_demonstrations_recorded_elsewhere(default_loop, tmp_path):
    from fml_drake.systems.demonstrations import Demonstrations, load_demonstrations, save_demonstrations

    out, summary, details = default_loop
    recorded = load_demonstrations(out / "demonstrations.csv")
    # as a real arm's log would come: base frame, no base pose, no times
    stripped = save_demonstrations(tmp_path / "arm_log.csv", Demonstrations(paths=recorded.paths, frame="base"))
    replay = mut.run_loop("default", out_dir=tmp_path / "replay", resolution=0.02, html=False, rrd=False,
                          demonstrations_file=stripped)
    assert replay["executed"]
    assert replay["demonstrations"]["points"] == summary["demonstrations"]["points"]
    np.testing.assert_allclose(replay["demonstrations"]["ends"], summary["demonstrations"]["ends"], atol=1e-8)
    assert replay["demonstrations"]["min_clearance_while_teaching_m"] is None
    assert replay["execution"]["goal_error_mm"] < 5.0


def test_a_goal_inside_an_obstacle_is_reported_not_executed(tmp_path):
    summary = mut.run_loop("default", goal=[0.30, 1.10, 0.90], out_dir=tmp_path, resolution=0.03, html=False, rrd=False)
    assert not summary["executed"] and not summary["collision_free"]
    assert "goal" in summary["reason"] and "obstacle" in summary["reason"]
    assert json.loads((tmp_path / "summary.json").read_text())["reason"] == summary["reason"]


def _stuck_after_half(motion):
    """The same planned motion with differential IK stuck half-way (its joints frozen)."""
    import dataclasses

    half = len(motion.q) // 2
    q = motion.q.copy()
    q[half:] = q[half]
    tool = motion.tool_W.copy()
    tool[half:] = tool[half]
    error = float(np.max(np.linalg.norm(tool - motion.desired_W, axis=1)))
    return dataclasses.replace(motion, q=q, tool_W=tool, ik_error=error)


@pytest.mark.parametrize("stuck_calls", [1, 99])
def test_a_joint_path_that_strays_from_the_planned_path_is_not_executed(default_loop, tmp_path, monkeypatch,
                                                                         stuck_calls):
    from fml_drake.systems import planner

    out, _, _ = default_loop
    real = planner.plan_joint_path
    calls = []

    def stuck_ik(*args, **kwargs):
        motion = real(*args, **kwargs)
        calls.append(motion)
        return _stuck_after_half(motion) if len(calls) <= stuck_calls else motion

    monkeypatch.setattr(planner, "plan_joint_path", stuck_ik)
    summary, details = mut.run_loop("default", out_dir=tmp_path, resolution=0.02, html=False, rrd=False,
                                    demonstrations_file=out / "demonstrations.csv", max_replans=2,
                                    return_details=True)
    first = summary["attempts"][0]
    assert not first["ik_followed_path"] and first["ik_error_mm"] > 1000 * mut.MAX_IK_DEVIATION
    if stuck_calls == 1:
        # the stuck plan was replaced by one the arm followed, and only that one ran
        assert summary["executed"] and summary["replans"] == 1
        assert summary["attempts"][-1]["ik_followed_path"]
        assert details["executed_motion"] is details["motions"][-1]
        assert summary["execution"]["goal_error_mm"] < 5.0
    else:
        assert not summary["executed"] and len(summary["attempts"]) == 3
        assert "differential IK did not follow the planned tool path" in summary["reason"]


def test_arm_chain_runs_from_the_base_to_the_tool_tip():
    from fml_drake.systems.playback import arm_chain
    from fml_drake.systems.scene import build_scene

    _, scene = build_scene("default")
    times = np.arange(0.0, 1.0, 0.01)
    q = scene.q_home + np.outer(times, [0.5, -0.2, 0.3, 0.0, 0.4, 0.1])
    sampled, points = arm_chain(scene, times, q, period=0.05)
    np.testing.assert_allclose(sampled, times[::5])
    assert points.shape[0] == len(sampled) and points.shape[2] == 3
    context = scene.plant.CreateDefaultContext()
    scene.plant.SetPositions(context, scene.robot, q[-5])
    np.testing.assert_allclose(points[-1, -1], scene.tool_frame.CalcPoseInWorld(context).translation(), atol=1e-12)
    np.testing.assert_allclose(points[0, 0], scene.X_WB.translation(), atol=1e-12)
