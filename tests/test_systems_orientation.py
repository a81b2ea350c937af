"""Learned tool orientations in the Drake layer: motions, the station, the whole-arm check, old files,
and the pouring experiment (``fml-drake experiment pour``) on a coarser grid with two of its starts."""

import json
import os
import pathlib

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from pydrake.common.eigen_geometry import Quaternion  # noqa: E402
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix  # noqa: E402

from _systems_support import HAND_DRAWN, default_taught, densify  # noqa: E402
from fml_drake.systems.planner import system as mut  # noqa: E402

DATA = pathlib.Path(__file__).parent / "data"


def _angle(a: RotationMatrix, b: RotationMatrix) -> float:
    return float(a.InvertAndCompose(b).ToAngleAxis().angle())


def _quaternion(R: RotationMatrix) -> np.ndarray:
    return R.ToQuaternion().wxyz()


# -- motions ---------------------------------------------------------------------------------------
def _turning_motion():
    waypoints = np.linspace([0.2, 1.0, 1.0], [0.2, 1.2, 1.0], 21)
    turn = np.radians(np.linspace(0.0, 60.0, 21))
    orientations = np.array([_quaternion(RotationMatrix.MakeXRotation(a)) for a in turn])
    times = np.linspace(0.0, 2.0, 21)
    return mut.Motion(id=0, kind=mut.MotionKind.PLAN, reason=mut.ReplanReason.FIRST_PLAN, waypoints=waypoints,
                      times=times, R_WE=RotationMatrix(), R_WE_goal=None, goal=waypoints[-1], created_at=0.0,
                      released_at=0.0, orientations=orientations)


def test_a_motion_with_orientations_slerps_between_its_waypoints():
    dut = _turning_motion()
    for k in (0, 7, 20):
        assert _angle(dut.orientation_at_arc(dut.arc[k]), RotationMatrix(Quaternion(dut.orientations[k]))) < 1e-12
    # half-way between two waypoints, half-way between their orientations (3 degrees apart)
    middle = dut.orientation_at_arc(0.5 * (dut.arc[4] + dut.arc[5]))
    assert _angle(middle, RotationMatrix.MakeXRotation(np.radians(13.5))) < 1e-12
    assert _angle(dut.end_orientation, RotationMatrix.MakeXRotation(np.radians(60))) < 1e-12
    assert _angle(dut.pose_at(1.0).rotation(), RotationMatrix.MakeXRotation(np.radians(30))) < 1e-9
    with pytest.raises(ValueError, match="one orientation per waypoint"):
        mut.Motion(id=0, kind=mut.MotionKind.PLAN, reason=mut.ReplanReason.FIRST_PLAN, waypoints=dut.waypoints,
                   times=dut.times, R_WE=RotationMatrix(), R_WE_goal=None, goal=dut.goal, created_at=0.0,
                   orientations=dut.orientations[:-1])


def test_a_stop_keeps_turning_as_the_motion_it_stops():
    motion = _turning_motion()
    stop = mut.stop_motion(motion, 0.6, 0.6, id=1, deceleration=0.2)
    assert stop.orientations is not None and len(stop.orientations) == len(stop.waypoints)
    for s, R in zip(stop.arc, stop.orientations):
        assert _angle(RotationMatrix(Quaternion(R)), motion.orientation_at_arc(stop.arc_offset + s)) < 1e-9
    assert _angle(stop.R_WE, motion.pose_at(0.6).rotation()) < 1e-9


def test_the_planned_pose_is_the_released_motions_at_each_instant():
    motion = _turning_motion()
    later = mut.Motion(id=1, kind=mut.MotionKind.PLAN, reason=mut.ReplanReason.GOAL_MOVED,
                       waypoints=motion.waypoints[::-1], times=motion.times, R_WE=RotationMatrix(), R_WE_goal=None,
                       goal=motion.waypoints[0], created_at=3.0, released_at=3.0)
    released = (motion, later)
    assert mut.planned_pose(released, 1.0).IsExactlyEqualTo(motion.pose_at(1.0))
    assert mut.planned_pose(released, 2.5).IsExactlyEqualTo(motion.end_pose)  # at rest at its end
    assert mut.planned_pose(released, 4.0).IsExactlyEqualTo(later.pose_at(1.0))
    with pytest.raises(ValueError, match="no motion was released"):
        mut.planned_pose((), 0.0)


