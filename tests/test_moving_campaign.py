"""The moving-obstacle campaign: its scene generator, its report from rows, and a real run."""

import csv
import math

import numpy as np
import pytest

from fml_drake.systems.campaign import moving as mut
from fml_drake.systems.campaign import moving_report as report

pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def scenes():
    return [mut.make_moving_scene(3, i) for i in range(3)]


def test_a_moving_scene_depends_on_seed_and_index_alone(scenes):
    assert mut.make_moving_scene(3, 1) == scenes[1]
    assert mut.make_moving_scene(4, 1) != scenes[1]
    assert len({s.body.centre for s in scenes}) == 3


def test_a_moving_scene_stays_in_the_workspace_and_keeps_clear_of_the_arm_at_the_goal(scenes):
    workcell = mut.base_workcell(mut.MOVING_BASE)
    q_goal = mut.goal_configuration(workcell, workcell.scenario.task.goal)
    top = mut._table_top(workcell)
    for spec in scenes:
        assert mut.SPEED[0] <= spec.speed <= mut.SPEED[1] and spec.appears_at >= mut.FIRST_APPEARANCE
        half = mut._half_extent(spec.body, spec.rpy)
        assert workcell.grid.contains(np.concatenate([spec.path - half, spec.path + half])).all()
        bottom = spec.path[:, 2] - half[2]
        if spec.standing:  # slides on the table, 2 mm above it, all the way
            np.testing.assert_allclose(bottom, top + mut.SLIDE_GAP, atol=1e-3)
        else:
            assert (bottom >= top + mut.HELD_GAP - 1e-3).all()
        # the crossing point lies on the body's path
        a, b = spec.path[0], spec.path[1]
        t = np.dot(np.asarray(spec.crossing) - a, b - a) / np.dot(b - a, b - a)
        assert -1e-3 <= t <= 1 + 1e-3
        np.testing.assert_allclose(a + t * (b - a), spec.crossing, atol=2e-4)
        # the generator's rule, measured here on a denser sweep than its own
        assert mut._clear_of_arm(workcell, _denser(spec), q_goal, workcell.scene.q_home)


def _denser(spec):
    import dataclasses

    return dataclasses.replace(spec, waypoints=tuple(tuple(p) for p in mut._sweep(spec.path, 0.005)[1:]))


def test_a_written_moving_scene_replays_as_the_body_it_describes(scenes, tmp_path):
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.station.diagram import make_workcell

    spec = scenes[0]
    path = mut.write_moving_scene(spec, tmp_path)
    text = path.read_text(encoding="utf-8")
    assert f"fml-drake loop --scenario {path.resolve()}" in text
    assert mut.write_moving_scene(spec, tmp_path).read_text(encoding="utf-8") == text
    workcell = make_workcell(load_scenario(path))
    assert workcell.perceives and workcell.moving_models == (mut.MOVER,)
    (line,) = workcell.timelines
    np.testing.assert_allclose(line.points, spec.path, atol=1e-9)
    assert line.appears_at == spec.appears_at
    np.testing.assert_allclose(np.diff(line.times), np.linalg.norm(np.diff(spec.path, axis=0), axis=1) / spec.speed)
    np.testing.assert_allclose(line.X_WB0.rotation().matrix(), mut._rotation(spec.rpy), atol=1e-9)
    support = workcell.scenario.perception.support_height
    assert (support is None) == (not spec.standing)


def test_bad_moving_scene_requests_are_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="must be >= 0"):
        mut.make_moving_scene(-1, 0)
    with pytest.raises(ValueError, match="'segregated_data' has no cameras"):
        mut.make_moving_scene(0, 0, base="segregated_data")


def _row(scene, status, *, moving=0, at_rest=0, stops=0, reason="", rest=True, speed=0.05, clearance=40.0):
    row = {k: 0 for k in mut.MOVING_COLUMNS}
    row.update(scene=scene, shape="box", standing=True, speed_m_s=speed, appears_at_s=0.3, path_length_m=0.4,
               status=status, reason=reason, reached=status == "reached",
               collision_free=moving == 0 and at_rest == 0, colliding_steps_while_arm_moves=moving,
               colliding_steps_arm_at_rest=at_rest, colliding_steps_static=0, min_clearance_moving_mm=clearance,
               ended_at_rest=rest, stops=stops, replans=stops, plans=1 + stops, plan_time_median_s=0.5,
               plan_time_max_s=0.6, duration_s=4.0, goal_error_mm=0.0, wall_s=30.0)
    return row


