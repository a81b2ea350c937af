"""Simulated kinesthetic teaching (paper section 3.1).

The arm is compliant: its controller only cancels gravity at the measured configuration
(Drake's ``InverseDynamics`` in gravity-compensation mode), and the joints have viscous
damping, nothing else. A virtual hand, a
spatial spring-damper between a moving grip pose and the tool, pulls the tool along the path
a person would draw through a few via-points, at a chosen speed, optionally with a seeded
hand tremor; via-points may carry an orientation, and the hand then turns the tool from one
to the next as it pulls (slerp along the path), or else holds the orientation it gripped the
tool with. A recorder samples the tool's pose at a fixed period ``T``, drops repeated
points and expresses the samples in the robot base frame B, like the paper's ROS logger.

:func:`teach_task` teaches a scenario's whole task: each move starts at the arm's home pose,
or at the move's first via-point (the arm placed there by inverse kinematics); a move the arm
gets stuck on is taught again starting in the posture its end needs.

Frames: W world (= grid frame), B robot base, E tool tip, G the grip (hand) pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import VectorLogSink
from pydrake.trajectories import PiecewiseQuaternionSlerp

from fml_drake.orientation import consistent_signs
from fml_drake.systems.check.whole_arm import min_clearance
from fml_drake.systems.teaching.demonstrations import Demonstrations
from fml_drake.systems.station.kinematics import solve_tool_position_ik
from fml_drake.systems.station.lifetime import release_diagram
from fml_drake.systems.scenario.scene import add_scene, scene_directives

__all__ = [
    "HandPath",
    "VirtualHand",
    "ToolPoseRecorder",
    "Taught",
    "TeachingResult",
    "teach",
    "teach_task",
    "STUCK_END_GAP",
    "TURNING_GRIP",
]

# m: a taught move whose recording ends further than this from its last via-point got stuck
# (the arm caught on the scene or on itself); the compliant arm's lag at the end of a free
# move is under 1.5 cm.
STUCK_END_GAP = 0.02
# N m/rad, N m s/rad: the grip of a hand that turns the tool (via-points with orientations). The
# holding grip's 3 N m/rad lets the tool lag a 75 degree turn by 11 degrees and sway 9 degrees
# where it should not turn; 10 N m/rad lags 3 degrees and sways 3. The hand's force is explicit
# (computed at the start of each plant step) and the wrist's inertia small: 20 N m/rad, or a
# damping of 0.2 N m s/rad with a 4 ms step, make the tool spin.
TURNING_GRIP = (10.0, 0.05)


class HandPath:
    """Where a person's hand is over time: through via-points at a speed, with tremor.

    The hand moves along the polyline of the via-points at ``speed`` (m/s), accelerating
    and braking smoothly over ``ramp_time`` seconds at both ends, then rests at the last
    via-point. Tremor is a sum of three sinusoids per axis at 4-9 Hz (physiological tremor)
    with random phases and amplitudes up to ``tremor`` metres, drawn from ``seed``. With
    ``orientations``, the hand's orientation turns from each via-point's to the next one's
    (slerp by arc length along the segment between them); a via-point repeating the one
    before it is dropped, with its orientation.

    Args:
        via_points: (n >= 2, 3) hand positions in W, metres.
        speed: cruising speed in m/s (> 0).
        ramp_time: seconds to reach cruising speed (>= 0).
        tremor: tremor amplitude in metres (>= 0).
        seed: seed of the tremor's random phases.
        orientations: None, or one RotationMatrix (the hand's R_WG) per via-point.
    """

    def __init__(self, via_points, *, speed: float, ramp_time: float = 0.4, tremor: float = 0.0, seed: int = 0,
                 orientations=None):
        points = np.asarray(via_points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
            raise ValueError(f"via_points must have shape (n >= 2, 3), got {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("via_points contain NaN or infinite values")
        if not (np.isfinite(speed) and speed > 0):
            raise ValueError(f"teaching speed must be a positive number of m/s, got {speed}")
        if ramp_time < 0 or tremor < 0:
            raise ValueError("ramp_time and tremor must be >= 0")
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        keep = np.concatenate([[True], steps > 1e-9])
        self.points = points[keep]
        if len(self.points) < 2:
            raise ValueError("via_points must contain at least two distinct points")
        self.cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])
        self._turning = None
        if orientations is not None:
            if len(orientations) != len(points):
                raise ValueError(f"{len(orientations)} orientations for {len(points)} via-points")
            kept = [RotationMatrix(R) for R, k in zip(orientations, keep) if k]
            self._turning = PiecewiseQuaternionSlerp(list(self.cumulative), kept)
        self.length = float(self.cumulative[-1])
        self.speed = float(speed)
        # with a linear speed ramp over ramp_time at both ends, the motion lasts L/v + ramp
        self.ramp_time = float(min(ramp_time, self.length / self.speed))
        self.duration = self.length / self.speed + self.ramp_time
        rng = np.random.default_rng(seed)
        self._frequencies = rng.uniform(4.0, 9.0, size=(3, 3))
        self._phases = rng.uniform(0, 2 * np.pi, size=(3, 3))
        self._amplitudes = tremor * rng.uniform(0.3, 1.0, size=(3, 3)) / 3.0
        self._trembles = bool(np.any(self._amplitudes))

    def arc_length(self, t: float) -> float:
        v, ramp, total = self.speed, self.ramp_time, self.duration
        if t <= 0:
            return 0.0
        if t >= total:
            return self.length
        if ramp > 0 and t < ramp:
            return 0.5 * v * t * t / ramp
        if ramp > 0 and t > total - ramp:
            return self.length - 0.5 * v * (total - t) ** 2 / ramp
        return v * (t - 0.5 * ramp)

    def position(self, t: float) -> np.ndarray:
        s = self.arc_length(t)
        i = min(max(int(np.searchsorted(self.cumulative, s, side="right")) - 1, 0), len(self.points) - 2)
        span = self.cumulative[i + 1] - self.cumulative[i]
        u = 0.0 if span <= 0 else (s - self.cumulative[i]) / span
        p = (1 - u) * self.points[i] + u * self.points[i + 1]
        if self._trembles:
            # tremor fades in and out with the motion so the hand starts and ends at rest
            envelope = np.sin(np.pi * min(max(t / self.duration, 0.0), 1.0))
            p = p + envelope * np.sum(self._amplitudes * np.sin(2 * np.pi * self._frequencies * t + self._phases), axis=1)
        return p

    @property
    def turns(self) -> bool:
        """Whether the via-points carry orientations (else the hand holds its grip's)."""
        return self._turning is not None

    def orientation(self, t: float) -> RotationMatrix:
        """The hand's orientation R_WG at time ``t`` (only when :attr:`turns`)."""
        return RotationMatrix(self._turning.orientation(self.arc_length(t)))


class VirtualHand(LeafSystem):
    """
    .. pydrake_system::

        name: VirtualHand
        input_ports:
        - robot_state
        output_ports:
        - applied_spatial_force

    A spatial spring-damper pulling the tool towards a moving grip pose.

    The force ``K (p_WG - p_WE) - C v_WE`` and torque ``Kr theta_k - Cr w_WB`` (angle-axis
    of the orientation error) act at the tool tip on the tool's body. The grip's orientation
    is the hand path's (:meth:`HandPath.orientation`) when its via-points carry orientations,
    else ``R_WG``.

    The tool body's pose and velocity come from ``robot_state`` (the robot's positions then
    velocities) through the plant's kinematics on a context of this system's own.

    Args:
        plant: the finalized MultibodyPlant.
        robot: the robot's model instance.
        tool_frame: frame E whose origin the hand holds.
        hand_path: a :class:`HandPath` (grip position in W over time).
        R_WG: grip orientation held during the demonstration (RotationMatrix), unless the
            hand path turns.
        stiffness, damping: translational gains (N/m, N s/m).
        rotational_stiffness, rotational_damping: rotational gains (N m/rad, N m s/rad).
    """

    def __init__(
        self,
        *,
        plant,
        robot,
        tool_frame,
        hand_path: HandPath,
        R_WG: RotationMatrix,
        stiffness: float = 600.0,
        damping: float = 40.0,
        rotational_stiffness: float = 3.0,
        rotational_damping: float = 0.04,
    ):
        super().__init__()
        self._plant, self._robot = plant, robot
        self._plant_context = plant.CreateDefaultContext()
        self._body = tool_frame.body()
        self._body_index = self._body.index()
        self._p_BE = tool_frame.GetFixedPoseInBodyFrame().translation()
        self._hand_path = hand_path
        self._R_WG = RotationMatrix(R_WG)
        self._gains = (stiffness, damping, rotational_stiffness, rotational_damping)
        size = plant.num_positions(robot) + plant.num_velocities(robot)
        self._state_port = self.DeclareVectorInputPort("robot_state", BasicVector(size))
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_force,
        )

    def _calc_force(self, context, output):
        self._plant.SetPositionsAndVelocities(self._plant_context, self._robot, self._state_port.Eval(context))
        X_WB = self._body.EvalPoseInWorld(self._plant_context)
        V_WB = self._body.EvalSpatialVelocityInWorld(self._plant_context)
        K, C, Kr, Cr = self._gains
        p_WE = X_WB.multiply(self._p_BE)
        w_WB = V_WB.rotational()
        v_WE = V_WB.translational() + _cross(w_WB, X_WB.rotation().multiply(self._p_BE))
        p_WG = self._hand_path.position(context.get_time())
        force = K * (p_WG - p_WE) - C * v_WE
        R_WG = self._hand_path.orientation(context.get_time()) if self._hand_path.turns else self._R_WG
        angle_axis = (R_WG @ X_WB.rotation().inverse()).ToAngleAxis()
        torque = Kr * angle_axis.angle() * angle_axis.axis() - Cr * w_WB
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body_index
        applied.p_BoBq_B = self._p_BE
        applied.F_Bq_W = SpatialForce(tau=torque, f=force)
        output.set_value([applied])


def _cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (the products np.cross forms, without its array machinery)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class ToolPoseRecorder(LeafSystem):
    """
    .. pydrake_system::

        name: ToolPoseRecorder
        input_ports:
        - robot_state
        output_ports:
        - demonstration

    Samples the tool pose at a fixed period, in the robot base frame, without repeats.

    Every ``period`` seconds the tool pose ``X_BE`` is computed from the robot state
    (positions then velocities of the robot model instance). A sample whose position is closer
    than ``repeat_tolerance`` to the last kept sample's counts as a repeated point and is
    dropped, whatever its orientation: the learner attaches orientations to positions, so a
    tool turning on the spot has no new position to attach the turn to. The
    ``demonstration`` output is an array (N, 8) of rows ``t, x, y, z, qw, qx, qy, qz``
    (the orientation ``R_BE`` as a unit quaternion, each agreeing in sign with the one before).

    Args:
        plant: the finalized MultibodyPlant holding the robot.
        robot: the robot's model instance.
        base_frame: frame B the samples are expressed in.
        tool_frame: frame E whose pose is recorded.
        period: sampling period T in seconds.
        repeat_tolerance: distance (m) under which a sample repeats the previous one.
    """

    def __init__(self, *, plant, robot, base_frame, tool_frame, period: float = 0.02, repeat_tolerance: float = 1e-4):
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"recorder period must be a positive number of seconds, got {period}")
        if not (np.isfinite(repeat_tolerance) and repeat_tolerance >= 0):
            raise ValueError(f"repeat_tolerance must be >= 0 metres, got {repeat_tolerance}")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._robot = robot
        self._base_frame = base_frame
        self._tool_frame = tool_frame
        self._tolerance = float(repeat_tolerance)
        self.period = float(period)
        n = plant.num_positions(robot) + plant.num_velocities(robot)
        self._state_port = self.DeclareVectorInputPort("robot_state", BasicVector(n))
        self._samples_index = self.DeclareAbstractState(AbstractValue.Make(np.zeros((0, 8))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._sample)
        self.DeclareAbstractOutputPort(
            "demonstration", lambda: AbstractValue.Make(np.zeros((0, 8))), self._output_samples
        )

    def _sample(self, context, state):
        x = self._state_port.Eval(context)
        self._plant.SetPositions(self._plant_context, self._robot, x[: self._plant.num_positions(self._robot)])
        X_BE = self._plant.CalcRelativeTransform(self._plant_context, self._base_frame, self._tool_frame)
        p_BE = X_BE.translation()
        samples = context.get_abstract_state(self._samples_index).get_value()
        if len(samples) and np.linalg.norm(samples[-1, 1:4] - p_BE) <= self._tolerance:
            return EventStatus.DidNothing()
        row = np.concatenate([[context.get_time()], p_BE, X_BE.rotation().ToQuaternion().wxyz()])[None, :]
        state.get_mutable_abstract_state(self._samples_index).set_value(np.vstack([samples, row]))
        return EventStatus.Succeeded()

    def _output_samples(self, context, output):
        samples = context.get_abstract_state(self._samples_index).get_value().copy()
        if len(samples):
            samples[:, 4:] = consistent_signs(samples[:, 4:])
        output.set_value(samples)


@dataclass
class TeachingResult:
    """One simulated demonstration.

    Attributes:
        points_B: recorded tool positions in the base frame, (N, 3).
        times: sample times (N,), seconds.
        points_W: the same points in W, (N, 3).
        orientations_B: recorded tool orientations R_BE, unit quaternions (w, x, y, z), (N, 4).
        tool_trace_W: the tool's simulated position at every plant step, (M, 3), in W.
        hand_W: the hand (grip) position at those steps, (M, 3).
        X_WB: base pose (RigidTransform).
        q_final: joint positions at the end, (nq,).
        q_trace: joint positions at every plant step, (M, nq).
        end_gap: distance (m) from the last recorded point to the last via-point.
        stuck: the virtual hand got stuck: ``end_gap`` exceeds the ``stuck_gap`` the move
            was taught with (the arm did not follow the hand to the end of its path).
    """

    points_B: np.ndarray
    times: np.ndarray
    points_W: np.ndarray
    tool_trace_W: np.ndarray
    hand_W: np.ndarray
    X_WB: RigidTransform
    q_final: np.ndarray
    q_trace: np.ndarray | None = None
    end_gap: float = float("nan")
    stuck: bool = False
    orientations_B: np.ndarray | None = None


def _compliant(damping: list):
    """The arm as a person feels it with gravity compensated: viscous joint damping only (one
    value per joint of the arm, N m s/rad)."""

    def apply(plant, robot):
        joints = [plant.get_joint(index) for index in plant.GetJointIndices(robot)
                  if plant.get_joint(index).num_velocities() == 1]
        if len(joints) != len(damping):
            raise ValueError(f"the robot's teaching_damping has {len(damping)} values for {len(joints)} joints")
        for joint, value in zip(joints, damping):
            joint.set_default_damping_vector([float(value)])

    return apply


def _teaching_diagram(workcell, hand_path: HandPath, q0, *, time_step: float, period: float, repeat_tolerance: float):
    """Plant (scene as taught, compliant arm) + virtual hand + recorder + gravity compensation."""
    builder = DiagramBuilder()
    robot = workcell.scenario.robot
    scene = add_scene(builder, scene_directives(workcell.scenario, ()), robot=robot, time_step=time_step,
                      before_finalize=_compliant(robot.teaching_damping))
    plant = scene.plant
    X_WE0 = scene.X_WE(q0)
    grip = {}
    if hand_path.turns:
        grip = dict(rotational_stiffness=TURNING_GRIP[0], rotational_damping=TURNING_GRIP[1])
    hand = builder.AddSystem(VirtualHand(plant=plant, robot=scene.robot, tool_frame=scene.tool_frame,
                                         hand_path=hand_path, R_WG=X_WE0.rotation(), **grip))
    hand.set_name("virtual_hand")
    builder.Connect(plant.get_state_output_port(scene.robot), hand.GetInputPort("robot_state"))
    builder.Connect(hand.GetOutputPort("applied_spatial_force"), plant.get_applied_spatial_force_input_port())
    recorder = builder.AddSystem(ToolPoseRecorder(plant=plant, robot=scene.robot, base_frame=scene.base_frame,
                                                      tool_frame=scene.tool_frame, period=period,
                                                      repeat_tolerance=repeat_tolerance))
    recorder.set_name("recorder")
    builder.Connect(plant.get_state_output_port(scene.robot), recorder.GetInputPort("robot_state"))
    # the arm's own controller cancels gravity at the measured configuration, nothing more
    # (Drake's InverseDynamics in gravity-compensation mode: the arm is the plant's only mobility)
    compensation = builder.AddSystem(InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    compensation.set_name("gravity_compensation")
    builder.Connect(plant.get_state_output_port(scene.robot), compensation.get_input_port_estimated_state())
    builder.Connect(compensation.get_output_port_generalized_force(), plant.get_actuation_input_port(scene.robot))
    log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(scene.robot), time_step))
    builder.Connect(plant.get_state_output_port(scene.robot), log.get_input_port())
    return builder.Build(), scene, recorder, log


