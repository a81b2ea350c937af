"""``fml-drake campaign``: its report from rows, and real runs on a LocalCluster and on a scheduler."""

import csv
import os
import socket
import subprocess
import sys
import time

import pytest

from fml_drake.systems.campaign import report as mut
from fml_drake.systems.campaign.evaluate import COLUMNS
from fml_drake.systems.campaign.scenes import SceneObstacle, SceneSpec

pytest.importorskip("dask.distributed")


def _row(scene, method, success, plan_time, dtw, **more):
    row = {k: 0 for k in COLUMNS}
    row.update(scene=scene, method=method, obstacles=1 + scene % 3, mid_motion_obstacle=bool(scene % 2),
               goal_distance_from_ends_m=0.05 * (scene + 1), success=success, executed_collision=False,
               status="reached" if success else "no_plan", reason="" if success else "no plan: it did not converge",
               plan_time_s=plan_time, first_plan_time_s=plan_time, plans=1, rejected_plans=0 if success else 1,
               replans=0, dtw_mm=dtw if success else float("nan"), frechet_mm=2 * dtw if success else float("nan"),
               path_length_m=0.5, min_clearance_mm=12.0, duration_s=4.0, goal_error_mm=1.0, wall_s=5.0)
    row.update(more)
    return row


ROWS = [_row(0, "fml", True, 0.01, 20.0), _row(1, "fml", True, 0.02, 30.0), _row(2, "fml", False, 0.03, 0),
        _row(0, "trajopt", True, 1.0, 10.0), _row(1, "trajopt", False, 2.0, 0), _row(2, "trajopt", False, 3.0, 0),
        _row(0, "dmp", True, 0.5, 25.0), _row(1, "dmp", True, 0.5, 10.0), _row(2, "dmp", True, 0.5, 99.0,
                                                                                executed_collision=True)]
SPECS = [SceneSpec(seed=0, index=i, base="default", goal=(0.3, 1.3, 0.9), goal_distance_from_ends=0.05 * (i + 1),
                   obstacles=(SceneObstacle("late_obstacle_0", "box", (0.1, 0.1, 0.1), (0.2, 1.1, 1.0)),))
         for i in range(3)]
FILES = {i: f"/data/scenes/scene_{i:04d}.scenario.yaml" for i in range(3)}


def test_the_summary_counts_successes_and_takes_medians_over_successes():
    summary = mut.summarize(ROWS, ("fml", "trajopt", "dmp"))
    assert summary["fml"]["successes"] == 2 and summary["fml"]["success_rate"] == pytest.approx(2 / 3)
    assert summary["fml"]["plan_time_median_s"] == pytest.approx(0.02)
    assert summary["fml"]["dtw_median_mm"] == pytest.approx(25.0)
    assert summary["dmp"]["executed_collisions"] == 1
    assert summary["trajopt"]["rejected_plans_mean"] == pytest.approx(2 / 3)


def test_a_plan_that_failed_counts_in_the_plan_time():
    """A solver that gave up took its time too: the run's plan time holds it, and the median takes
    such runs; a run that never planned (an error before planning) is left out."""
    rows = [_row(0, "trajopt", True, 1.0, 10.0), _row(1, "trajopt", False, 70.0, 0, plans=0, failed_plans=1),
            _row(2, "trajopt", False, 80.0, 0, plans=0, failed_plans=1), _row(3, "trajopt", False, 0.0, 0, plans=0)]
    summary = mut.summarize(rows, ("trajopt",))
    assert summary["trajopt"]["plan_time_median_s"] == pytest.approx(70.0)


def test_the_targets_are_measured_and_judged():
    summary = mut.summarize(ROWS, ("fml", "trajopt", "dmp"))
    judged = {target: (measured, met) for target, measured, met in mut.targets(ROWS, summary)}
    assert judged["FML success rate >= trajectory optimisation's"][1] is True
    assert judged["FML median plan time >= 10x lower than trajectory optimisation's"] == \
        ("0.02 s vs 2 s (100x)", True)
    # DTW compared on the scenes both succeeded on (0 and 1): FML 25 against DMP 17.5
    assert judged["FML DTW <= dmp's (medians over the 2 scenes both succeeded on)"] == ("25.0 mm vs 17.5 mm", False)
    assert judged["0 executed collisions for every method"][1] is False


