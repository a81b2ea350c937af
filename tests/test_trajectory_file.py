"""Every run writes its executed joint trajectory (systems/runs/trajectory_file.py), and a replay of
its positions through a collision checker made here agrees with the run's own verdict."""

import numpy as np
import pytest

from _execution_checks import full_scene_checker
from _systems_support import brisk, save_default_demonstrations
from fml_drake.systems.runs import trajectory_file as mut


@pytest.fixture(scope="module")
def loop_run(tmp_path_factory):
    from fml_drake.systems.runs.loop import run_loop

    out = tmp_path_factory.mktemp("trajectory")
    demonstrations = save_default_demonstrations(out / "taught.csv")
    result = run_loop(brisk("default"), out_dir=out / "run", resolution=0.03, html=False, rrd=False,
                      demonstrations_file=demonstrations)
    return out / "run", result


def test_the_loop_writes_its_trajectory_and_names_it_in_the_record(loop_run):
    out, result = loop_run
    assert result.summary["files"]["trajectory"] == str(out / "trajectory.csv")
    assert (out / "trajectory.csv").read_text().startswith(mut.FORMAT_LINE + "\n")


def test_the_file_holds_every_plant_step_bit_for_bit(loop_run):
    out, result = loop_run
    trajectory = mut.read_trajectory(out / "trajectory.csv")
    execution, plant = result.run.execution, result.run.station.scene.plant  # the simulated, discrete plant
    assert trajectory.time_step == plant.time_step() == 0.001
    # one row per plant step from t = 0: the logged times are the steps k h
    steps = np.arange(len(trajectory.times))
    np.testing.assert_allclose(trajectory.times, steps * plant.time_step(), rtol=0, atol=1e-12)
    assert len(trajectory.times) == result.summary["execution"]["steps_checked"]
    # 17 significant digits: what was logged comes back exactly
    np.testing.assert_array_equal(trajectory.q, execution.q)
    np.testing.assert_array_equal(trajectory.v, execution.v)
    assert trajectory.position_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                         "wrist_2_joint", "wrist_3_joint")
    assert trajectory.velocity_names == trajectory.position_names and trajectory.robot == "ur3"
    # the velocities are the discrete plant's: each step's change of position is h times the next row's
    # velocity (q_{n+1} = q_n + h v_{n+1} for revolute joints), to rounding
    rates = np.diff(trajectory.q, axis=0) / plant.time_step()
    np.testing.assert_allclose(rates, trajectory.v[1:], rtol=0, atol=1e-9)
    assert np.max(np.abs(trajectory.v)) > 0.1  # the arm did move


def test_replaying_the_positions_agrees_with_the_runs_collision_verdict(loop_run):
    out, result = loop_run
    trajectory = mut.read_trajectory(out / "trajectory.csv")
    # a checker of the full scene made here from the scenario, not the run's own
    checker = full_scene_checker(result.workcell.scenario)
    free = np.asarray(checker.CheckConfigsCollisionFree(list(trajectory.q)), dtype=bool)
    assert bool(free.all()) == result.summary["execution"]["collision_free_every_step"] is True
    assert int(np.count_nonzero(~free)) == result.summary["execution"]["colliding_steps"] == 0
    # and the replay does see a collision when one is there: the arm folded into the table
    folded = trajectory.q[-1].copy()
    folded[1] = 0.6  # shoulder lift turned down past the horizontal: the arm in the table top
    assert not checker.CheckConfigCollisionFree(folded)


def test_write_read_round_trip_and_bad_files(tmp_path):
    rng = np.random.default_rng(3)
    trajectory = mut.JointTrajectory(times=np.arange(5) * 0.001, q=rng.normal(size=(5, 2)), v=rng.normal(size=(5, 2)),
                                     position_names=("a", "b"), velocity_names=("a", "b"), robot="arm",
                                     model="package://x/arm.urdf")
    back = mut.read_trajectory(mut.write_trajectory(tmp_path / "t.csv", trajectory))
    np.testing.assert_array_equal(back.q, trajectory.q)
    np.testing.assert_array_equal(back.v, trajectory.v)
    assert (back.robot, back.model, back.time_step) == ("arm", "package://x/arm.urdf", 0.001)
    with pytest.raises(ValueError, match="needs q"):
        mut.write_trajectory(tmp_path / "u.csv", mut.JointTrajectory(times=np.zeros(3), q=np.zeros((2, 2)),
                                                                     v=np.zeros((3, 2)), position_names=("a", "b"),
                                                                     velocity_names=("a", "b")))
    (tmp_path / "other.csv").write_text("t,x\n0,1\n")
    with pytest.raises(ValueError, match="not a joint trajectory of fml_drake"):
        mut.read_trajectory(tmp_path / "other.csv")
    text = (tmp_path / "t.csv").read_text().splitlines()
    (tmp_path / "short.csv").write_text("\n".join(text[:4] + ["0,1,2"]) + "\n")
    with pytest.raises(ValueError, match="3 numbers a row but 5 columns"):
        mut.read_trajectory(tmp_path / "short.csv")