def teach(
    workcell,
    via_points_W,
    *,
    speed: float = 0.10,
    period: float = 0.02,
    tremor: float = 0.0,
    seed: int = 0,
    q_start=None,
    time_step: float = 0.002,
    repeat_tolerance: float = 1e-4,
    settle_time: float = 0.3,
    stuck_gap: float = STUCK_END_GAP,
    via_orientations_W=None,
) -> TeachingResult:
    """Simulate one kinesthetic demonstration in the scene as taught (no ``late_*`` model).

    The hand grips the tool where it is (at ``q_start``, default the scenario's home pose),
    then moves through ``via_points_W`` at ``speed``; the grip keeps the tool orientation it
    found, or turns it to each via-point's ``via_orientations_W`` in turn. The simulation
    runs until the hand has rested ``settle_time`` s at the end.

    Args:
        workcell: the scenario's :class:`~fml_drake.systems.station.diagram.Workcell`.
        via_points_W: (n, 3) via-points in W, metres; the hand's path starts at the tool.
        speed: teaching speed, m/s (slower teaching gives more samples, paper Fig. 10).
        period: recorder sampling period T, s.
        tremor: hand tremor amplitude, m.
        seed: tremor seed.
        q_start: initial joint positions (nq,), default the scenario's home.
        time_step: plant time step, s.
        repeat_tolerance: recorder's repeated-point distance, m.
        settle_time: seconds simulated after the hand stops.
        stuck_gap: end gap (m) above which the result is marked ``stuck``.
        via_orientations_W: None, or one tool orientation R_WE (RotationMatrix) per via-point.
    """
    home = workcell.scene.q_home
    q0 = home if q_start is None else np.asarray(q_start, dtype=float)
    if q0.shape != home.shape:
        raise ValueError(f"q_start must have shape {home.shape}, got {q0.shape}")
    via = np.asarray(via_points_W, dtype=float)
    X_WE0 = workcell.scene.X_WE(q0)
    turns = None if via_orientations_W is None else [X_WE0.rotation()] + list(via_orientations_W)
    hand_path = HandPath(np.vstack([X_WE0.translation()[None, :], via]), speed=speed, tremor=tremor, seed=seed,
                         orientations=turns)
    diagram, scene, recorder, log = _teaching_diagram(workcell, hand_path, q0, time_step=time_step, period=period,
                                                      repeat_tolerance=repeat_tolerance)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    scene.plant.SetPositions(scene.plant.GetMyMutableContextFromRoot(context), scene.robot, q0)
    steps = int(np.ceil((hand_path.duration + settle_time) / time_step))
    simulator.Initialize()
    simulator.AdvanceTo(steps * time_step)
    logged = log.FindLog(context)
    # the state after each plant step (the log also holds the initial state, at t = 0); copies,
    # so that nothing returned refers to the diagram, released below
    step_times = np.array(logged.sample_times()[1:])
    q_trace = np.array(logged.data().T[1:, : scene.plant.num_positions(scene.robot)])
    samples = np.array(recorder.GetOutputPort("demonstration").Eval(recorder.GetMyContextFromRoot(context)))
    points_B = samples[:, 1:4]
    X_WB = RigidTransform(scene.X_WB)
    points_W = points_B @ X_WB.rotation().matrix().T + X_WB.translation()
    end_gap = float(np.linalg.norm(points_W[-1] - via[-1])) if len(points_W) else float("inf")
    result = TeachingResult(
        points_B=points_B, times=samples[:, 0], points_W=points_W,
        tool_trace_W=scene.tool_positions(q_trace),
        hand_W=np.asarray([hand_path.position(t) for t in step_times]),
        X_WB=X_WB, q_final=q_trace[-1].copy(), q_trace=q_trace, end_gap=end_gap, stuck=bool(end_gap > stuck_gap),
        orientations_B=samples[:, 4:8],
    )
    # pydrake would keep the teaching diagram, its plant and scene graph alive for good (its Python
    # systems' callbacks; fml_drake.systems.station.lifetime): teaching one move after another
    # in a process grew it by each
    del simulator, context, logged, recorder, log
    release_diagram(diagram)
    return result


