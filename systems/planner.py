"""The FML planner as a Drake system, and differential IK from its pose output to joints.

Tool orientation: **held** by default. The planner outputs the tool position along the
planned path with one fixed orientation ``R_WE`` (the tool's orientation when the plan
starts), so the arm carries the tool without turning it, as the demonstrations did (the
virtual hand held the grip's orientation too). Optionally a different goal orientation
``R_WE_goal`` is reached by interpolating (slerp) over the motion's time; the loop uses this
only when the arm's configuration at the goal collides with the orientation held, since no
tool path can change that configuration.

Timing: the path is time-parametrised with speed ``max_speed * F`` (F the learned velocity
map, so the arm is fast along the demonstrations and slow where it explores), limited by a
constant acceleration ``max_acceleration`` from rest at the start and to rest at the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from fml_drake.paths import interpolate, time_parametrize

__all__ = ["FmlPlanner", "ToolPosition", "PlannedMotion", "plan_joint_path", "path_times"]


def path_times(learner, path: np.ndarray, *, max_speed: float, max_acceleration: float, min_speed: float = 0.004):
    """Times (m,) along ``path`` (m, 3): speed ``max_speed * F``, accelerating from and to rest.

    Args:
        learner: the FastMarchingLearner whose velocity map F sets the speed.
        path: (m, 3) world points.
        max_speed: tool speed in m/s where F = 1.
        max_acceleration: m/s^2 at the start and the end.
        min_speed: floor (m/s) so the first and last points are reached in finite time.
    """
    if not (np.isfinite(max_speed) and max_speed > 0 and np.isfinite(max_acceleration) and max_acceleration > 0):
        raise ValueError(f"max_speed and max_acceleration must be positive, got {max_speed}, {max_acceleration}")
    grid = learner.grid
    F = interpolate(np.asarray(learner.velocity_map), grid.to_index(grid.check_inside(path, "path")))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    ramp = np.sqrt(2 * max_acceleration * np.minimum(s, s[-1] - s))
    speeds = np.maximum(np.minimum(max_speed * np.clip(F, 0.0, 1.0), ramp), min_speed)
    return time_parametrize(path, speeds)


class FmlPlanner(LeafSystem):
    """
    .. pydrake_system::

        name: FmlPlanner
        input_ports:
        - goal_position
        - tool_position (or robot_state)
        output_ports:
        - waypoints
        - X_WE_desired
        - plan

    Plans with a FastMarchingLearner whenever the goal changes; outputs the path and the
    desired tool pose over time.

    Every ``check_period`` seconds (and at initialization) the ``goal_position`` input (W,
    metres) is compared with the goal of the current plan; if it moved by more than
    ``goal_tolerance`` (or there is no plan yet) the learner plans from the current
    ``tool_position`` input to the new goal, and the motion restarts at that time. Given
    ``plant``, ``robot`` and ``tool_frame``, the second input is ``robot_state`` instead (the
    robot's positions then velocities, as the plant's state output gives them) and the tool
    position is computed from it.

    ``waypoints`` is the planned path, an array (M, 3) in W. ``X_WE_desired`` is a
    ``RigidTransform``: the path point reached at the current time (linear between
    waypoints) with the held orientation ``R_WE``; a C++ system such as
    ``DifferentialInverseKinematicsIntegrator`` can read it. ``plan`` is the core's
    :class:`~fml_drake.PlanResult` (None before the first plan). If planning fails the
    error is kept in :attr:`last_error` and the pose holds at the tool position.

    Args:
        learner: a FastMarchingLearner with its demonstrations learned.
        R_WE: orientation to hold (RotationMatrix); None holds the orientation given by
            ``initial_pose`` or, without it, the identity.
        R_WE_goal: optional orientation at the goal; the pose turns from ``R_WE`` to it
            (slerp) over each motion's duration. None keeps ``R_WE`` throughout.
        initial_pose: the tool pose before any plan (RigidTransform, optional).
        max_speed: tool speed in m/s where F = 1.
        max_acceleration: tool acceleration from and to rest, m/s^2.
        auto_learn: passed to ``learner.plan`` (None: the learner's own setting).
        check_period: seconds between goal checks.
        goal_tolerance: metres the goal must move to trigger a replan.
        plant, robot, tool_frame: optional; read the start from ``robot_state`` instead.
    """

    def __init__(
        self,
        *,
        learner,
        R_WE: RotationMatrix | None = None,
        R_WE_goal: RotationMatrix | None = None,
        initial_pose: RigidTransform | None = None,
        max_speed: float = 0.12,
        max_acceleration: float = 0.25,
        auto_learn: bool | None = None,
        check_period: float = 0.01,
        goal_tolerance: float = 1e-6,
        plant=None,
        robot=None,
        tool_frame=None,
    ):
        super().__init__()
        self.learner = learner
        if R_WE is None:
            R_WE = initial_pose.rotation() if initial_pose is not None else RotationMatrix()
        self._R_WE = RotationMatrix(R_WE)
        self._turn = None
        if R_WE_goal is not None:
            turn = (self._R_WE.inverse() @ RotationMatrix(R_WE_goal)).ToAngleAxis()
            self._turn = (turn.angle(), turn.axis())
        self._initial_position = None if initial_pose is None else np.asarray(initial_pose.translation())
        self._max_speed = float(max_speed)
        self._max_acceleration = float(max_acceleration)
        self._auto_learn = auto_learn
        self._goal_tolerance = float(goal_tolerance)
        self.last_error = None
        self.plans = []  # every PlanResult produced, in order
        self._goal_port = self.DeclareVectorInputPort("goal_position", BasicVector(3))
        self._fk = None
        if plant is not None:
            if robot is None or tool_frame is None:
                raise ValueError("reading the robot state needs plant, robot and tool_frame together")
            self._fk = (plant, robot, tool_frame, plant.CreateDefaultContext())
            size = plant.num_positions(robot) + plant.num_velocities(robot)
            self._tool_port = self.DeclareVectorInputPort("robot_state", BasicVector(size))
        else:
            self._tool_port = self.DeclareVectorInputPort("tool_position", BasicVector(3))
        empty = {"goal": None, "waypoints": np.zeros((0, 3)), "times": np.zeros(0), "t0": 0.0, "result": None}
        self._plan_index = self.DeclareAbstractState(AbstractValue.Make(empty))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._maybe_replan)
        self.DeclarePeriodicUnrestrictedUpdateEvent(check_period, 0.0, self._maybe_replan)
        state_only = {self.abstract_state_ticket(self._plan_index), self.time_ticket()}
        self.DeclareAbstractOutputPort(
            "waypoints",
            lambda: AbstractValue.Make(np.zeros((0, 3))),
            self._calc_waypoints,
            prerequisites_of_calc={self.abstract_state_ticket(self._plan_index)},
        )
        self.DeclareAbstractOutputPort(
            "X_WE_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose, prerequisites_of_calc=state_only
        )
        self.DeclareAbstractOutputPort(
            "plan",
            lambda: AbstractValue.Make(object()),
            self._calc_plan,
            prerequisites_of_calc={self.abstract_state_ticket(self._plan_index)},
        )

    # -- events ---------------------------------------------------------------------------
    def _maybe_replan(self, context, state):
        plan = context.get_abstract_state(self._plan_index).get_value()
        goal = np.asarray(self._goal_port.Eval(context), dtype=float).copy()
        if plan["goal"] is not None and np.linalg.norm(goal - plan["goal"]) <= self._goal_tolerance:
            return EventStatus.DidNothing()
        start = self._current_tool_position(context)
        new_plan = dict(plan, goal=goal)
        try:
            result = self.learner.plan(start, goal, auto_learn=self._auto_learn)
        except Exception as error:  # keep the simulation alive; the caller reads last_error
            self.last_error = error
            new_plan.update(waypoints=start[None, :], times=np.zeros(1), t0=context.get_time(), result=None)
            state.get_mutable_abstract_state(self._plan_index).set_value(new_plan)
            return EventStatus.Failed(self, f"FML planning failed: {error}")
        self.last_error = None
        self.plans.append(result)
        times = path_times(self.learner, result.path, max_speed=self._max_speed, max_acceleration=self._max_acceleration)
        new_plan.update(waypoints=result.path, times=times, t0=context.get_time(), result=result)
        state.get_mutable_abstract_state(self._plan_index).set_value(new_plan)
        return EventStatus.Succeeded()

    def _current_tool_position(self, context) -> np.ndarray:
        value = np.asarray(self._tool_port.Eval(context), dtype=float).copy()
        if self._fk is None:
            return value
        plant, robot, tool_frame, plant_context = self._fk
        plant.SetPositions(plant_context, robot, value[: plant.num_positions(robot)])
        return tool_frame.CalcPoseInWorld(plant_context).translation().copy()

    # -- outputs --------------------------------------------------------------------------
    def _calc_waypoints(self, context, output):
        output.set_value(context.get_abstract_state(self._plan_index).get_value()["waypoints"])

    def _calc_plan(self, context, output):
        output.set_value(context.get_abstract_state(self._plan_index).get_value()["result"])

    def _calc_pose(self, context, output):
        plan = context.get_abstract_state(self._plan_index).get_value()
        waypoints, times = plan["waypoints"], plan["times"]
        fraction = 0.0
        if len(waypoints) == 0:
            p = self._initial_position if self._initial_position is not None else np.zeros(3)
        else:
            t = context.get_time() - plan["t0"]
            p = np.array([np.interp(t, times, waypoints[:, a]) for a in range(3)])
            fraction = float(np.clip(t / times[-1], 0.0, 1.0)) if times[-1] > 0 else 1.0
        output.set_value(RigidTransform(self.orientation(fraction), p))

    def orientation(self, fraction: float) -> RotationMatrix:
        """The commanded tool orientation after ``fraction`` (0..1) of the motion."""
        if self._turn is None:
            return self._R_WE
        angle, axis = self._turn
        return self._R_WE @ RotationMatrix(AngleAxis(fraction * angle, axis))

    def timed_waypoints(self, context):
        """``(waypoints (M, 3), times (M,), t0)`` of the current plan; times count from ``t0``."""
        plan = context.get_abstract_state(self._plan_index).get_value()
        return plan["waypoints"], plan["times"], plan["t0"]

    def duration(self, context) -> float:
        """Seconds the current plan takes (0 without a plan)."""
        times = context.get_abstract_state(self._plan_index).get_value()["times"]
        return float(times[-1]) if len(times) else 0.0


class ToolPosition(LeafSystem):
    """
    .. pydrake_system::

        name: ToolPosition
        input_ports:
        - robot_positions
        output_ports:
        - tool_position

    Forward kinematics: the tool position in W from the robot's joint positions.

    Args:
        plant: the finalized MultibodyPlant.
        robot: the robot's model instance.
        tool_frame: the frame whose origin is reported.
    """

    def __init__(self, *, plant, robot, tool_frame):
        super().__init__()
        self._plant = plant
        self._robot = robot
        self._tool_frame = tool_frame
        self._plant_context = plant.CreateDefaultContext()
        self._positions_port = self.DeclareVectorInputPort("robot_positions", BasicVector(plant.num_positions(robot)))
        self.DeclareVectorOutputPort("tool_position", BasicVector(3), self._calc)

    def _calc(self, context, output):
        self._plant.SetPositions(self._plant_context, self._robot, self._positions_port.Eval(context))
        output.SetFromVector(self._tool_frame.CalcPoseInWorld(self._plant_context).translation())


@dataclass
class PlannedMotion:
    """A planned tool path turned into a joint path by differential IK.

    Attributes:
        plan: the core's PlanResult.
        waypoints: (M, 3) planned tool path in W.
        times: (K,) sample times of the joint path, s.
        q: (K, 6) joint positions from differential IK.
        tool_W: (K, 3) tool positions of ``q`` (forward kinematics).
        desired_W: (K, 3) the planner's desired tool positions at those times.
        ik_error: max distance between ``tool_W`` and ``desired_W``, m.
        R_WE: the tool orientation at the start (3x3).
        R_WE_goal: the tool orientation at the goal (3x3).
        orientation_error: max angle (rad) between the commanded and the IK orientation.
    """

    plan: object
    waypoints: np.ndarray
    times: np.ndarray
    q: np.ndarray
    tool_W: np.ndarray
    desired_W: np.ndarray
    ik_error: float
    R_WE: np.ndarray
    R_WE_goal: np.ndarray
    orientation_error: float


def plan_joint_path(
    learner,
    plant,
    robot,
    tool_frame,
    q_start,
    goal,
    *,
    ik_time_step: float = 0.005,
    max_speed: float = 0.12,
    max_acceleration: float = 0.25,
    auto_learn: bool | None = None,
    settle_time: float = 0.1,
    R_WE_goal=None,
) -> PlannedMotion:
    """Run FmlPlanner into Drake's DifferentialInverseKinematicsIntegrator and log the joints.

    The plant should be continuous or discrete; only its kinematics are used. The tool
    orientation is held at its orientation at ``q_start``, or turned to ``R_WE_goal``
    (RotationMatrix) over the motion if given.

    Raises:
        the core's ValueError / NoPathError when no plan exists.
    """
    q_start = np.asarray(q_start, dtype=float)
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, robot, q_start)
    X_WE0 = tool_frame.CalcPoseInWorld(plant_context)

    builder = DiagramBuilder()
    planner = builder.AddSystem(FmlPlanner(learner=learner, initial_pose=X_WE0, R_WE_goal=R_WE_goal, max_speed=max_speed,
                                           max_acceleration=max_acceleration, auto_learn=auto_learn))
    planner.set_name("fml_planner")
    goal_source = builder.AddSystem(ConstantVectorSource(np.asarray(goal, dtype=float)))
    goal_source.set_name("goal")
    nq = plant.num_positions()
    parameters = DifferentialInverseKinematicsParameters(nq, plant.num_velocities())
    parameters.set_nominal_joint_position(q_start)
    parameters.set_joint_position_limits((plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()))
    velocity_limits = plant.GetVelocityUpperLimits()
    parameters.set_joint_velocity_limits((-velocity_limits, velocity_limits))
    ik = builder.AddSystem(DifferentialInverseKinematicsIntegrator(plant, tool_frame, ik_time_step, parameters,
                                                                   log_only_when_result_state_changes=True))
    ik.set_name("differential_ik")
    fk = builder.AddSystem(ToolPosition(plant=plant, robot=robot, tool_frame=tool_frame))
    builder.Connect(goal_source.get_output_port(), planner.GetInputPort("goal_position"))
    builder.Connect(planner.GetOutputPort("X_WE_desired"), ik.GetInputPort("X_AE_desired"))
    builder.Connect(ik.GetOutputPort("joint_positions"), fk.GetInputPort("robot_positions"))
    builder.Connect(fk.GetOutputPort("tool_position"), planner.GetInputPort("tool_position"))
    q_log = builder.AddSystem(VectorLogSink(nq, ik_time_step))
    builder.Connect(ik.GetOutputPort("joint_positions"), q_log.get_input_port())
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    ik.get_input_port(ik.GetInputPort("use_robot_state").get_index()).FixValue(ik.GetMyContextFromRoot(context), False)
    ik.SetPositions(ik.GetMyMutableContextFromRoot(context), q_start)
    try:
        simulator.Initialize()
    except RuntimeError:
        # the planner's event failed; surface the core's own error (ValueError / NoPathError)
        if planner.last_error is not None:
            raise planner.last_error from None
        raise
    if planner.last_error is not None:
        raise planner.last_error
    planner_context = planner.GetMyContextFromRoot(context)
    duration = planner.duration(planner_context)
    simulator.AdvanceTo(duration + settle_time)
    log = q_log.FindLog(context)
    times, q = log.sample_times(), log.data().T
    waypoints, plan_times, t0 = planner.timed_waypoints(planner_context)
    plan = planner.GetOutputPort("plan").Eval(planner_context)
    desired = np.stack([np.interp(times - t0, plan_times, waypoints[:, a]) for a in range(3)], axis=1)
    tool = np.empty_like(desired)
    orientation_error = 0.0
    for i, qi in enumerate(q):
        plant.SetPositions(plant_context, robot, qi)
        X_WE = tool_frame.CalcPoseInWorld(plant_context)
        tool[i] = X_WE.translation()
        fraction = float(np.clip((times[i] - t0) / plan_times[-1], 0, 1)) if plan_times[-1] > 0 else 1.0
        commanded = planner.orientation(fraction)
        orientation_error = max(orientation_error, (commanded.inverse() @ X_WE.rotation()).ToAngleAxis().angle())
    return PlannedMotion(
        plan=plan,
        waypoints=np.asarray(waypoints),
        times=times,
        q=q,
        tool_W=tool,
        desired_W=desired,
        ik_error=float(np.max(np.linalg.norm(tool - desired, axis=1))),
        R_WE=X_WE0.rotation().matrix(),
        R_WE_goal=planner.orientation(1.0).matrix(),
        orientation_error=float(orientation_error),
    )