# -- the planner system ----------------------------------------------------------------------------
def _turning_learner():
    """The default scene's hand-drawn moves, the tool turning 40 degrees about world x along each."""
    from fml_drake import FastMarchingLearner
    from fml_drake.systems.scenario.scene import workspace_grid

    down = RotationMatrix(RollPitchYaw(np.radians([180, 0, 90])))
    demos, orientations = [], []
    for d in HAND_DRAWN:
        path = densify(d)
        turn = np.radians(40.0) * np.linspace(0.0, 1.0, len(path))
        demos.append(path)
        orientations.append(np.array([_quaternion(RotationMatrix.MakeXRotation(a) @ down) for a in turn]))
    learner = FastMarchingLearner(workspace_grid(0.02), sat=0.25, aoi=3, auto_learning=False)
    return learner.learn(demos, orientations=orientations), down


def test_the_planner_outputs_the_learned_full_pose():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    learner, down = _turning_learner()
    start, goal = HAND_DRAWN[0][0], HAND_DRAWN[0][-1]
    builder = DiagramBuilder()
    dut = builder.AddSystem(mut.FmlPlanner(learner=learner, initial_pose=RigidTransform(down, start), max_speed=0.1,
                                           orientation="learned"))
    for port, value in (("goal_position", goal), ("tool_position", start)):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), dut.GetInputPort(port))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    context = dut.GetMyContextFromRoot(simulator.get_context())
    motion = dut.GetOutputPort("plan").Eval(context)
    # it starts as the tool is held, and ends as the demonstrations ended: turned 40 degrees
    assert _angle(dut.GetOutputPort("X_WE_desired").Eval(context).rotation(), down) < 1e-9
    expected = learner.orientations_along(motion.waypoints, start=_quaternion(down))
    np.testing.assert_allclose(motion.orientations, expected, atol=1e-15)
    simulator.AdvanceTo(motion.duration + 0.05)
    context = dut.GetMyContextFromRoot(simulator.get_context())
    end = dut.GetOutputPort("X_WE_desired").Eval(context)
    np.testing.assert_allclose(end.translation(), goal, atol=1e-12)
    assert _angle(end.rotation(), RotationMatrix.MakeXRotation(np.radians(40)) @ down) < np.radians(0.5)
    # a held planner on the same learner keeps the orientation
    held = mut.FmlPlanner(learner=learner, initial_pose=RigidTransform(down, start))
    assert held.orientation == "held"


def test_learned_orientations_need_a_learner_that_carries_them():
    from _systems_support import hand_drawn_learner
    from fml_drake.systems.station.diagram import make_workcell

    learner = hand_drawn_learner(make_workcell("default", resolution=0.05))
    with pytest.raises(ValueError, match="needs a learner whose experience carries orientations"):
        mut.FmlPlanner(learner=learner, orientation="learned")
    with pytest.raises(ValueError, match="orientation must be one of"):
        mut.FmlPlanner(learner=learner, orientation="turned")


# -- old files -------------------------------------------------------------------------------------
def test_a_positions_only_file_written_by_the_old_code_loads_and_teaches_as_before():
    from fml_drake import FastMarchingLearner
    from fml_drake.systems.teaching.demonstrations import load_demonstrations
    from fml_drake.systems.runs.pipeline import learn
    from fml_drake.systems.station.diagram import make_workcell

    # written by the code at commit b1b45e6 (tests/data/write_demonstrations_format1.py)
    dut = load_demonstrations(DATA / "demonstrations_format1.csv")
    assert dut.orientations == [None, None, None] and not dut.carry_orientations
    expected = np.load(DATA / "demonstrations_format1_expected.npz")
    for i, path in enumerate(dut.in_world()):
        np.testing.assert_array_equal(path, expected[f"path_{i}"])
    workcell = make_workcell("default", resolution=0.03)
    learner = learn(workcell, dut)
    assert not learner.carries_orientations
    plain = FastMarchingLearner(workcell.grid, sat=0.25, aoi=5, kappa_threshold=0.6,
                                obstacles=workcell.taught_occupancy).learn(dut.in_world(), times=dut.times)
    np.testing.assert_array_equal(learner.velocity_map, plain.velocity_map)
    # a task that reproduces orientations says why it cannot use such a file
    import dataclasses

    turning = dataclasses.replace(workcell, scenario=dataclasses.replace(
        workcell.scenario, task=dataclasses.replace(workcell.scenario.task, orientation="learned")))
    with pytest.raises(ValueError, match="the demonstrations carry none"):
        learn(turning, dut)


