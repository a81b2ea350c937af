"""Simulated kinesthetic teaching, the recorder and the demonstration file format."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from fml_drake.systems.teaching import kinesthetic as mut
from fml_drake.systems.teaching.demonstrations import Demonstrations, load_demonstrations, save_demonstrations
from fml_drake.systems.station.diagram import make_workcell

HOME_TOOL_W = np.array([0.2514, 0.93765, 1.07365])  # tool tip at the default scene's home pose


@pytest.fixture(scope="module")
def workcell():
    return make_workcell("default", resolution=0.03)


def test_recorder_drops_repeated_points_and_samples_the_tool_pose(workcell):
    # the recorder only needs the plant's kinematics: the plant lives in its own diagram
    scene = workcell.scene
    builder = DiagramBuilder()
    q0 = scene.q_home
    q1 = q0 + np.array([0.3, -0.2, 0.25, 0.1, -0.2, 0.4])
    # still for 0.5 s, moving for 0.5 s, still for 0.5 s
    breaks = [0.0, 0.5, 1.0, 1.5]
    knots = np.stack([q0, q0, q1, q1], axis=1)
    trajectory = PiecewisePolynomial.FirstOrderHold(breaks, knots)
    source = builder.AddSystem(TrajectorySource(trajectory, output_derivative_order=1))
    period = 0.02
    dut = builder.AddSystem(mut.ToolPoseRecorder(plant=scene.plant, robot=scene.robot, base_frame=scene.base_frame,
                                                     tool_frame=scene.tool_frame, period=period, repeat_tolerance=1e-6))
    builder.Connect(source.get_output_port(), dut.GetInputPort("robot_state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.5)
    samples = dut.GetOutputPort("demonstration").Eval(dut.GetMyContextFromRoot(simulator.get_context()))
    times, points, quaternions = samples[:, 0], samples[:, 1:4], samples[:, 4:]
    # one sample for each still phase, one per period while moving: 76 sampling instants -> 1 + 25 + 1 kept
    assert 24 <= len(points) <= 27
    assert np.all(np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6)
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    assert np.all(times[1:] > 0.5 - 1e-9) and np.all(times <= 1.0 + period)
    # every kept sample is the tool pose, in the base frame, at its sample time
    context = scene.plant.CreateDefaultContext()
    for t, p, q in zip(times, points, quaternions):
        scene.plant.SetPositions(context, trajectory.value(t).ravel())
        expected = scene.plant.CalcRelativeTransform(context, scene.base_frame, scene.tool_frame)
        np.testing.assert_allclose(p, expected.translation(), atol=1e-12)
        turn = RotationMatrix(Quaternion(q)).InvertAndCompose(expected.rotation()).ToAngleAxis().angle()
        assert turn < 1e-9
    # unit quaternions, each in the hemisphere of the one before (q and -q are the same turn)
    np.testing.assert_allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(quaternions[1:] * quaternions[:-1], axis=1) > 0)


def test_recorder_rejects_bad_parameters(workcell):
    scene = workcell.scene
    with pytest.raises(ValueError, match="period must be a positive"):
        mut.ToolPoseRecorder(plant=scene.plant, robot=scene.robot, base_frame=scene.base_frame,
                                 tool_frame=scene.tool_frame, period=0.0)


VIA = [HOME_TOOL_W + [0.0, 0.12, 0.02], HOME_TOOL_W + [0.04, 0.22, -0.08]]


@pytest.fixture(scope="module")
def demonstration(workcell):
    return mut.teach(workcell, VIA, speed=0.12, period=0.02, tremor=0.002, seed=3)


def test_recorded_points_lie_on_the_simulated_tool_path(demonstration):
    r = demonstration
    assert len(r.points_B) > 20
    # samples are taken at plant steps, so each is (to rounding) a point of the tool trace
    gaps = np.min(np.linalg.norm(r.points_W[:, None, :] - r.tool_trace_W[None, :, :], axis=2), axis=1)
    assert gaps.max() < 1e-9
    # base frame and world frame agree through X_WB
    np.testing.assert_allclose([r.X_WB.multiply(p) for p in r.points_B], r.points_W, atol=1e-12)
    np.testing.assert_allclose(r.hand_W[-1], VIA[-1], atol=1e-12)
    assert len(r.tool_trace_W) == len(r.hand_W) == len(r.q_trace)
    # the hand really pulled the tool to the last via-point (within the spring's lag)
    assert np.linalg.norm(r.tool_trace_W[-1] - VIA[-1]) < 0.02
    assert np.all(np.linalg.norm(np.diff(r.points_B, axis=0), axis=1) > 1e-4)


def test_a_free_move_is_not_stuck(demonstration):
    r = demonstration
    assert not r.stuck
    assert r.end_gap == pytest.approx(np.linalg.norm(r.points_W[-1] - VIA[-1]))
    assert r.end_gap < mut.STUCK_END_GAP


def test_a_hand_pulling_the_tool_into_a_box_is_reported_stuck(workcell):
    # the default scene's 10 x 10 x 20 cm box stands at (0.30, 1.10) on the table (top at
    # z = 1.00 m); the hand goes on down into it, the arm stops on its top
    inside = [0.30, 1.10, 0.92]
    r = mut.teach(workcell, [HOME_TOOL_W + [0.03, 0.10, 0.0], inside], speed=0.12, time_step=0.004)
    assert r.stuck
    assert r.end_gap > 0.05
    assert r.end_gap == pytest.approx(np.linalg.norm(r.points_W[-1] - inside))
    # the same move with a looser threshold is not flagged
    loose = mut.teach(workcell, [HOME_TOOL_W + [0.03, 0.10, 0.0], inside], speed=0.12, time_step=0.004,
                      stuck_gap=1.0)
    assert not loose.stuck and loose.end_gap == pytest.approx(r.end_gap)


def test_slower_teaching_records_more_and_more_precise_points(workcell):
    from fml_drake.systems.check.whole_arm import distance_to_polyline

    slow, fast = (mut.teach(workcell, VIA, speed=v, period=0.02, time_step=0.004) for v in (0.06, 0.18))
    # the same path at a third of the speed takes about three times as long to draw (paper, Fig. 10)
    assert len(slow.points_B) > 2.0 * len(fast.points_B)
    # and the arm, dragged by a spring, follows the drawn path more closely when slow
    drawn = np.vstack([HOME_TOOL_W, VIA])
    assert distance_to_polyline(slow.points_W, drawn).max() < distance_to_polyline(fast.points_W, drawn).max()


def test_tremor_is_seeded():
    a = mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1, tremor=0.003, seed=5)
    b = mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1, tremor=0.003, seed=5)
    c = mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1, tremor=0.003, seed=6)
    smooth = mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1)
    ts = np.linspace(0, a.duration, 50)
    pa, pb, pc, ps = (np.array([h.position(t) for t in ts]) for h in (a, b, c, smooth))
    np.testing.assert_array_equal(pa, pb)
    assert np.abs(pa - pc).max() > 1e-4
    assert 1e-4 < np.abs(pa - ps).max() <= 0.003 + 1e-12
    np.testing.assert_allclose(ps[-1], VIA[-1])


def test_a_hand_path_with_orientations_turns_from_via_point_to_via_point():
    turns = [RotationMatrix(RollPitchYaw(np.radians(rpy))) for rpy in ([180, 0, 90], [180, 40, 90], [150, 40, 90])]
    dut = mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1, orientations=turns)
    assert dut.turns and not mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1).turns

    def angle(a, b):
        return a.InvertAndCompose(b).ToAngleAxis().angle()

    assert angle(dut.orientation(0.0), turns[0]) < 1e-12 and angle(dut.orientation(dut.duration), turns[2]) < 1e-12
    # at the time the hand passes the middle via-point, its orientation
    ts = np.linspace(0.0, dut.duration, 2001)
    middle = ts[np.argmin([np.linalg.norm(dut.position(t) - VIA[0]) for t in ts])]
    assert angle(dut.orientation(middle), turns[1]) < 1e-3
    # half-way along the first segment, half-way through the first turn (slerp by arc length)
    half = ts[np.argmin([abs(dut.arc_length(t) - 0.5 * dut.cumulative[1]) for t in ts])]
    assert angle(dut.orientation(half), turns[0]) == pytest.approx(np.radians(20), abs=1e-3)
    with pytest.raises(ValueError, match="2 orientations for 3 via-points"):
        mut.HandPath(np.vstack([HOME_TOOL_W, VIA]), speed=0.1, orientations=turns[:2])


def test_teaching_with_orientations_records_the_turned_tool(workcell):
    turned = [RotationMatrix(RollPitchYaw(np.radians(rpy))) for rpy in ([180, 0, 90], [180, 45, 90])]
    r = mut.teach(workcell, VIA, speed=0.12, time_step=0.004, via_orientations_W=turned)
    R_WB = r.X_WB.rotation()
    recorded = [R_WB @ RotationMatrix(Quaternion(q)) for q in r.orientations_B]
    home = workcell.scene.X_WE(workcell.scene.q_home).rotation()
    tilt = np.degrees([home.InvertAndCompose(R).ToAngleAxis().angle() for R in recorded])
    # the hand turns the tool 45 degrees; the arm follows its grip to within a few degrees at rest
    assert tilt[0] < 1.0 and tilt[-1] == pytest.approx(45.0, abs=3.0)
    assert np.degrees(turned[1].InvertAndCompose(recorded[-1]).ToAngleAxis().angle()) < 3.0
    assert np.all(np.diff(tilt[tilt.argmax():]) < 1.0)  # no swing back once turned
    assert not r.stuck


def test_hand_path_rejects_bad_input():
    with pytest.raises(ValueError, match="teaching speed must be a positive"):
        mut.HandPath(VIA, speed=0.0)
    with pytest.raises(ValueError, match="at least two distinct points"):
        mut.HandPath([VIA[0], VIA[0]], speed=0.1)


def test_demonstration_file_round_trip(tmp_path, demonstration):
    demos = Demonstrations(paths=[demonstration.points_B, demonstration.points_B[::2]],
                           times=[demonstration.times, None], frame="base", X_WB=demonstration.X_WB)
    path = save_demonstrations(tmp_path / "demos.csv", demos)
    # without orientations, the file is format 1 as it always was
    assert path.read_text().splitlines()[0] == "# fml_drake demonstrations, format 1"
    assert "demo,t,x,y,z" in path.read_text().splitlines()
    loaded = load_demonstrations(path)
    assert loaded.orientations == [None, None] and not loaded.carry_orientations
    assert loaded.frame == "base" and len(loaded.paths) == 2
    np.testing.assert_allclose(loaded.paths[0], demos.paths[0], atol=1e-9)
    np.testing.assert_allclose(loaded.times[0], demos.times[0], atol=1e-6)
    assert loaded.times[1] is None
    np.testing.assert_allclose(loaded.X_WB.GetAsMatrix4(), demos.X_WB.GetAsMatrix4(), atol=1e-11)
    np.testing.assert_allclose(loaded.in_world()[0], demonstration.points_W, atol=1e-8)


def test_demonstration_file_with_orientations_round_trip(tmp_path, demonstration):
    q = demonstration.orientations_B
    flipped = q * np.where(np.arange(len(q)) % 2 == 0, 1.0, -1.0)[:, None]  # the same orientations
    demos = Demonstrations(paths=[demonstration.points_B, demonstration.points_B[:5]],
                           times=[demonstration.times, None], frame="base", X_WB=demonstration.X_WB,
                           orientations=[flipped, None])
    path = save_demonstrations(tmp_path / "demos.csv", demos)
    lines = path.read_text().splitlines()
    assert lines[0] == "# fml_drake demonstrations, format 2" and "demo,t,x,y,z,qw,qx,qy,qz" in lines
    loaded = load_demonstrations(path)
    assert loaded.orientations[1] is None
    np.testing.assert_allclose(loaded.orientations[0], flipped, atol=2e-9)
    np.testing.assert_allclose(loaded.paths[0], demos.paths[0], atol=1e-9)
    # in W: R_WE = R_WB R_BE, sample by sample
    R_WB = demonstration.X_WB.rotation()
    for q_W, q_B in zip(loaded.orientations_in_world()[0][::25], q[::25]):
        expected = R_WB @ RotationMatrix(Quaternion(q_B))
        assert RotationMatrix(Quaternion(q_W)).InvertAndCompose(expected).ToAngleAxis().angle() < 1e-8


def test_demonstration_file_errors_name_the_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("# fml_drake demonstrations, format 1\ndemo,t,x,y,z\n0,0.0,1,2,3\n0,0.1,1,two,3\n")
    with pytest.raises(ValueError, match=r"bad.csv:4: not numbers"):
        load_demonstrations(path)
    path.write_text("demo,t,x,y\n")
    with pytest.raises(ValueError, match="expected the header"):
        load_demonstrations(path)
    path.write_text("# frame: base\ndemo,t,x,y,z\n0,,1,2,3\n0,,1,2,4\n")
    with pytest.raises(ValueError, match="carry no X_WB"):
        load_demonstrations(path).in_world()


@pytest.mark.parametrize("rows, match", [
    ("0,0,1,2,3,1,0,0,0\n0,0.1,1,2,4,1,0,,0\n", r"bad.csv:3: give all four of qw,qx,qy,qz or none"),
    ("0,0,1,2,3,1,0,0,0\n0,0.1,1,2,4,,,,\n", "demonstration 0 has orientations on some of its rows only"),
    ("0,0,1,2,3,0,0,0,0\n0,0.1,1,2,4,1,0,0,0\n", "bad.csv: demonstration 0's orientations holds non-finite or zero"),
    ("0,0,1,2,3,1,0,0\n", r"bad.csv:2: expected 9 comma-separated fields, got 8"),
])
def test_bad_orientation_columns_name_the_file_and_the_problem(tmp_path, rows, match):
    path = tmp_path / "bad.csv"
    path.write_text("demo,t,x,y,z,qw,qx,qy,qz\n" + rows)
    with pytest.raises(ValueError, match=match):
        load_demonstrations(path)


def test_a_pose_that_is_not_a_rigid_transform_is_refused():
    with pytest.raises(TypeError, match="X_WB must be a RigidTransform"):
        Demonstrations(paths=[np.zeros((2, 3)) + [[0, 0, 0], [0, 0, 1]]], frame="base", X_WB=np.eye(4))
    from fml_drake.systems.teaching.demonstrations import pose_from_xyz_quaternion

    with pytest.raises(ValueError, match="quaternion must be finite and non-zero"):
        pose_from_xyz_quaternion([0, 0, 0, 0, 0, 0, 0])


def test_the_task_is_taught_from_home_or_from_each_first_via_point():
    from fml_drake.systems.scenario.schema import load_scenario

    # experiment 4's five vertical moves start at their first via-point, the arm placed there by IK
    workcell = make_workcell("segregated_data", resolution=0.03)
    scenario = workcell.scenario
    scenario.task.demonstrations = scenario.task.demonstrations[:2]
    taught = mut.teach_task(workcell)
    for demo, result, q_start in zip(scenario.task.demonstrations, taught.results, taught.start_configurations):
        np.testing.assert_allclose(workcell.scene.X_WE(q_start).translation(), demo.via_points[0], atol=2e-5)
        assert not result.stuck
    assert taught.demonstrations.frame == "base" and taught.demonstrations.X_WB is workcell.scene.X_WB
    assert taught.min_clearance > 0.0
    assert load_scenario("default").task.teach_from == "home"
