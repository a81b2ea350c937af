"""The arm's controllers: differential IK from a desired tool pose, joint PD, gravity compensation.

Chain in the station: desired tool pose ``X_WE_desired`` -> :class:`DifferentialIK` (5 ms
steps) -> desired joint state -> the plant's own joint PD (``PdControllerGains``, evaluated
implicitly inside the discrete plant step, so stiff gains stay stable), plus a gravity
feed-forward torque computed from the measured state. The teaching rig uses only the gravity
compensation (:class:`GravityFeedForward`): the arm is then compliant.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import AffineSystem

from fml_drake.systems.scenario.schema import robot_field_aliases

# 0.1.0's joint PD gains: the arm's description holds them now (models/robots/<name>.robot.yaml)
__getattr__ = robot_field_aliases(__name__, {"PD_STIFFNESS": "pd_stiffness", "PD_DAMPING": "pd_damping"})

__all__ = ["DifferentialIK", "GravityFeedForward", "DIK_TIME_STEP", "add_first_order_hold"]
# s: differential IK step (a 5 ms step trails a 0.12 m/s target by under a millimetre)
DIK_TIME_STEP = 0.005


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


class DifferentialIK(LeafSystem):
    """
    .. pydrake_system::

        name: DifferentialIK
        input_ports:
        - X_AE_desired
        output_ports:
        - joint_positions
        - joint_velocities
        - joint_accelerations

    Differential inverse kinematics integrated every ``time_step`` seconds: Drake's
    ``DoDifferentialInverseKinematics`` (the QP of ``DifferentialInverseKinematicsIntegrator``)
    gives joint velocities moving the tool E towards ``X_AE_desired`` (a ``RigidTransform``,
    A = W), and the joint positions advance by ``time_step`` times them.

    Unlike Drake's integrator, whose state starts at zero, this one starts at ``q_start`` in
    the default context, and its step is a pure function (:meth:`step`), so the whole-arm
    check can roll the same integration out ahead of time and check exactly the joints the
    arm will be commanded.

    ``joint_positions`` is the integrated state q_k; ``joint_velocities`` is
    ``v_k = (q_k - q_{k-1}) / h``, the velocity of the step just taken, and
    ``joint_accelerations`` ``(v_k - v_{k-1}) / h``. All three are state output ports (no Python
    call per plant step); :func:`add_first_order_hold` turns them into the commanded joint state.

    Args:
        plant: a plant holding only the arm (its context is used for the kinematics).
        tool_frame: frame E of ``plant``.
        q_start: (nq,) initial joint positions.
        time_step: integration step h, s.
        q_nominal, posture_gain: for an arm with more joints than the tool's six degrees of
            freedom, the posture its spare joints are pulled towards (default ``q_start``) and how
            hard (1/s; 0: not at all).
        velocity_limits, acceleration_limits: (nq,) joint limits (rad/s, rad/s^2); None: the
            plant's velocity limits and no acceleration limit.
    """

    def __init__(self, *, plant, tool_frame, q_start, time_step: float = DIK_TIME_STEP, q_nominal=None,
                 posture_gain: float = 0.0, velocity_limits=None, acceleration_limits=None):
        super().__init__()
        self._plant = plant
        self._tool_frame = tool_frame
        self._plant_context = plant.CreateDefaultContext()
        self._nq = plant.num_positions()
        q_start = np.asarray(q_start, dtype=float)
        if q_start.shape != (self._nq,):
            raise ValueError(f"q_start must have shape ({self._nq},), got {q_start.shape}")
        self.q_start = q_start.copy()
        self.time_step = float(time_step)
        self._parameters = DifferentialInverseKinematicsParameters(self._nq, plant.num_velocities())
        self._parameters.set_time_step(self.time_step)
        self._parameters.set_nominal_joint_position(q_start if q_nominal is None else np.asarray(q_nominal, dtype=float))
        if posture_gain > 0.0:
            self._parameters.set_joint_centering_gain(float(posture_gain) * np.eye(plant.num_velocities()))
        self._parameters.set_joint_position_limits((plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()))
        velocity_limits = plant.GetVelocityUpperLimits() if velocity_limits is None else np.asarray(velocity_limits, float)
        self._parameters.set_joint_velocity_limits((-velocity_limits, velocity_limits))
        if acceleration_limits is not None:
            acceleration_limits = np.asarray(acceleration_limits, dtype=float)
            self._parameters.set_joint_acceleration_limits((-acceleration_limits, acceleration_limits))
        self._pose_port = self.DeclareAbstractInputPort("X_AE_desired", AbstractValue.Make(RigidTransform()))
        self._positions = self.DeclareDiscreteState(q_start)
        self._velocities = self.DeclareDiscreteState(np.zeros(self._nq))
        self._accelerations = self.DeclareDiscreteState(np.zeros(self._nq))
        self.DeclarePeriodicDiscreteUpdateEvent(self.time_step, 0.0, self._update)
        self.DeclareStateOutputPort("joint_positions", self._positions)
        self.DeclareStateOutputPort("joint_velocities", self._velocities)
        self.DeclareStateOutputPort("joint_accelerations", self._accelerations)

    @property
    def num_positions(self) -> int:
        return self._nq

    def tool_position(self, q) -> np.ndarray:
        """(3,) the tool position in W at joint positions ``q`` (nq,)."""
        self._plant.SetPositions(self._plant_context, np.asarray(q, dtype=float))
        return np.asarray(self._tool_frame.CalcPoseInWorld(self._plant_context).translation()).copy()

    def step(self, q, X_WE_desired: RigidTransform) -> np.ndarray:
        """The joint positions one step after ``q`` (nq,) when the tool is asked to be at ``X_WE_desired``."""
        q = np.asarray(q, dtype=float)
        self._plant.SetPositions(self._plant_context, q)
        return self._solve(q, X_WE_desired)

    def step_with_tool_position(self, q, X_WE_desired: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step`, and the tool position (3,) at ``q`` (:meth:`tool_position` of ``q``, the
        same numbers), read from the kinematics the step computes at ``q`` anyway."""
        q = np.asarray(q, dtype=float)
        self._plant.SetPositions(self._plant_context, q)
        q_next = self._solve(q, X_WE_desired)
        return q_next, np.asarray(self._tool_frame.CalcPoseInWorld(self._plant_context).translation()).copy()

    def _solve(self, q, X_WE_desired: RigidTransform) -> np.ndarray:
        """The step from ``q``, the plant's context already at ``q``."""
        result = DoDifferentialInverseKinematics(self._plant, self._plant_context, X_WE_desired,
                                                 self._plant.world_frame(), self._tool_frame, self._parameters)
        if result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound:
            return q.copy()
        return q + self.time_step * np.asarray(result.joint_velocities)

    def _update(self, context, discrete_state):
        q = context.get_discrete_state(self._positions).get_value()
        v = context.get_discrete_state(self._velocities).get_value()
        q_next = self.step(q, self._pose_port.Eval(context))
        v_next = (q_next - q) / self.time_step
        discrete_state.get_mutable_vector(self._positions).SetFromVector(q_next)
        discrete_state.get_mutable_vector(self._velocities).SetFromVector(v_next)
        discrete_state.get_mutable_vector(self._accelerations).SetFromVector((v_next - v) / self.time_step)


