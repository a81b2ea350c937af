"""The FML planner as a Drake system: it plans, waits for the whole-arm check, moves, stops, replans.

Every quantity the planner decides with lives in its Context (one abstract state, a frozen
:class:`PlannerState`): the current motion, the pose held between motions, the colliding
regions added to the map (Eq. 7), the history of plans and replans. The learner given at
construction is never changed: a plan is a query (``learner.plan`` changes nothing) on the map
of the obstacles known at that time — the learner itself while there are none, else one copy of
it with the obstacles known then and the colliding regions added (Eq. 7), made once per set of
obstacle cells and kept while that set holds; the obstacles known are the cells the station's
cameras have seen so far when it perceives (the ``perceived_occupancy`` input), or the
announced ``late_*`` obstacles that have appeared (``obstacle_schedule``) — so a plan is a function of the
context alone and two simulations from the same context give the same plans bit for bit.
Auto-learning is not the planner's: only a plan the check released and the arm completed is
offered to the learner's rule, on the map it was made on
(:func:`fml_drake.systems.runs.pipeline.auto_learn`).

Tool orientation, ``orientation="held"`` (the default): a motion carries the tool along the
planned path with the orientation it had when the motion started, or turns it (slerp, by arc
length) to a goal orientation ``R_WE_goal`` when the arm can only reach the goal, or only reach
it collision-free, with a tilted tool. ``orientation="learned"``: the tool turns as the
demonstrations near the path turned it (the learner's
:meth:`~fml_drake.learning.FastMarchingLearner.orientations_along`), starting from the
orientation it has and ending at ``R_WE_goal`` (None: the demonstrations' final orientation);
the motion keeps one orientation per waypoint and slerps between them. Timing: speed ``max_speed * F`` (fast along the demonstrations, slow where
the path explores), limited by a constant acceleration from rest at the start and to rest at
the goal.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import functools
import hashlib
import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from pydrake.trajectories import PiecewiseQuaternionSlerp

from fml_drake._cells import widened_box
from fml_drake.paths import NoPathError, interpolate, time_parametrize
from fml_drake.systems.check.whole_arm import CheckCode, colliding_region
from fml_drake.systems.scenario.schema import TOOL_ORIENTATIONS
from fml_drake.systems.scenario.scene import quaternions_of
from fml_drake.systems.values import NO_OCCUPANCY, NO_PLAN, NO_VERDICT, Immutable, frozen_array, optional_value, present

__all__ = [
    "FmlPlanner",
    "Immutable",
    "Motion",
    "MotionKind",
    "MotionStatus",
    "PlannerPhase",
    "PlannerReport",
    "PlannerState",
    "Replan",
    "ReplanPolicy",
    "ReplanReason",
    "grown_mask",
    "learner_with_obstacles",
    "planned_pose",
    "path_times",
]


@dataclass(frozen=True)
class ReplanPolicy:
    """The constants of the checked-motion pipeline, in one place (the loop and the experiments share them).

    Attributes:
        max_replans: plans redone for one query after the check rejected one.
        region_radius: m, ball round each colliding tool position added to the map (Eq. 7).
        keep_free_radius: m, no added cell lies this close to a plan's start or goal (and balls
            near them shrink, so a region cannot wall a free goal in).
        max_ik_deviation: m, a joint path whose tool strays further from the planned tool path
            at the same instant is not released (differential IK lags ~1 mm when it follows).
        stop_margin: m of tool path kept between a safe stop and the first predicted collision.
        emergency_deceleration: m/s^2, the hardest stop allowed when the normal one would not
            end before the collision.
        start_branches: arm configurations tried at a start given as a tool position.
        check_period: s between the planner's and the check's updates.
        rollout_settle: s of differential IK rolled out after a motion's end (the check covers
            the arm coming to rest at the goal).
        plan_while_stopping: when a running motion is stopped for an obstacle that appeared, plan
            at once from where the stop ends (the check takes that plan when the arm is at rest,
            unless the map changed meanwhile); False plans once the arm is at rest.
        blocked_wait: s a perceiving planner holds the arm still when no safe plan exists (no
            path, every replan rejected, or the arm's place now among perceived cells), trying
            again at each later change of the perceived map, before it ends ``blocked``; 0 ends
            at once with the failure's own status.
        blocked_retry_period: s, at most one such try per period (the map of a moving body
            changes at nearly every frame).
    """

    max_replans: int = 3
    region_radius: float = 0.03
    keep_free_radius: float = 0.02
    max_ik_deviation: float = 0.005
    stop_margin: float = 0.02
    emergency_deceleration: float = 2.0
    start_branches: int = 5
    check_period: float = 0.01
    rollout_settle: float = 0.1
    plan_while_stopping: bool = True
    blocked_wait: float = 0.0
    blocked_retry_period: float = 0.2

    def __post_init__(self):
        for name in ("region_radius", "keep_free_radius", "max_ik_deviation", "stop_margin",
                     "emergency_deceleration", "check_period", "rollout_settle", "blocked_wait", "blocked_retry_period"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"ReplanPolicy.{name} must be a finite number >= 0, got {value}")
        if int(self.max_replans) < 0 or int(self.start_branches) < 1 or not self.check_period > 0:
            raise ValueError("ReplanPolicy needs max_replans >= 0, start_branches >= 1 and check_period > 0")


class MotionKind(enum.Enum):
    PLAN = "plan"  # a path planned by FML
    STOP = "stop"  # the current motion brought to rest along its own path


class ReplanReason(enum.Enum):
    """Why a plan was made (the code written to summary.json beside a sentence)."""

    FIRST_PLAN = "first_plan"
    PATH_COLLIDES = "path_collides"
    GOAL_CONFIGURATION_COLLIDES = "goal_configuration_collides"
    IK_STRAYS = "ik_strays"
    OBSTACLE_APPEARED = "obstacle_appeared"
    GOAL_MOVED = "goal_moved"
    MAP_CHANGED = "map_changed"  # tried again, the arm held still, after the perceived map changed


class PlannerPhase(enum.Enum):
    IDLE = "idle"  # no goal yet
    CHECKING = "checking"  # a plan waits for the whole-arm check; the pose is held
    MOVING = "moving"
    STOPPING = "stopping"  # braking along the current path; a replan follows
    BLOCKED = "blocked"  # no safe plan: the arm holds still until the perceived map changes
    ARRIVED = "arrived"
    FAILED = "failed"


class MotionStatus(enum.Enum):
    """How a checked motion ended (one enum for the planner, the pipeline and the reports)."""

    REACHED = "reached"
    NO_PLAN = "no_plan"
    START_COLLIDES = "start_collides"
    GOAL_CONFIGURATION_COLLIDES = "goal_configuration_collides"
    COLLISION_UNRESOLVED = "collision_unresolved"
    IK_STRAYS = "ik_strays"
    GOAL_OUT_OF_REACH = "goal_out_of_reach"
    TIMED_OUT = "timed_out"
    BLOCKED = "blocked"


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
    s = _arc_length(path)
    ramp = np.sqrt(2 * max_acceleration * np.minimum(s, s[-1] - s))
    speeds = np.maximum(np.minimum(max_speed * np.clip(F, 0.0, 1.0), ramp), min_speed)
    return time_parametrize(path, speeds)


def _arc_length(path) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def learner_with_obstacles(learner, masks):
    """``learner`` itself when ``masks`` add nothing, else a copy of it with them added (Eq. 7);
    ``learner`` is never changed (a caller that will change the result copies it first)."""
    masks = [m for m in masks if m is not None and np.any(m)]
    if not masks:
        return learner
    return _copy_of(learner, np.logical_or.reduce(masks))


def _copy_of(learner, obstacles=None):
    """A copy of ``learner``, with ``obstacles`` (a bool mask) added when given. An FML learner's
    copy is made by ``derived``, so its planner starts from the learner's map; a peer (DMP,
    trajectory optimisation, ...) is deep-copied."""
    if hasattr(learner, "derived"):
        return learner.derived(obstacles=obstacles)
    working = copy.deepcopy(learner)
    if obstacles is not None:
        working.add_obstacles(obstacles)
    return working


def grown_mask(mask: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """``mask`` grown by ``radius`` (m): True on every cell whose centre lies within ``radius`` of
    the centre of one of its cells (a new array; ``mask`` itself when nothing grows). The
    distance transform runs on the box round the mask's cells only."""
    mask = np.asarray(mask, dtype=bool)
    reach = int(np.floor(radius / resolution)) if radius > 0 else 0
    box = widened_box(mask, reach) if reach > 0 else None
    if box is None:
        return mask
    grown = np.zeros_like(mask)
    grown[box] = ndimage.distance_transform_edt(~mask[box]) * resolution <= radius
    return grown