@dataclass
class Taught:
    """A scenario's task, taught.

    Attributes:
        results: one TeachingResult per demonstration.
        demonstrations: the recordings, base frame, with ``X_WB``.
        start_configurations: (nq,) where the arm was when each move began.
        seconds: wall time of the teaching.
        min_clearance: smallest arm-environment distance (m) while teaching, every 20th step.
    """

    results: list
    demonstrations: Demonstrations
    start_configurations: list = field(default_factory=list)
    seconds: float = 0.0
    min_clearance: float | None = None

    @property
    def end_gaps(self) -> list:
        return [r.end_gap for r in self.results]


def teach_task(workcell) -> Taught:
    """Teach every demonstration of ``workcell.scenario.task`` (see the module docstring)."""
    started = time.perf_counter()
    task = workcell.scenario.task
    results, starts = [], []
    for i, demo in enumerate(task.demonstrations):
        options = dict(speed=demo.speed, tremor=demo.tremor, seed=i if demo.seed is None else demo.seed,
                       time_step=task.teaching_time_step, via_orientations_W=demo.via_orientations())
        if task.teach_from == "home":
            result, q_start = teach(workcell, demo.via_points, **options), workcell.scene.q_home
        else:
            result, q_start = _teach_from_first_via_point(workcell, demo.via_points, i, options)
        results.append(result)
        starts.append(q_start)
    demonstrations = Demonstrations(paths=[r.points_B for r in results], times=[r.times for r in results],
                                    frame="base", X_WB=workcell.scene.X_WB,
                                    orientations=[r.orientations_B for r in results])
    checker = workcell.taught.checker
    clearance = min(min_clearance(checker, r.q_trace[::20]) for r in results)
    return Taught(results=results, demonstrations=demonstrations, start_configurations=starts,
                  seconds=time.perf_counter() - started, min_clearance=float(clearance))


def _teach_from_first_via_point(workcell, via, index: int, options):
    """The arm placed at the move's first via-point near home; if it gets stuck on the way (the
    tool ends away from the last via-point), taught again from the posture its end needs."""
    diagram, scene = workcell.taught.checker.model(), workcell.taught.scene
    turns = options.get("via_orientations_W")
    # with taught orientations the arm is placed with the tool turned as at the via-point
    first, last = ({}, {}) if turns is None else ({"R_WE": turns[0]}, {"R_WE": turns[-1]})
    best = None
    for posture in ("home", "end"):
        guess = None if posture == "home" else solve_tool_position_ik(diagram, scene, via[-1], seed=index, **last)[0]
        q_start, _ = solve_tool_position_ik(diagram, scene, via[0], q_guess=guess, seed=index, **first)
        result = teach(workcell, via, q_start=q_start, stuck_gap=STUCK_END_GAP, **options)
        if best is None or result.end_gap < best[0].end_gap:
            best = (result, q_start)
        if not result.stuck:
            break
    return best