def add_first_order_hold(builder, dik: DifferentialIK, time_step: float):
    """The commanded joint state ``[q, v]`` (2 nq) between differential IK's steps, from a C++ system.

    A discrete affine system at the plant's step ``time_step`` integrates differential IK's step
    accelerations into ``v`` (so ``v`` ramps from v_{k-1} to v_k over each differential IK step:
    the joint PD never sees a velocity jump) and ``v`` into ``q``; its state is the offset from the
    start configuration (zero in the default context) and ``q_start`` is its output offset. Being
    discrete, it gives the same numbers whatever other events the simulation has (a visualizer's
    publishing, for one). ``q`` follows differential IK's joints a few milliseconds behind, close to
    the straight joint-space edges the whole-arm check has checked (the runs report how close:
    ``MotionRun.commanded_deviation``). Returns the system (its output port is the state).
    """
    nq, h = dik.num_positions, float(time_step)
    identity, zero = np.eye(nq), np.zeros((nq, nq))
    A = np.block([[identity, h * identity], [zero, identity]])
    B = np.vstack([zero, h * identity])
    C, D = np.eye(2 * nq), np.zeros((2 * nq, nq))
    system = builder.AddSystem(AffineSystem(A, B, np.zeros(2 * nq), C, D, np.concatenate([dik.q_start, np.zeros(nq)]),
                                            time_period=h))
    system.set_name("commanded_state")
    builder.Connect(dik.GetOutputPort("joint_accelerations"), system.get_input_port())
    return system