@dataclass(frozen=True)
class Motion(Immutable):
    """A timed tool path: what the planner asks the arm to do.

    Attributes:
        id: 0, 1, ... in the order the planner made them.
        kind: a planned path, or a stop along the motion ``parent``.
        reason: why it was made.
        waypoints: (M, 3) tool positions in W, m. times: (M,) s from the release.
        R_WE: tool orientation at the start; R_WE_goal: at the end (None: R_WE held).
        goal: (3,) the goal of the query.
        orientations: None (held, or slerped from R_WE to R_WE_goal), or (M, 4) the tool
            orientation R_WE at each waypoint, unit quaternions (w, x, y, z).
        created_at: simulated time it was made; released_at: when the arm began it (None
            while it waits for the check).
        plan: the core's PlanResult (PLAN motions).
        parent: the motion a STOP stops. root: the PLAN whose path (and rollout) it follows.
        arc_offset: m of the root's path before the first waypoint (0 for a PLAN).
        regions: colliding regions in the map it was planned on.
        text: one sentence on why it was made.
    """

    id: int
    kind: MotionKind
    reason: ReplanReason
    waypoints: np.ndarray
    times: np.ndarray
    R_WE: RotationMatrix
    R_WE_goal: RotationMatrix | None
    goal: np.ndarray
    created_at: float
    released_at: float | None = None
    plan: object = None
    parent: int | None = None
    root: int = 0
    arc_offset: float = 0.0
    regions: int = 0
    text: str = ""
    orientations: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "waypoints", frozen_array(self.waypoints))
        object.__setattr__(self, "times", frozen_array(self.times))
        object.__setattr__(self, "goal", frozen_array(self.goal))
        if self.orientations is not None:
            object.__setattr__(self, "orientations", frozen_array(self.orientations))
            if self.orientations.shape != (len(self.waypoints), 4):
                raise ValueError(f"a motion needs one orientation per waypoint ({len(self.waypoints)}), "
                                 f"got shape {self.orientations.shape}")

    @functools.cached_property
    def arc(self) -> np.ndarray:
        """(M,) arc length at each waypoint, m."""
        return _arc_length(self.waypoints)

    @functools.cached_property
    def length(self) -> float:
        return float(self.arc[-1])

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def arc_at(self, tau: float) -> float:
        """Arc length (m, along this motion) reached ``tau`` s after the release."""
        return float(np.interp(tau, self.times, self.arc))

    def speed_at(self, tau: float) -> float:
        """Tool speed (m/s) ``tau`` s after the release (0 once ended)."""
        if len(self.times) < 2 or tau >= self.times[-1]:
            return 0.0
        j = int(np.clip(np.searchsorted(self.times, tau, side="right") - 1, 0, len(self.times) - 2))
        step = self.times[j + 1] - self.times[j]
        return float((self.arc[j + 1] - self.arc[j]) / step) if step > 0 else 0.0

    @functools.cached_property
    def _turning(self) -> PiecewiseQuaternionSlerp | None:
        """Slerp of the waypoints' orientations by arc length (repeated waypoints once)."""
        distinct = np.concatenate([[True], np.diff(self.arc) > 0])
        if self.orientations is None or np.count_nonzero(distinct) < 2:
            return None
        return PiecewiseQuaternionSlerp(list(self.arc[distinct]), [Quaternion(q) for q in self.orientations[distinct]])

    def orientation_at_arc(self, s: float) -> RotationMatrix:
        if self.orientations is not None:
            if self._turning is None:
                return RotationMatrix(Quaternion(self.orientations[0]))
            return RotationMatrix(self._turning.orientation(float(np.clip(s, 0.0, self.length))))
        if self.R_WE_goal is None or self.length <= 0:
            return self.R_WE
        turn = self._turn
        fraction = float(np.clip(s / self.length, 0.0, 1.0))
        return self.R_WE @ RotationMatrix(AngleAxis(fraction * turn.angle(), turn.axis()))

    @functools.cached_property
    def _turn(self) -> AngleAxis:
        """The rotation from R_WE to R_WE_goal (a held tool turns through it along the path)."""
        return (self.R_WE.inverse() @ self.R_WE_goal).ToAngleAxis()

    def _position_at(self, tau) -> np.ndarray:
        """The commanded tool position(s) ``tau`` s after the release: (3,) for a time, (K, 3) for (K,)."""
        return np.array([np.interp(tau, self.times, self.waypoints[:, a]) for a in range(3)]).T

    def position_at_arc(self, s: float) -> np.ndarray:
        return np.array([np.interp(s, self.arc, self.waypoints[:, a]) for a in range(3)])

    def pose_at(self, tau: float) -> RigidTransform:
        """The commanded tool pose ``tau`` s after the release (the end pose afterwards)."""
        return RigidTransform(self.orientation_at_arc(self.arc_at(tau)), self._position_at(tau))

    def poses_at(self, taus) -> tuple[list, np.ndarray]:
        """The commanded tool poses at many times ``taus`` (K,) s after the release, each the
        pose :meth:`pose_at` gives (the same numbers), and the arc lengths (K,) they lie at."""
        taus = np.asarray(taus, dtype=float)
        positions = self._position_at(taus)
        arcs = np.interp(taus, self.times, self.arc)
        if self.orientations is None and (self.R_WE_goal is None or self.length <= 0):
            return [RigidTransform(self.R_WE, p) for p in positions], arcs
        return [RigidTransform(self.orientation_at_arc(float(s)), p) for s, p in zip(arcs, positions)], arcs

    @property
    def end_pose(self) -> RigidTransform:
        return self.pose_at(self.duration)

    @property
    def end_orientation(self) -> RotationMatrix:
        """The tool orientation the motion ends with."""
        if self.orientations is not None:
            return self.orientation_at_arc(self.length)
        return self.R_WE if self.R_WE_goal is None else self.R_WE_goal


