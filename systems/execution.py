"""Execution: the simulated UR3 tracks a joint path; what happened is measured.

Control: Drake's plant-side PD on every joint actuator (``PdControllerGains``, evaluated
implicitly inside the discrete plant step, so stiff gains stay stable) plus a gravity
feed-forward torque computed from the measured state. The desired joint state comes from a
cubic (C1, shape-preserving) interpolation of the joint path produced by differential IK.

Measured: tool tracking error (executed tool position against the forward kinematics of the
desired joints at the same time), final error to the goal, minimum clearance between the arm
and the environment (signed distance, from the collision checker), and the duration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import PdControllerGains
from pydrake.planning import RobotCollisionType
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from fml_drake.systems.scene import add_scene

__all__ = ["GravityFeedForward", "ExecutionResult", "execute_joint_path", "min_clearance", "PD_STIFFNESS", "PD_DAMPING"]

# Joint PD gains (N m/rad, N m s/rad), stiff enough for millimetre tool tracking.
PD_STIFFNESS = (6000.0, 6000.0, 3000.0, 800.0, 800.0, 400.0)
PD_DAMPING = (150.0, 150.0, 75.0, 16.0, 16.0, 6.0)


class GravityFeedForward(LeafSystem):
    """
    .. pydrake_system::

        name: GravityFeedForward
        input_ports:
        - robot_state
        output_ports:
        - actuation

    Joint torques that cancel gravity at the measured configuration.

    Args:
        plant: the finalized MultibodyPlant (its own context is used for the computation).
        robot: the robot's model instance; its actuators must map one to one to its joints.
    """

    def __init__(self, *, plant, robot):
        super().__init__()
        self._plant = plant
        self._robot = robot
        self._plant_context = plant.CreateDefaultContext()
        self._nq = plant.num_positions(robot)
        self._state_port = self.DeclareVectorInputPort("robot_state", BasicVector(self._nq + plant.num_velocities(robot)))
        self.DeclareVectorOutputPort("actuation", BasicVector(plant.num_actuated_dofs(robot)), self._calc)

    def _calc(self, context, output):
        x = self._state_port.Eval(context)
        self._plant.SetPositions(self._plant_context, self._robot, x[: self._nq])
        tau_g = self._plant.CalcGravityGeneralizedForces(self._plant_context)
        output.SetFromVector(-self._plant.GetVelocitiesFromArray(self._robot, tau_g))


@dataclass
class ExecutionResult:
    """What the simulated arm did.

    Attributes:
        times: (K,) s. q: (K, 6) executed joints. q_desired: (K, 6).
        tool_W: (K, 3) executed tool positions. tool_desired_W: (K, 3) FK of q_desired.
        tracking_error_max, tracking_error_mean: tool tracking error, m.
        final_error: |tool at the end - the last desired tool position|, m.
        goal_error: |tool at the end - goal|, m (nan without a goal).
        min_clearance: smallest arm-environment signed distance over the motion, m.
        duration: simulated seconds of the motion (without settling).
        wall_time: seconds the simulation took.
    """

    times: np.ndarray
    q: np.ndarray
    q_desired: np.ndarray
    tool_W: np.ndarray
    tool_desired_W: np.ndarray
    tracking_error_max: float
    tracking_error_mean: float
    final_error: float
    goal_error: float
    min_clearance: float
    duration: float
    wall_time: float


def min_clearance(checker, q_samples, influence_distance: float = 0.3) -> float:
    """Smallest signed distance between the arm and the environment over ``q_samples``."""
    best = np.inf
    for q in q_samples:
        clearance = checker.CalcRobotClearance(np.asarray(q, dtype=float), influence_distance)
        distances = np.asarray(clearance.distances())
        types = clearance.collision_types()
        environment = np.array([t == RobotCollisionType.kEnvironmentCollision for t in types], dtype=bool)
        if environment.any():
            best = min(best, float(distances[environment].min()))
    return best if np.isfinite(best) else influence_distance


def execute_joint_path(
    scenario,
    times,
    q_path,
    *,
    goal=None,
    include_late: bool = True,
    time_step: float = 0.001,
    settle_time: float = 0.5,
    log_period: float = 0.01,
    checker=None,
    meshcat=None,
    recording_path_lines=None,
) -> ExecutionResult:
    """Simulate the UR3 of ``scenario`` tracking ``q_path`` (K, 6) sampled at ``times`` (K,).

    Args:
        goal: (3,) W position the tool should end at (for ``goal_error``).
        include_late: whether ``late_*`` obstacles are in the scene.
        time_step: plant step, s.
        settle_time: seconds simulated after the path ends.
        log_period: sampling of the logs, s.
        checker: a collision checker for ``min_clearance`` (skipped if None: nan).
        meshcat: a Meshcat to visualise and record into (None: no visualisation).
        recording_path_lines: optional dict ``name -> ((n, 3) points, rgba)`` drawn as lines.
    """
    started = time.perf_counter()
    times = np.asarray(times, dtype=float)
    q_path = np.asarray(q_path, dtype=float)
    if q_path.ndim != 2 or len(times) != len(q_path) or len(times) < 2:
        raise ValueError(f"times {times.shape} and q_path {q_path.shape} must describe K >= 2 samples")
    builder = DiagramBuilder()
    scene = add_scene(builder, scenario, time_step=time_step, include_late=include_late)
    plant, robot = scene.plant, scene.robot
    # gains can only be set once the actuators exist, i.e. after Finalize()
    for actuator_index, kp, kd in zip(plant.GetJointActuatorIndices(robot), PD_STIFFNESS, PD_DAMPING):
        plant.get_joint_actuator(actuator_index).set_controller_gains(PdControllerGains(p=kp, d=kd))
    trajectory = PiecewisePolynomial.CubicShapePreserving(times - times[0], q_path.T, zero_end_point_derivatives=True)
    source = builder.AddSystem(TrajectorySource(trajectory, output_derivative_order=1, zero_derivatives_beyond_limits=True))
    source.set_name("joint_path")
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(robot))
    gravity = builder.AddSystem(GravityFeedForward(plant=plant, robot=robot))
    builder.Connect(plant.get_state_output_port(robot), gravity.GetInputPort("robot_state"))
    builder.Connect(gravity.GetOutputPort("actuation"), plant.get_actuation_input_port(robot))
    state_log = builder.AddSystem(VectorLogSink(plant.num_multibody_states(robot), log_period))
    builder.Connect(plant.get_state_output_port(robot), state_log.get_input_port())
    desired_log = builder.AddSystem(VectorLogSink(2 * plant.num_positions(robot), log_period))
    builder.Connect(source.get_output_port(), desired_log.get_input_port())
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba

        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, meshcat, MeshcatVisualizerParams())
        for name, (points, rgba) in (recording_path_lines or {}).items():
            meshcat.SetLine(f"paths/{name}", np.asarray(points, dtype=float).T, 2.0, Rgba(*rgba))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, robot, q_path[0])
    duration = float(times[-1] - times[0])
    if visualizer is not None:
        visualizer.StartRecording()
    simulator.Initialize()
    simulator.AdvanceTo(duration + settle_time)
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()

    log = state_log.FindLog(context)
    sample_times = log.sample_times()
    nq = plant.num_positions(robot)
    q = log.data().T[:, :nq]
    q_desired = desired_log.FindLog(context).data().T[:, :nq]
    fk_context = plant.CreateDefaultContext()

    def tool_positions(qs):
        out = np.empty((len(qs), 3))
        for i, qi in enumerate(qs):
            plant.SetPositions(fk_context, robot, qi)
            out[i] = scene.tool_frame.CalcPoseInWorld(fk_context).translation()
        return out

    tool = tool_positions(q)
    tool_desired = tool_positions(q_desired)
    error = np.linalg.norm(tool - tool_desired, axis=1)
    end_desired = tool_positions(q_path[-1:])[0]
    clearance = np.nan
    if checker is not None:
        clearance = min_clearance(checker, q[:: max(1, int(round(0.05 / log_period)))])
    return ExecutionResult(
        times=sample_times,
        q=q,
        q_desired=q_desired,
        tool_W=tool,
        tool_desired_W=tool_desired,
        tracking_error_max=float(error.max()),
        tracking_error_mean=float(error.mean()),
        final_error=float(np.linalg.norm(tool[-1] - end_desired)),
        goal_error=float(np.linalg.norm(tool[-1] - np.asarray(goal))) if goal is not None else float("nan"),
        min_clearance=float(clearance),
        duration=duration,
        wall_time=time.perf_counter() - started,
    )