def test_a_held_task_learns_positions_only_from_demonstrations_that_carry_orientations():
    from fml_drake.systems.teaching.demonstrations import Demonstrations
    from fml_drake.systems.runs.pipeline import learn
    from fml_drake.systems.station.diagram import make_workcell

    taught = default_taught().demonstrations
    assert taught.carry_orientations  # the recorder samples the full pose
    workcell = make_workcell("default", resolution=0.03)
    with_orientations = learn(workcell, taught)
    without = learn(workcell, Demonstrations(paths=taught.paths, times=taught.times, frame=taught.frame,
                                             X_WB=taught.X_WB))
    assert not with_orientations.carries_orientations
    np.testing.assert_array_equal(with_orientations.velocity_map, without.velocity_map)
    start = taught.in_world()[0][0]
    np.testing.assert_array_equal(with_orientations.plan(start).path,
                                  without.plan(start).path)


# -- the pouring experiment, reduced -----------------------------------------------------------------
@pytest.fixture(scope="module")
def pour_run(tmp_path_factory):
    """The pouring experiment on a 2 cm grid, from the first demonstration's start and the first new
    start; and the matplotlib figures it drew (kept open: ``plt.close`` is held off while it runs)."""
    import matplotlib.pyplot as plt

    from fml_drake.systems.runs.pour import run_pour

    out = tmp_path_factory.mktemp("pour")
    figures = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plt, "close", lambda figure=None: figures.append(figure))
        result = run_pour(out, html=False, rrd=True, figure=True, resolution=0.02, starts=(0, 3))
    yield out, result, figures
    for figure in figures:
        plt.close(figure)


@pytest.fixture(scope="module")
def pour(pour_run):
    return pour_run[:2]


def test_pour_writes_its_files(pour):
    out, result = pour
    folder = out / "pour"
    for name in ("figure.png", "results.json", "summary.txt", "demonstrations.csv", "playback_1.rrd",
                 "playback_2.rrd"):
        assert (folder / name).is_file(), name
    results = json.loads((folder / "results.json").read_text())
    assert [r["kind"] for r in results["reproductions"]] == ["demonstration start", "new start"]
    assert (folder / "demonstrations.csv").read_text().startswith("# fml_drake demonstrations, format 2")
    assert "FML err mean" in (folder / "summary.txt").read_text()
    # the demonstrations turn the tool 60-90 degrees mid-way
    assert all(60 <= turn <= 90 for turn in results["demonstrations"]["largest_turn_from_pointing_down_deg"])


def test_pour_reproductions_reach_collision_free_and_follow_the_planned_orientation(pour):
    _, result = pour
    for reproduction in result.reproductions:
        run = reproduction.run
        assert run.reached, run.text
        assert run.execution.collision_free
        # executed against planned, at the same instant, over the whole run
        assert np.degrees(run.execution.orientation_error_to_plan_max) < 2.0
        assert reproduction.measures["fml_planned"]["largest_turn_from_start_deg"] > 60


def test_pour_orientation_error_from_a_demonstrations_start_meets_the_targets(pour):
    _, result = pour
    measures = result.reproductions[0].measures
    for method in ("fml_planned", "fml_executed"):
        assert measures[method]["orientation_error_mean_deg"] <= 5.0
        assert measures[method]["orientation_error_max_deg"] <= 15.0
    # the peer ran on the same demonstrations from the same start, to the same goal
    assert measures["dmp"]["goal_error_mm"] < 1.0 and measures["dmp"]["largest_turn_from_start_deg"] > 60