@dataclass(frozen=True)
class Replan(Immutable):
    """A plan made while running: when, why (``reason`` code and a sentence), which motion."""

    time: float
    reason: ReplanReason
    text: str
    motion_id: int


@dataclass(frozen=True)
class PlannerState(Immutable):
    """Everything the planner decides with (its one abstract state)."""

    phase: PlannerPhase = PlannerPhase.IDLE
    goal: np.ndarray | None = None
    motion: Motion | None = None
    hold: RigidTransform | None = None
    R_WE_goal: RotationMatrix | None = None
    regions: tuple = ()
    plans: tuple = ()
    replans: tuple = ()
    attempts: int = 0
    pending: Replan | None = None
    status: MotionStatus | None = None
    status_text: str = ""
    arrived_at: float | None = None
    prepared: Motion | None = None  # the replan made while stopping, from where the stop ends
    prepared_key: tuple = ()  # what that replan's map was made of (see FmlPlanner._map_key)
    blocked_since: float | None = None  # when the arm began to wait for the way to clear
    blocked_version: int = -1  # the perceived map's version it waits to change
    blocked_status: MotionStatus | None = None  # the failure it waits on, and its text
    blocked_text: str = ""
    blocked_tried_at: float = -np.inf


@dataclass(frozen=True)
class PlannerReport(Immutable):
    """The ``plan_history`` output: every motion made, every replan, how it stands."""

    phase: PlannerPhase = PlannerPhase.IDLE
    status: MotionStatus | None = None
    status_text: str = ""
    plans: tuple = ()
    replans: tuple = ()
    regions: tuple = ()
    arrived_at: float | None = None

    @property
    def released(self) -> list:
        """The motions the arm executed (in part, for stopped ones), in order."""
        return [m for m in self.plans if m.released_at is not None]