ROWS = [_row(0, "reached"), _row(1, "reached", stops=1, speed=0.1),
        _row(2, "blocked", reason="no safe plan for 20.00 s", stops=1, speed=0.14, clearance=5.0),
        _row(3, "collision_unresolved", moving=3, reason="the arm collided", speed=0.04, clearance=-2.0),
        _row(4, "blocked", at_rest=7, reason="", rest=False, clearance=-1.0)]


def test_the_moving_summary_counts_what_each_run_did():
    s = report.summarize_moving(ROWS)
    assert s["runs"] == 5 and s["reached"] == 2
    assert s["statuses"] == {"blocked": 2, "collision_unresolved": 1, "reached": 2}
    assert (s["runs_colliding_while_arm_moves"], s["colliding_steps_while_arm_moves"]) == (1, 3)
    assert (s["runs_colliding_arm_at_rest"], s["colliding_steps_arm_at_rest"]) == (1, 7)
    assert s["not_reached_without_reason"] == 1 and s["not_reached_not_at_rest"] == 1
    assert s["runs_stopped"] == 2 and s["min_clearance_moving_median_mm"] == 5.0


def test_the_moving_report_writes_its_files_and_lists_each_failure_with_its_replay(tmp_path):
    files = {i: f"/data/scenes/moving_{i:04d}.scenario.yaml" for i in range(5)}
    written = report.write_moving_report(tmp_path, ROWS, files, header="Moving campaign")
    with open(written["results"], newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["status"] for r in rows] == [r["status"] for r in ROWS] and list(rows[0]) == list(mut.MOVING_COLUMNS)
    table = written["table"].read_text(encoding="utf-8")
    assert "| **executed collisions while the arm moves** (true pose, every 1 ms step) | 1 runs, 3 steps |" in table
    assert "| ended `blocked` | 2 |" in table
    failures = written["failures"].read_text(encoding="utf-8").splitlines()
    assert len(failures) == 2 + 3  # scenes 2, 3, 4
    assert "`fml-drake loop --scenario /data/scenes/moving_0003.scenario.yaml`" in failures[3]
    for name in report.MOVING_FIGURES:
        assert written[name].stat().st_size > 5000


def test_a_run_that_raised_is_a_row_with_status_error():
    spec = mut.MovingSceneSpec(seed=0, index=0, base=mut.MOVING_BASE,
                               body=mut.SceneObstacle(mut.MOVER, "box", (0.1, 0.1, 0.1), (0.3, 1.0, 0.9)),
                               rpy=(0.0, 0.0, 0.0), standing=True, waypoints=((0.3, 1.3, 0.9),), speed=0.1,
                               appears_at=0.5, crossing=(0.3, 1.1, 0.9))
    row = mut.moving_row(spec, None, 1.0)
    assert row["status"] == "error" and not row["reached"] and not row["collision_free"]
    assert math.isnan(row["min_clearance_moving_mm"]) and row["path_length_m"] == pytest.approx(0.3)


@pytest.mark.slow
def test_a_moving_campaign_runs_each_scene_through_the_perceiving_station(tmp_path):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "fml_drake", "campaign", "--moving", "--scenes", "2", "--seed", "0",
                             "--workers", "2", "--out", str(tmp_path), "--no-progress"],
                            capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stderr[-2000:]
    with open(tmp_path / "results.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["scene"]) for r in rows] == [0, 1]
    for r in rows:
        assert r["status"] in {"reached", "blocked", "no_plan", "collision_unresolved", "goal_configuration_collides"}
        assert int(r["colliding_steps_while_arm_moves"]) == 0, r
        assert r["reached"] == "True" or r["reason"].strip()
        assert float(r["min_clearance_moving_mm"]) > 0 or r["min_clearance_moving_mm"] == ""
    assert sorted(p.name for p in (tmp_path / "scenes").glob("*.yaml")) == ["moving_0000.scenario.yaml",
                                                                            "moving_0001.scenario.yaml"]
    again = mut.run_moving_scene(mut.MovingJob(0, 1))  # here, alone: the same run
    assert (again.row["status"], again.row["plans"], again.row["stops"]) == \
        (rows[1]["status"], int(rows[1]["plans"]), int(rows[1]["stops"]))


def test_the_checker_shape_benchmark_prints_a_row_per_count_and_refuses_a_bad_count():
    import pathlib
    import subprocess
    import sys

    script = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "bench_checker_shapes.py"
    result = subprocess.run([sys.executable, str(script), "--boxes", "3", "6"], capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    rows = [line for line in result.stdout.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [row.split("|")[1].strip() for row in rows] == ["3", "6"]
    assert all(float(v) >= 0 for row in rows for v in row.strip("|").split("|")[1:])
    bad = subprocess.run([sys.executable, str(script), "--boxes", "0"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "every box count must be >= 1" in bad.stderr