def test_the_report_writes_its_files_and_lists_each_failure_with_its_replay(tmp_path):
    written = mut.write_report(tmp_path, ROWS, SPECS, FILES, ("fml", "trajopt", "dmp"), header="a test campaign",
                               wall_s=30.0)
    with open(written["results"], newline="") as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == len(ROWS) and list(rows[0]) == list(COLUMNS)
    assert rows[2]["dtw_mm"] == ""  # not measured, not zero
    table = written["table"].read_text()
    assert table.startswith("a test campaign")
    assert "| trajopt | 3 | 1 (33%) |" in table
    # each method's runs took 3 x 5 s of worker time; 30 s for 3 scenes is 500 scenes in 83 minutes
    assert "| fml | 15 | 33% |" in table and "500 scenes would take about 83 minutes" in table
    failures = written["failures"].read_text().splitlines()
    assert len(failures) == 2 + 3  # header, rule, three runs that did not succeed
    assert "| 2 | fml | no_plan | no plan: it did not converge | `fml-drake loop --scenario " \
           "/data/scenes/scene_0002.scenario.yaml` |" in failures
    for name in mut.FIGURES:
        assert written[name].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _check_campaign_output(out, scenes, methods):
    with open(out / "results.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    assert sorted((int(r["scene"]), r["method"]) for r in rows) == sorted((s, m) for s in scenes for m in methods)
    for r in rows:
        assert r["executed_collision"] == "False", r  # a rejected plan is a failure, never a collision
        assert r["status"] != "error", r  # a method that raised is a fault of the campaign, not a verdict
        assert r["success"] == "True" or r["reason"], r  # every failure says why
    for s in scenes:
        assert (out / "scenes" / f"scene_{s:04d}.scenario.yaml").is_file()
    assert (out / "table.md").is_file() and (out / "campaign.json").is_file()
    return rows


@pytest.mark.slow
def test_a_campaign_on_a_local_cluster_of_two_workers(tmp_path):
    from fml_drake.systems.campaign.command import run_campaign

    result = run_campaign(scenes=2, seed=5, methods=("fml", "straight"), out_dir=tmp_path, workers=2, progress=False)
    assert result.failures == []
    rows = _check_campaign_output(tmp_path, [0, 1], ["fml", "straight"])
    # the same scenes run here, one after the other, give the same verdicts and paths
    again = run_campaign(scenes=2, seed=5, methods=("straight",), out_dir=tmp_path / "serial", workers=1,
                         progress=False)
    assert [(r["scene"], r["status"], mut._cell(r["path_length_m"])) for r in again.rows] == \
        [(int(r["scene"]), r["status"], r["path_length_m"]) for r in rows if r["method"] == "straight"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_campaign_on_a_dask_scheduler_and_worker_started_by_hand(tmp_path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    bin_dir = os.path.dirname(sys.executable)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    scheduler = subprocess.Popen([os.path.join(bin_dir, "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = None
    try:
        time.sleep(3)
        worker = subprocess.Popen([os.path.join(bin_dir, "dask"), "worker", address, "--nthreads", "1",
                                   "--nworkers", "1", "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        result = subprocess.run([sys.executable, "-m", "fml_drake", "campaign", "--scenes", "1", "--seed", "5",
                                 "--methods", "straight", "--scheduler", address, "--out", str(tmp_path),
                                 "--no-progress"], env=env, capture_output=True, text=True, timeout=900)
        assert result.returncode == 0, result.stderr[-2000:]
        _check_campaign_output(tmp_path, [0], ["straight"])
    finally:
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                process.wait(timeout=30)


def test_a_bad_campaign_is_refused_with_a_clear_error(tmp_path):
    from fml_drake.systems.campaign.command import run_campaign

    with pytest.raises(ValueError, match="unknown or no method"):
        run_campaign(scenes=1, methods=("rrt",), out_dir=tmp_path)
    with pytest.raises(ValueError, match="scenes >= 1"):
        run_campaign(scenes=0, out_dir=tmp_path)


def _execution(present, appeared=0, full=None):
    """An ExecutionResult-like record: ``present`` steps collide with the scene as it was,
    ``appeared`` of them only with what appeared within the arm's stopping reach."""
    from types import SimpleNamespace

    import numpy as np

    full = present if full is None else full
    return SimpleNamespace(collision_free=full == 0, colliding_steps=full, colliding_steps_present=present,
                           colliding_steps_appeared=appeared,
                           appeared_on_arm={"late_obstacle_0": (-0.0005, 0.0003)} if appeared else {},
                           min_clearance=-0.0005 if full else 0.01, duration=2.0, goal_error=0.0005,
                           tool_W=np.linspace([0.3, 1.0, 1.1], [0.25, 1.3, 0.9], 50))


def _run(execution, reached=True):
    from types import SimpleNamespace

    from fml_drake.systems.planner.system import MotionStatus

    status = MotionStatus.REACHED if reached else MotionStatus.IK_STRAYS
    return SimpleNamespace(execution=execution, reached=reached, plans=[], plan_seconds={0: 0.1},
                           failed_plan_seconds=[], verdict=lambda _: None, status=status,
                           text="" if reached else "differential IK did not follow", replans=())


def test_what_a_run_touched_is_judged_against_the_scene_as_it_was():
    """A step where an obstacle is to appear, before it does, touches nothing (a success); a step
    on an obstacle that appeared into the arm is counted apart; any other is an executed collision."""
    import numpy as np

    from fml_drake.systems.campaign.evaluate import method_row

    demos = [np.linspace([0.3, 1.0, 1.1], [0.25, 1.3, 0.9], 80)]
    passed_before = method_row(SPECS[1], "dmp", _run(_execution(0, full=129)), 3.0, demos)
    assert passed_before["success"] and not passed_before["executed_collision"] and passed_before["reason"] == ""
    into = method_row(SPECS[1], "fml", _run(_execution(119, appeared=119, full=1315), reached=False), 3.0, demos)
    assert not into["success"] and not into["executed_collision"] and into["appeared_on_arm"] == "late_obstacle_0"
    assert into["reason"] == "differential IK did not follow"
    reached_into = method_row(SPECS[1], "fml", _run(_execution(119, appeared=119)), 3.0, demos)
    assert reached_into["reason"].startswith("touched only by what appeared within the arm's stopping reach: "
                                             "late_obstacle_0 appeared 0.5 mm into the arm")
    hit = method_row(SPECS[1], "dmp", _run(_execution(40, appeared=10)), 3.0, demos)
    assert hit["executed_collision"] and not hit["success"] and hit["reason"] == "the executed motion collided"


def test_a_run_that_raised_is_named_and_fails_the_command(monkeypatch, capsys):
    """A method that raised on a scene is a fault of the campaign: the command names the run
    and its exception and exits 1, where verdicts on the methods (no plan, a collision) exit 0."""
    import argparse

    from fml_drake.systems.campaign import command

    raised = _row(1, "straight", False, 0.0, 0, status="error", reason="AttributeError: no attribute 'config'")
    result = command.CampaignResult(rows=ROWS + [raised], specs=SPECS, failures=[], files={}, wall_s=1.0)
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    monkeypatch.setattr(command, "run_campaign", lambda **_: result)
    assert command.run(parser.parse_args([])) == 1
    assert "run raised: scene 1 straight: AttributeError: no attribute 'config'" in capsys.readouterr().err
    result.rows.pop()
    assert command.run(parser.parse_args([])) == 0


def test_per_point_dtw_and_frechet_of_a_shifted_demonstration_are_the_shift():
    import numpy as np

    from fml_drake.systems.campaign.evaluate import _per_point_measures

    u = np.linspace(0.0, 1.0, 400)[:, None]
    demo = np.hstack([0.3 * u, 0.1 * np.sin(np.pi * u), 0 * u]) + [0.2, 1.0, 1.0]
    far = demo + [0.0, 0.0, 0.2]
    # the executed path is sampled every 1 ms, slowly at its ends: resampling by arc length makes
    # the measures independent of how densely each stretch was sampled
    executed = np.vstack([np.repeat(demo[:5], 50, axis=0), demo[5:], demo + [0.0, 0.0, 0.01]][:2])
    dtw, frechet = _per_point_measures(executed + [0.0, 0.0, 0.01], [far, demo])
    assert dtw == pytest.approx(10.0, abs=1e-6)
    assert frechet == pytest.approx(10.0, abs=1e-6)
    assert _per_point_measures(demo, [demo]) == (0.0, 0.0)