class FmlPlanner(LeafSystem):
    """
    .. pydrake_system::

        name: FmlPlanner
        input_ports:
        - goal_position
        - robot_state (or tool_position)
        - check_status (optional)
        output_ports:
        - X_WE_desired
        - plan
        - plan_history

    Plans with a FastMarchingLearner whenever the goal changes and releases each plan once the
    whole-arm check has passed it (see :class:`~fml_drake.systems.check.whole_arm.WholeArmCheck`).

    Every ``policy.check_period`` seconds (and at initialization) the planner compares the
    ``goal_position`` input (W, m) with its goal. A new goal is planned for from the current
    tool position (read from ``robot_state``, the robot's positions then velocities, or from
    ``tool_position`` without a plant); while the arm moves, it first stops along its path. If
    ``check_status`` is connected, a new plan is only released when the check reports it free;
    a colliding one adds the colliding region to the map (Eq. 7) and is planned again, a
    colliding goal configuration is planned again with the tilted tool the check found, and a
    released motion whose remaining part the check finds colliding with the scene as it is
    now (an obstacle appeared) is stopped safely before the collision and replanned from where
    the arm stopped. Unconnected, plans are released at once.

    ``X_WE_desired`` is the commanded tool pose (``RigidTransform``, readable by C++ systems):
    the released motion's pose at the current time, or the held pose. ``plan`` is the current
    :class:`Motion` (None before the first plan); ``plan_history`` a :class:`PlannerReport`.

    Args:
        learner: a FastMarchingLearner with its demonstrations learned (never modified).
        initial_pose: the tool pose held before the first plan (RigidTransform; default: the
            pose at the robot state at initialization, or the identity at the origin).
        R_WE_goal: tool orientation at the first goal (None: the held orientation, or with
            learned orientations the demonstrations' final one).
        orientation: ``"held"`` or ``"learned"`` (see the module docstring); learned needs a
            learner whose experience carries orientations.
        max_speed, max_acceleration: tool speed where F = 1 (m/s) and acceleration (m/s^2).
        policy: the :class:`ReplanPolicy`.
        obstacle_schedule: ``(appears_at, name, mask)`` triples: obstacle cells (bool arrays of
            the learner's grid) that enter the map from ``appears_at`` s on.
        obstacle_dilation: m, the scheduled obstacles enter the map grown by this radius
            (:func:`grown_mask`); a plan the grown map leaves no path for is made again on the
            obstacles as they are (both count in the plan's time).
        goal_tolerance: metres the goal must move to count as a new goal.
        perceives: declare the ``perceived_occupancy`` input (a
            :class:`~fml_drake.systems.perception.occupancy.PerceivedMap`): every plan's map then
            holds the cells seen so far (``seen``, Eq. 7), and the first plan waits for the first
            frame. The added cells (perceived or announced obstacles, colliding regions) within
            ``policy.keep_free_radius`` of a plan's start and goal are left out of its map.
        repairs: keep one learner per goal and state the added cells to it as dynamic obstacles
            (``set_dynamic_obstacles``), so a changed map repairs the goal's waves instead of a
            copy of the learner marching them again (the same paths); for maps that change
            often (moving obstacles).
        plant, robot, tool_frame: optional; read the start from ``robot_state``.
        on_plan: optional callable ``f(motion, seconds)`` told the wall time of every plan
            (``motion`` None for a plan that failed: no path, a solver that gave up;
            diagnostics only: nothing the planner decides depends on it).
    """

    def __init__(self, *, learner, initial_pose: RigidTransform | None = None, R_WE_goal=None,
                 max_speed: float = 0.12, max_acceleration: float = 0.25, policy: ReplanPolicy | None = None,
                 obstacle_schedule=(), goal_tolerance: float = 1e-6, plant=None, robot=None, tool_frame=None,
                 on_plan=None, orientation: str = "held", perceives: bool = False, repairs: bool = False,
                 obstacle_dilation: float = 0.0):
        super().__init__()
        if not (np.isfinite(obstacle_dilation) and obstacle_dilation >= 0):
            raise ValueError(f"obstacle_dilation must be a finite number >= 0 (m), got {obstacle_dilation}")
        if orientation not in TOOL_ORIENTATIONS:
            raise ValueError(f"orientation must be one of {TOOL_ORIENTATIONS}, got {orientation!r}")
        if orientation == "learned" and not learner.carries_orientations:
            raise ValueError("orientation='learned' needs a learner whose experience carries orientations "
                             "(learn(..., orientations=))")
        self.orientation = orientation
        self._on_plan = on_plan
        self.learner = learner
        self._maps: dict = {}  # digest of the added obstacle cells -> the learner with them (working_learner)
        self.repairs = bool(repairs)
        self._kept: dict = {}  # goal -> the learner whose waves to it are repaired (repairs=True)
        self.policy = ReplanPolicy() if policy is None else policy
        self._max_speed, self._max_acceleration = float(max_speed), float(max_acceleration)
        self._schedule = tuple(sorted(obstacle_schedule, key=lambda item: item[0]))
        self.obstacle_dilation = float(obstacle_dilation)
        self._grown = self._schedule if self.obstacle_dilation == 0 else tuple(
            (at, name, grown_mask(mask, learner.grid.resolution, self.obstacle_dilation))
            for at, name, mask in self._schedule)
        self._goal_tolerance = float(goal_tolerance)
        self._R_WE_goal = None if R_WE_goal is None else RotationMatrix(R_WE_goal)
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
        self._check_port = self.DeclareAbstractInputPort("check_status", AbstractValue.Make(NO_VERDICT))
        self._perceived_port = None
        if perceives:
            self._perceived_port = self.DeclareAbstractInputPort("perceived_occupancy",
                                                                 AbstractValue.Make(NO_OCCUPANCY))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(PlannerState(hold=initial_pose)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.policy.check_period, 0.0, self._update)
        ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareAbstractOutputPort("X_WE_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc=ticket | {self.time_ticket()})
        self.DeclareAbstractOutputPort("plan", lambda: AbstractValue.Make(NO_PLAN), self._calc_plan,
                                       prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("plan_history", lambda: AbstractValue.Make(PlannerReport()), self._calc_history,
                                       prerequisites_of_calc=ticket)

    # -- reading the context ----------------------------------------------------------------
    def state(self, context) -> PlannerState:
        """The planner's state in ``context`` (its own context)."""
        return context.get_abstract_state(self._state_index).get_value()

    def working_learner(self, time: float, regions=(), perceived=None, keep_free=(), grown: bool = True):
        """The map a plan made at ``time`` with colliding ``regions`` uses: the learner plus the
        scheduled obstacles that have appeared by then, the regions and the ``perceived`` cells
        (a bool mask), bar the added cells within ``policy.keep_free_radius`` of the points
        ``keep_free`` (the plan's start and goal) (Eq. 7). The scheduled obstacles are grown by
        ``obstacle_dilation`` unless ``grown`` is False.

        The learner itself while nothing is added; otherwise one learner per set of obstacle
        cells, kept for the plans that follow on the same set (plans do not change it, and
        what a plan leaves cached does not change the next one's path). Do not change it:
        copy it first."""
        appeared = [mask for appears_at, _, mask in (self._grown if grown else self._schedule) if appears_at <= time]
        masks = [m for m in appeared + list(regions) + [perceived] if m is not None and np.any(m)]
        if not masks and not self.repairs:
            return self.learner
        added = np.logical_or.reduce(masks) if masks else np.zeros(self.learner.grid.shape, dtype=bool)
        if len(keep_free) and added.any():
            added = self._cleared(added, keep_free)
        if self.repairs and len(keep_free):
            kept = self._repaired(keep_free[-1], added)
            if kept is not None:
                return kept
        key = hashlib.blake2b(np.packbits(added).tobytes(), digest_size=16).digest()
        working = self._maps.get(key)
        if working is None:
            working = learner_with_obstacles(self.learner, [added])
            self._maps = {key: working}  # one set at a time: the obstacles only grow within a run
        return working

    def _repaired(self, goal, added):
        """The learner kept for ``goal`` with ``added`` as its dynamic obstacles: its goal's waves
        are repaired where the cells changed instead of marched again
        (``FastMarchingLearner.set_dynamic_obstacles``; the same path as a new learner's). None
        when the cells cover a goal the learner keeps free (then a copy is made as without
        repair)."""
        key = tuple(np.asarray(goal, dtype=float).tolist())
        kept = self._kept.get(key)
        if kept is None:
            kept = _copy_of(self.learner)
            self._kept = {key: kept}  # one goal at a time
        try:
            kept.set_dynamic_obstacles(added)
        except ValueError:
            return None
        return kept

    def _tool_pose(self, context) -> RigidTransform:
        """The measured tool pose (orientation: the identity when only a tool position is read)."""
        value = np.asarray(self._tool_port.Eval(context), dtype=float).copy()
        if self._fk is None:
            return RigidTransform(value)
        plant, robot, tool_frame, plant_context = self._fk
        plant.SetPositions(plant_context, robot, value[: plant.num_positions(robot)])
        return tool_frame.CalcPoseInWorld(plant_context)

    def _tool_position(self, context) -> np.ndarray:
        return np.asarray(self._tool_pose(context).translation()).copy()

    def _verdict(self, context):
        return present(self._check_port.Eval(context)) if self._check_port.HasValue(context) else None

    def _perceived(self, context):
        """The :class:`~fml_drake.systems.perception.occupancy.PerceivedMap` on the input (None: none
        connected or no frame yet)."""
        if self._perceived_port is None or not self._perceived_port.HasValue(context):
            return None
        return present(self._perceived_port.Eval(context))

    def _waits_for_a_frame(self, context) -> bool:
        return self._perceived_port is not None and self._perceived(context) is None

    def _cleared(self, mask, points):
        """``mask`` without its cells within ``policy.keep_free_radius`` of ``points`` (the plan's
        ends stay free in the map; the check guards the arm against everything known)."""
        grid = self.learner.grid
        cells = np.flatnonzero(mask.reshape(-1))
        centres = grid.centres_of(cells)
        near = np.zeros(len(cells), dtype=bool)
        for point in points:
            near |= np.linalg.norm(centres - np.asarray(point, dtype=float), axis=1) <= self.policy.keep_free_radius
        if not near.any():
            return mask
        mask = mask.copy()
        mask.reshape(-1)[cells[near]] = False
        return mask

    # -- the update ---------------------------------------------------------------------------
    def _update(self, context, state):
        current = self.state(context)
        t = context.get_time()
        goal = frozen_array(self._goal_port.Eval(context))
        if current.hold is None:
            current = dataclasses.replace(current, hold=self._tool_pose(context))
        if current.goal is None and self._waits_for_a_frame(context):
            new = current  # the first plan waits for the cameras' first frame
        elif current.goal is None or np.linalg.norm(goal - current.goal) > self._goal_tolerance:
            new = self._on_new_goal(context, current, goal, t)
        elif current.phase is PlannerPhase.CHECKING:
            new = self._on_verdict(context, current, self._verdict(context), t)
        elif current.phase in (PlannerPhase.MOVING, PlannerPhase.STOPPING):
            new = self._on_moving(context, current, self._verdict(context), t)
        elif current.phase is PlannerPhase.BLOCKED:
            new = self._on_blocked(context, current, t)
        else:
            new = current
        if new is self.state(context):
            return EventStatus.DidNothing()
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        return EventStatus.Succeeded()

    def _on_new_goal(self, context, s: PlannerState, goal, t) -> PlannerState:
        first = s.goal is None
        s = dataclasses.replace(s, goal=goal, attempts=0, regions=() if first else s.regions,
                                R_WE_goal=self._R_WE_goal if first else None, status=None, status_text="",
                                blocked_since=None)
        if first:
            return self._plan(context, s, t, ReplanReason.FIRST_PLAN, "the first plan to the goal")
        text = f"the goal moved to {np.round(goal, 4).tolist()} m"
        if s.phase is PlannerPhase.MOVING:
            return self._stop(s, t, limit_arc=None, pending=Replan(t, ReplanReason.GOAL_MOVED, text, -1))
        if s.phase is PlannerPhase.STOPPING:
            return dataclasses.replace(s, pending=Replan(t, ReplanReason.GOAL_MOVED, text, -1))
        return self._plan(context, s, t, ReplanReason.GOAL_MOVED, text)

    def _on_verdict(self, context, s: PlannerState, verdict, t) -> PlannerState:
        if verdict is None or verdict.plan_id != s.motion.id:
            return s
        if verdict.code is CheckCode.FREE:
            released = dataclasses.replace(s.motion, released_at=t)
            return dataclasses.replace(s, phase=PlannerPhase.MOVING, motion=released, plans=s.plans[:-1] + (released,),
                                       blocked_since=None)
        if verdict.code is CheckCode.START_COLLIDES:
            if s.motion.reason is ReplanReason.FIRST_PLAN:
                return self._fail(s, MotionStatus.START_COLLIDES, verdict.text)
            if s.motion.reason in (ReplanReason.OBSTACLE_APPEARED, ReplanReason.MAP_CHANGED):
                # the obstacle appeared closer than the arm could stop (or moved into it)
                return self._fail_or_wait(context, s, t, MotionStatus.COLLISION_UNRESOLVED,
                                          f"the arm could not stop clear of what appeared: {verdict.text}")
            # what was seen now covers the arm at rest: a moving body may leave again
            return self._fail_or_wait(context, s, t, MotionStatus.START_COLLIDES, verdict.text)
        if verdict.code is CheckCode.GOAL_CONFIGURATION_COLLIDES:
            if verdict.R_WE_goal is None:
                return self._fail_or_wait(context, s, t, MotionStatus.GOAL_CONFIGURATION_COLLIDES, verdict.text)
            s = dataclasses.replace(s, R_WE_goal=verdict.R_WE_goal)
            return self._replan(context, s, t, ReplanReason.GOAL_CONFIGURATION_COLLIDES, verdict.text,
                                MotionStatus.GOAL_CONFIGURATION_COLLIDES)
        reason, status = ((ReplanReason.IK_STRAYS, MotionStatus.IK_STRAYS) if verdict.code is CheckCode.IK_STRAYS
                          else (ReplanReason.PATH_COLLIDES, MotionStatus.COLLISION_UNRESOLVED))
        region = self._region(s.motion.waypoints[0], s.goal, verdict.colliding_positions)
        if not region.any():
            return self._fail_or_wait(context, s, t, status, verdict.text + "; it lies next to the start or the goal, "
                                                                            "where no tool path can avoid it")
        s = dataclasses.replace(s, regions=s.regions + (region,))
        return self._replan(context, s, t, reason, verdict.text, status)

    def _on_moving(self, context, s: PlannerState, verdict, t) -> PlannerState:
        motion = s.motion
        if verdict is not None and verdict.plan_id == motion.id and verdict.code is CheckCode.REMAINING_COLLIDES:
            if s.phase is PlannerPhase.STOPPING:
                # the stop itself would run into what appeared: halt where the arm is
                return self._stop(s, t, limit_arc=None, pending=s.pending, halt=True)
            here = motion.pose_at(t - motion.released_at).translation()
            region = self._region(here, s.goal, verdict.colliding_positions)
            s = dataclasses.replace(s, regions=s.regions + ((region,) if region.any() else ()))
            pending = Replan(t, ReplanReason.OBSTACLE_APPEARED, verdict.text, -1)
            return self._prepare(context, self._stop(s, t, limit_arc=verdict.first_collision_arc, pending=pending), t)
        if t - motion.released_at < motion.duration:
            return s
        if s.phase is PlannerPhase.STOPPING:
            pending, prepared, key = s.pending, s.prepared, s.prepared_key
            s = dataclasses.replace(s, pending=None, attempts=0, hold=motion.end_pose, prepared=None, prepared_key=())
            if prepared is not None and key == self._map_key(context, s, t):
                # the replan made when the stop began, from where it ended, on the same map
                return dataclasses.replace(s, phase=PlannerPhase.CHECKING, motion=prepared, attempts=1)
            return self._plan(context, s, t, pending.reason, pending.text)
        return dataclasses.replace(s, phase=PlannerPhase.ARRIVED, hold=motion.end_pose, arrived_at=t,
                                   status=MotionStatus.REACHED, status_text="the goal was reached")

    # -- actions ------------------------------------------------------------------------------
    def _map_key(self, context, s: PlannerState, t) -> tuple:
        """What a plan's map is made of besides the learner: the stop it starts at the end of, the
        colliding regions, the perceived map's version and the announced obstacles that appeared."""
        perceived = self._perceived(context)
        appeared = sum(1 for appears_at, _, _ in self._schedule if appears_at <= t)
        return (s.motion.id if s.motion is not None else -1, len(s.regions),
                0 if perceived is None else perceived.version, appeared)

    def _prepare(self, context, s: PlannerState, t) -> PlannerState:
        """While the arm stops for what appeared, plan from where the stop will end
        (``policy.plan_while_stopping``): the plan is ready when the arm is at rest, and the
        check takes it then if the map has not changed meanwhile (else the planner plans again)."""
        if not self.policy.plan_while_stopping or not self._check_port.HasValue(context) or s.phase is not \
                PlannerPhase.STOPPING:
            return s
        stop = s.motion
        key = self._map_key(context, s, t)
        trial = self._plan(context, dataclasses.replace(s, hold=stop.end_pose, attempts=0), t, s.pending.reason,
                           s.pending.text, start=np.asarray(stop.end_pose.translation()))
        if trial.phase in (PlannerPhase.FAILED, PlannerPhase.BLOCKED):
            return s  # planned again once the arm is at rest
        return dataclasses.replace(s, plans=trial.plans, replans=trial.replans, prepared=trial.motion,
                                   prepared_key=key)

    def _plan(self, context, s: PlannerState, t, reason: ReplanReason, text: str, *, start=None) -> PlannerState:
        start = self._tool_position(context) if start is None else start
        perceived = self._perceived(context)
        seen = None if perceived is None else perceived.seen
        # the grown obstacles first; where they leave no path, the obstacles as they are
        grown = self._grown is not self._schedule and any(at <= t for at, _, _ in self._schedule)
        seconds = 0.0
        for attempt in ((True, False) if grown else (False,)):
            working = self.working_learner(t, s.regions, seen, keep_free=(start, s.goal), grown=attempt)
            started = time.perf_counter()
            try:
                result = working.plan(start, s.goal)
                planned = time.perf_counter()
                times = path_times(self.learner, result.path, max_speed=self._max_speed,
                                   max_acceleration=self._max_acceleration)
            except (ValueError, NoPathError) as failure:
                seconds += time.perf_counter() - started
                error = failure
                continue
            seconds += planned - started
            break
        else:
            if self._on_plan is not None:
                self._on_plan(None, seconds)
            return self._fail_or_wait(context, s, t, MotionStatus.NO_PLAN, f"no plan after {s.attempts} replan(s): "
                                      f"{error}" if s.attempts else f"no plan: {error}")
        checked = self._check_port.HasValue(context)
        motion = Motion(id=len(s.plans), kind=MotionKind.PLAN, reason=reason, waypoints=result.path, times=times,
                        R_WE=s.hold.rotation(), R_WE_goal=s.R_WE_goal, goal=s.goal, created_at=t,
                        released_at=None if checked else t, plan=result, root=len(s.plans), regions=len(s.regions),
                        text=text, orientations=self._orientations(result.path, s))
        if self._on_plan is not None:
            self._on_plan(motion, seconds)
        replans = s.replans + (Replan(t, reason, text, motion.id),) if reason is not ReplanReason.FIRST_PLAN else s.replans
        return dataclasses.replace(s, phase=PlannerPhase.CHECKING if checked else PlannerPhase.MOVING, motion=motion,
                                   plans=s.plans + (motion,), replans=replans, attempts=s.attempts + 1, pending=None)

    def _orientations(self, path, s: PlannerState) -> np.ndarray | None:
        """The learned orientations along ``path`` from the held one to the goal's (None when held).

        The learner given at construction answers, not the map with the obstacles added (the
        same experience, so the same orientations)."""
        if self.orientation == "held":
            return None
        goal = None if s.R_WE_goal is None else s.R_WE_goal.ToQuaternion().wxyz()
        return self.learner.orientations_along(path, start=s.hold.rotation().ToQuaternion().wxyz(), goal=goal)

    def _replan(self, context, s, t, reason, text, status_if_exhausted) -> PlannerState:
        if s.attempts > self.policy.max_replans:
            return self._fail_or_wait(context, s, t, status_if_exhausted,
                                      f"{text}; not resolved after {self.policy.max_replans} replans")
        return self._plan(context, s, t, reason, text)

    def _fail(self, s: PlannerState, status: MotionStatus, text: str) -> PlannerState:
        return dataclasses.replace(s, phase=PlannerPhase.FAILED, status=status, status_text=text)

    def _fail_or_wait(self, context, s: PlannerState, t, status: MotionStatus, text: str) -> PlannerState:
        """No safe plan: end with ``status``, or, for a perceiving planner with
        ``policy.blocked_wait``, hold the arm still and wait for the perceived map to change."""
        perceived = self._perceived(context)
        if not self.policy.blocked_wait > 0 or perceived is None or s.goal is None:
            return self._fail(s, status, text)
        since = t if s.blocked_since is None else s.blocked_since
        return dataclasses.replace(s, phase=PlannerPhase.BLOCKED, blocked_since=since, blocked_version=perceived.version,
                                   blocked_status=status, blocked_text=text, blocked_tried_at=t, pending=None,
                                   prepared=None, prepared_key=())

    def _on_blocked(self, context, s: PlannerState, t) -> PlannerState:
        """Held still without a safe plan: plan again once the perceived map has changed, or end
        ``blocked`` after ``policy.blocked_wait`` s."""
        if t - s.blocked_since > self.policy.blocked_wait + 1e-9:
            return self._fail(s, MotionStatus.BLOCKED,
                              f"no safe plan for {t - s.blocked_since:.2f} s, the arm held still: {s.blocked_text}")
        perceived = self._perceived(context)
        if perceived is None or perceived.version == s.blocked_version or \
                t - s.blocked_tried_at < self.policy.blocked_retry_period - 1e-9:
            return s
        # the colliding regions were found on the map that has changed: only what is seen counts now
        s = dataclasses.replace(s, regions=(), attempts=0)
        return self._plan(context, s, t, ReplanReason.MAP_CHANGED,
                          f"the perceived map changed (version {perceived.version}) while the arm waited: "
                          f"{s.blocked_text}")

    def _region(self, start, goal, positions) -> np.ndarray:
        region = colliding_region(self.learner.grid, positions, self.policy.region_radius,
                                  keep_free=np.vstack([start, goal]), keep_free_radius=self.policy.keep_free_radius)
        region.flags.writeable = False
        return region

    def _stop(self, s: PlannerState, t, *, limit_arc, pending: Replan, halt: bool = False) -> PlannerState:
        """Bring the released motion to rest along its own path, before ``limit_arc`` (m along the
        root path, minus the policy's margin) if given; ``halt`` stops it where it is."""
        motion = s.motion
        tau = t - motion.released_at
        stop = stop_motion(motion, tau, t, id=len(s.plans), deceleration=np.inf if halt else self._max_acceleration,
                           limit_arc=None if limit_arc is None else limit_arc - self.policy.stop_margin,
                           emergency_deceleration=self.policy.emergency_deceleration, text=pending.text,
                           reason=pending.reason)
        return dataclasses.replace(s, phase=PlannerPhase.STOPPING, motion=stop, plans=s.plans + (stop,),
                                   pending=pending)

    # -- outputs ------------------------------------------------------------------------------
    def _calc_pose(self, context, output):
        s = self.state(context)
        if s.motion is not None and s.motion.released_at is not None:
            output.set_value(planned_pose((s.motion,), context.get_time()))
        else:
            output.set_value(s.hold if s.hold is not None else RigidTransform())

    def _calc_plan(self, context, output):
        output.set_value(optional_value(self.state(context).motion, NO_PLAN))

    def _calc_history(self, context, output):
        s = self.state(context)
        output.set_value(PlannerReport(phase=s.phase, status=s.status, status_text=s.status_text, plans=s.plans,
                                       replans=s.replans, regions=s.regions, arrived_at=s.arrived_at))


def planned_pose(released, t: float) -> RigidTransform:
    """The pose the planner commands at simulated time ``t`` (its ``X_WE_desired``), from the
    motions it released (``PlannerReport.released``, in order): the last one released by then,
    ``t - released_at`` into it, or the first one's start pose before any release."""
    if not released:
        raise ValueError("no motion was released")
    current = released[0]
    for motion in released:
        if motion.released_at <= t:
            current = motion
    return current.pose_at(max(t - current.released_at, 0.0))


def stop_motion(motion: Motion, tau: float, t: float, *, id: int, deceleration: float, limit_arc=None,
                emergency_deceleration: float = np.inf, reason=ReplanReason.OBSTACLE_APPEARED, text: str = "",
                samples: int = 40) -> Motion:
    """A STOP motion: ``motion``, ``tau`` s after its release, braked to rest along its own path.

    The tool decelerates at ``deceleration`` (m/s^2) from its current speed; if that would pass
    ``limit_arc`` (m along the root path) it brakes harder, up to ``emergency_deceleration``, to
    stop there (and as hard as allowed if even that does not suffice). The stop's waypoints lie
    on the motion's path, its orientation follows the motion's.
    """
    s_now = motion.arc_at(tau)
    v = motion.speed_at(tau)
    a = float(deceleration)
    if limit_arc is not None and v > 0:
        room = limit_arc - motion.arc_offset - s_now
        needed = v * v / (2 * max(room, 1e-9))
        if needed > a:
            a = min(needed, float(emergency_deceleration))
    distance = 0.0 if v <= 0 else min(v * v / (2 * a), motion.length - s_now)
    arcs = s_now + distance * np.linspace(0.0, 1.0, samples if distance > 0 else 1)
    # the path's own vertices in that stretch too, so the stop's polyline is the path itself
    vertices = motion.arc[(motion.arc > s_now) & (motion.arc < s_now + distance)]
    arcs = np.unique(np.concatenate([arcs, vertices]))
    if distance > 0:
        times = (v - np.sqrt(np.maximum(v * v - 2 * a * (arcs - s_now), 0.0))) / a
        times[-1] = max(times[-1], times[-2] + 1e-9)
    else:
        times = np.zeros(1)
    waypoints = np.stack([motion.position_at_arc(s) for s in arcs])
    R_start = motion.orientation_at_arc(s_now)
    R_end = None if motion.R_WE_goal is None else motion.orientation_at_arc(arcs[-1])
    orientations = None
    if motion.orientations is not None:
        orientations = quaternions_of([motion.orientation_at_arc(s) for s in arcs])
    return Motion(id=id, kind=MotionKind.STOP, reason=reason, waypoints=waypoints, times=times, R_WE=R_start,
                  R_WE_goal=R_end, goal=motion.goal, created_at=t, released_at=t, plan=None, parent=motion.id,
                  root=motion.root, arc_offset=motion.arc_offset + s_now, regions=motion.regions, text=text,
                  orientations=orientations)