def test_the_whole_arm_check_checks_the_turned_tool(pour):
    from fml_drake.systems.check.whole_arm import check_joint_path

    _, result = pour
    run = result.reproductions[0].run
    station, final = run.station, run.final_plan
    verdict = run.verdict(final.id)
    # the check's rollout again (a pure function of the plan, the joints and the held pose)
    rollout = station.check.rollout(final, run.q_start, verdict.time, station.workcell.scene.X_WE(run.q_start))
    assert verdict.configurations == len(rollout.q)
    controller = station.workcell.controller
    checked = [controller.X_WE(q).rotation() for q in rollout.q[::10]]
    planned = [final.orientation_at_arc(s - final.arc_offset) for s in rollout.arc[::10]]
    errors = np.degrees([_angle(a, b) for a, b in zip(checked, planned)])
    assert errors.max() < 2.0
    turned = np.degrees([_angle(checked[0], R) for R in checked])
    assert turned.max() > 60
    assert check_joint_path(station.workcell.stages[0].checker, rollout.q).collision_free
    # holding the tool instead would have put the wrist elsewhere: the check saw the turned arm
    import dataclasses

    held = station.check.rollout(dataclasses.replace(final, orientations=None), run.q_start, verdict.time,
                                 station.workcell.scene.X_WE(run.q_start))
    assert np.max(np.abs(held.q - rollout.q)) > 0.5


def test_pour_figure_shows_four_panels(pour_run):
    from matplotlib.colors import same_color

    from fml_drake.systems.playback.figures import POUR_COLOURS

    out, result, figures = pour_run
    assert (out / "pour" / "figure.png").stat().st_size > 10_000
    (figure,) = [f for f in figures if f is not None]
    panels = figure.axes
    assert [axes.get_title()[:3] for axes in panels] == ["(a)", "(b)", "(c)", "(d)"]
    assert [axes.name for axes in panels] == ["3d", "3d", "3d", "rectilinear"]
    demonstrations = len(result.results["demonstrations"]["largest_turn_from_pointing_down_deg"])
    runs = len(result.reproductions)

    def lines(axes, colour):
        return sum(same_color(line.get_color(), colour) for line in axes.lines)

    # (a)-(c): the demonstrations, FML's and the DMP's motions, one line each
    assert lines(panels[0], POUR_COLOURS["demonstrations"]) == demonstrations
    assert lines(panels[1], POUR_COLOURS["fml"]) == runs
    assert lines(panels[2], POUR_COLOURS["dmp"]) == runs
    # (d): the turn along y of every one of them, in degrees
    assert [lines(panels[3], POUR_COLOURS[k]) for k in ("demonstrations", "fml", "dmp")] == [demonstrations, runs, runs]
    assert "(deg)" in panels[3].get_ylabel() and "y (cm)" in panels[3].get_xlabel()


@pytest.mark.slow
def test_pour_from_the_command_line_meets_the_targets(tmp_path):
    from fml_drake.cli import main

    assert main(["experiment", "pour", "--out", str(tmp_path), "--no-html"]) == 0
    results = json.loads((tmp_path / "pour" / "results.json").read_text())
    targets = results["summary"]["targets"]
    assert targets["mean_met"] and targets["max_met"]
    assert all(r["status"] == "reached" for r in results["reproductions"])
    assert all(r["fml_executed"]["orientation_to_plan_max_deg"] < 2.0 for r in results["reproductions"])
    assert all(r["fml_executed"]["collision_free_every_step"] for r in results["reproductions"])


@pytest.mark.slow
def test_pour_playback_screenshot_shows_the_box_the_tool_and_the_paths(tmp_path):
    from _systems_support import check_screenshot
    from fml_drake.systems.runs.pour import run_pour

    run_pour(tmp_path, html=True, rrd=False, figure=False, resolution=0.02, starts=(0,))
    check_screenshot(tmp_path / "pour" / "playback_1.html")
