"""The whole-arm check: the planner only knows the tool point, this looks at every link.

A joint path (K, nq) is checked configuration by configuration and along every edge between
consecutive configurations (at the checker's ``edge_step_size``) with Drake's
``SceneGraphCollisionChecker``. When it collides, the tool positions of the colliding
configurations, grown by a radius, become the *colliding region*: cells the planner is then
told are obstacles (Eq. 7) so that its next path keeps the tool, and with it the arm, away.

:class:`WholeArmCheck` does this inside the station's diagram. For every new plan it rolls the
station's own differential IK out ahead (the same integration, from the joints it commands
now), so the joint path it checks is the one the arm will be commanded, and it reports the
plan free (the planner releases it) or why not. While a plan runs it keeps the predicted
joints of the rest of the motion, and checks them again against the scene as it is now
whenever the scene changes (a ``late_*`` obstacle appears): the planner then stops the arm
before the first predicted collision and replans.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.planning import RobotCollisionType
from pydrake.solvers import Solve
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem
from scipy.spatial import cKDTree

from fml_drake.systems.values import NO_OCCUPANCY, NO_PLAN, NO_VERDICT, Immutable, frozen_array, optional_value, present

__all__ = [
    "CheckCode",
    "CheckResult",
    "CheckStatus",
    "CheckStage",
    "GoalRepair",
    "Rollout",
    "WholeArmCheck",
    "check_joint_path",
    "colliding_region",
    "describe_collision",
    "distance_to_polyline",
    "min_clearance",
    "repair_goal_orientation",
    "roll_out",
]


@dataclass
class CheckResult:
    """Outcome of :func:`check_joint_path`.

    Attributes:
        collision_free: no configuration and no edge collides.
        colliding_configurations: indices k whose configuration q[k] collides.
        colliding_edges: indices k whose edge q[k] -> q[k+1] collides.
        goal_collides: the last configuration collides.
        first_collision: a sentence naming the first colliding pair of bodies, or "".
        seconds: wall time of the check.
        colliding_indices: the union of both, sorted.
    """

    collision_free: bool
    colliding_configurations: np.ndarray
    colliding_edges: np.ndarray
    goal_collides: bool
    first_collision: str = ""
    seconds: float = 0.0
    colliding_indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def describe_collision(checker, q) -> str:
    """Name the colliding (or closest) body pair at ``q``, e.g. ``"forearm_link - box::box_link"``."""
    plant = checker.plant()
    clearance = checker.CalcRobotClearance(np.asarray(q, dtype=float), 0.05)
    distances = clearance.distances()
    if len(distances) == 0:
        return "no bodies within 5 cm"
    i = int(np.argmin(distances))
    robot_body = plant.get_body(clearance.robot_indices()[i])
    other_body = plant.get_body(clearance.other_indices()[i])
    if other_body.index() == plant.world_body().index() and checker.GetAllAddedCollisionShapes():
        other = "the perceived cells"  # the only shapes on the world body: PerceivedWorld's boxes
    else:
        other = f"{plant.GetModelInstanceName(other_body.model_instance())}::{other_body.name()}"
    return f"{robot_body.name()} - {other} (signed distance {distances[i] * 1000:.1f} mm)"


def check_joint_path(checker, q_path) -> CheckResult:
    """Check configurations and edges of a joint path (K, nq) against the whole scene."""
    started = time.perf_counter()
    q_path = np.asarray(q_path, dtype=float)
    if q_path.ndim != 2 or q_path.shape[1] != checker.plant().num_positions() or len(q_path) < 1:
        raise ValueError(f"q_path must have shape (K >= 1, {checker.plant().num_positions()}), got {q_path.shape}")
    free = np.asarray(checker.CheckConfigsCollisionFree(list(q_path)), dtype=bool)
    edge_free = np.ones(max(len(q_path) - 1, 0), dtype=bool)
    # Drake checks an edge at ceil(length / edge_step_size) steps from its start, and its end: an
    # edge no longer than one step is its two ends, checked above already. The longer ones between
    # free ends go to Drake together (in parallel, as the configurations do).
    step = checker.edge_step_size()
    longer = [k for k in range(len(q_path) - 1) if free[k] and free[k + 1]
              and checker.ComputeConfigurationDistance(q_path[k], q_path[k + 1]) > step]
    if longer:
        edges = [(q_path[k], q_path[k + 1]) for k in longer]
        edge_free[longer] = np.asarray(checker.CheckEdgesCollisionFree(edges), dtype=bool)
    bad_configs = np.flatnonzero(~free)
    bad_edges = np.flatnonzero(~edge_free)
    indices = np.union1d(bad_configs, bad_edges).astype(int)
    first = ""
    if len(indices):
        first = describe_collision(checker, q_path[indices[0]])
    return CheckResult(
        collision_free=len(indices) == 0,
        colliding_configurations=bad_configs,
        colliding_edges=bad_edges,
        goal_collides=bool(not free[-1]),
        first_collision=first,
        seconds=time.perf_counter() - started,
        colliding_indices=indices,
    )


def distance_to_polyline(points, polyline) -> np.ndarray:
    """Distance (n,) from each point (n, d) to the nearest point of a polyline (m, d) (d = 3 by
    default for flat input; joint paths work the same with d = nq).

    Exact, and without testing every point against every segment: points are laid along the
    segments (their ends, and more on a segment longer than the median, at most that far apart)
    in a k-d tree; the segment of each point's nearest tree point gives a distance ``r`` that
    bounds the answer, and a segment nearer than ``r`` has a tree point within ``r`` plus half
    that spacing, so only those segments are measured (the same arithmetic on each pair, so the
    same bits as measuring every segment).
    """
    polyline = np.asarray(polyline, dtype=float)
    dimension = polyline.shape[-1] if polyline.ndim == 2 else 3
    points = np.asarray(points, dtype=float).reshape(-1, dimension)
    polyline = polyline.reshape(-1, dimension)
    if len(polyline) == 1:
        return np.linalg.norm(points - polyline[0], axis=1)
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    best = np.full(len(points), np.inf)
    if len(points) == 0:
        return best
    length = np.sqrt(length2)
    spacing = max(float(np.median(length)), 1e-12)
    pieces = np.maximum(np.ceil(length / spacing).astype(np.int64), 1)  # a segment's tree points: pieces + 1
    owner = np.repeat(np.arange(len(a)), pieces + 1)
    fraction = np.arange(len(owner)) - np.repeat(np.cumsum(pieces + 1) - (pieces + 1), pieces + 1)
    fraction = fraction / np.repeat(pieces, pieces + 1)
    tree = cKDTree(a[owner] + fraction[:, None] * ab[owner])
    _, first = tree.query(points)
    segment = owner[first]
    bound = _segment_distance(points, a[segment], ab[segment], length2[segment])
    # tree points on a segment are at most its length / pieces <= spacing apart
    reach = bound * (1 + 1e-12) + 0.5 * float((length / pieces).max()) + 1e-12
    for start in range(0, len(points), 512):  # chunks keep the candidate pairs few
        near = tree.query_ball_point(points[start:start + 512], reach[start:start + 512], return_sorted=False)
        counts = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(near))
        which = np.repeat(np.arange(start, start + len(near)), counts)
        candidates = owner[np.fromiter((k for n in near for k in n), dtype=np.int64, count=int(counts.sum()))]
        pairs = np.unique(which * len(a) + candidates)  # a segment once per point
        which, candidates = pairs // len(a), pairs % len(a)
        distance = _segment_distance(points[which], a[candidates], ab[candidates], length2[candidates])
        np.minimum.at(best, which, distance)
    return best


def _segment_distance(p, a, ab, length2) -> np.ndarray:
    """Distance of each point p (k, d) from its segment [a, a + ab] (k, d)."""
    u = np.clip(np.sum((p - a) * ab, axis=1) / length2, 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=1)


def colliding_region(grid, tool_positions, radius: float, *, keep_free=(), keep_free_radius: float = 0.0) -> np.ndarray:
    """Cells within ``radius`` (m) of the given tool positions (n, 3): bool ``grid.shape``.

    ``keep_free`` (k, 3) are points that must stay reachable (a plan's start and goal): no
    cell within ``keep_free_radius`` of them is in the region, and a tool position closer
    than ``radius + keep_free_radius`` to one of them gets a ball only as large as fits
    outside that free ball (none if that is under one cell). Cutting the free ball out of
    full-size balls is not enough: a colliding position right next to a free goal would
    wall the goal in, leaving it a free pocket no path can enter.
    """
    tool_positions = np.asarray(tool_positions, dtype=float).reshape(-1, 3)
    keep = np.asarray(keep_free, dtype=float).reshape(-1, 3)
    mask = np.zeros(grid.shape, dtype=bool)
    radii = np.full(len(tool_positions), float(radius))
    if len(keep) and len(tool_positions):
        gaps = np.linalg.norm(tool_positions[:, None, :] - keep[None, :, :], axis=2).min(axis=1)
        radii = np.minimum(radii, gaps - keep_free_radius)
    reach = int(np.ceil(radius / grid.resolution)) + 1
    offsets = np.arange(-reach, reach + 1)
    for p, radius in zip(tool_positions, radii):
        if radius < grid.resolution:
            continue
        centre = grid.cell_of(p)[0]
        ranges = [np.clip(centre[a] + offsets, 0, grid.shape[a] - 1) for a in range(3)]
        ranges = [np.unique(r) for r in ranges]
        axes = [grid.lower[a] + (ranges[a] + 0.5) * grid.resolution for a in range(3)]
        d2 = (axes[0][:, None, None] - p[0]) ** 2 + (axes[1][None, :, None] - p[1]) ** 2 + (axes[2][None, None, :] - p[2]) ** 2
        block = np.ix_(*ranges)
        mask[block] |= d2 <= radius * radius
    for p in keep:
        if keep_free_radius > 0:
            mask &= ~colliding_region(grid, p, keep_free_radius)
    return mask


def min_clearance(checker, q_samples, influence_distance: float = 0.3) -> float:
    """Smallest signed distance (m) between the arm and the environment over ``q_samples`` (K, nq);
    ``influence_distance`` when nothing is that close.

    Each configuration is asked within 5 cm, then 10 cm, then ``influence_distance``, stopping at
    the first answer that holds an environment pair: Drake reports every pair nearer than the
    distance asked, so the nearest of them is the nearest of all (the same value as asking the
    whole distance at once, which costs about ten times as much at 30 cm)."""
    radii = [r for r in (0.05, 0.1) if r < influence_distance] + [influence_distance]
    best = np.inf
    for q in q_samples:
        q = np.asarray(q, dtype=float)
        for radius in radii:
            clearance = checker.CalcRobotClearance(q, radius)
            distances = np.asarray(clearance.distances())
            environment = np.array([t == RobotCollisionType.kEnvironmentCollision
                                    for t in clearance.collision_types()], dtype=bool)
            if environment.any():
                best = min(best, float(distances[environment].min()))
                break
    return best if np.isfinite(best) else influence_distance


@dataclass
class GoalRepair:
    """A tool orientation at the goal whose arm configuration is free.

    Attributes:
        R_WE_goal: orientation of the tool at the goal (RotationMatrix).
        q_goal: (nq,) the arm configuration reaching the goal with it.
        tilt: angle (rad) between it and the orientation first tried.
        clearance: arm-environment signed distance at ``q_goal``, m.
        candidates_tried: how many orientations were examined.
    """

    R_WE_goal: object
    q_goal: np.ndarray
    tilt: float
    clearance: float
    candidates_tried: int


def _tilts(R_WE, angles, directions: int):
    """Orientations tilted from ``R_WE`` about horizontal world axes, smallest tilt first."""
    R0 = RotationMatrix(R_WE)
    for angle in angles:
        for k in range(directions):
            phi = 2 * np.pi * k / directions
            axis = np.array([np.cos(phi), np.sin(phi), 0.0])
            yield float(angle), RotationMatrix(AngleAxis(angle, axis)) @ R0


def repair_goal_orientation(
    checker,
    tool_frame,
    q_goal,
    goal,
    R_WE,
    *,
    angles=(0.25, 0.5, 0.75, 1.0),
    directions: int = 8,
    margin: float = 0.005,
    position_tolerance: float = 1e-4,
):
    """Look for a tool orientation at ``goal`` whose arm configuration clears the scene.

    A 6-joint arm reaching a goal *pose* has no freedom left: if that configuration collides,
    no tool path can help. Tilting the tool moves the wrist and the forearm, so this tries
    orientations tilted from ``R_WE`` about horizontal axes (smallest tilts first), solves
    inverse kinematics for each from ``q_goal`` (so the arm stays on the same branch), and
    returns the one with the largest clearance above ``margin``, or None.

    Args:
        checker: the whole-arm SceneGraphCollisionChecker.
        tool_frame: the tool frame E **of the checker's plant**.
        q_goal: (nq,) the colliding goal configuration (initial guess).
        goal: (3,) tool goal position in W.
        R_WE: the orientation that was held (RotationMatrix).
    """
    plant = checker.plant()
    goal = np.asarray(goal, dtype=float)
    best, tried = None, 0
    for tilt, R_candidate in _tilts(R_WE, angles, directions):
        tried += 1
        ik = InverseKinematics(plant, with_joint_limits=True)
        ik.AddPositionConstraint(tool_frame, np.zeros(3), plant.world_frame(),
                                 goal - position_tolerance, goal + position_tolerance)
        ik.AddOrientationConstraint(plant.world_frame(), R_candidate, tool_frame, RotationMatrix(), 1e-4)
        program = ik.get_mutable_prog()
        program.AddQuadraticErrorCost(np.eye(len(q_goal)), np.asarray(q_goal), ik.q())
        result = Solve(program, np.asarray(q_goal))
        if not result.is_success():
            continue
        q = result.GetSolution(ik.q())
        if not checker.CheckConfigCollisionFree(q):
            continue
        clearance = min_clearance(checker, [q], influence_distance=0.2)
        if clearance >= margin and (best is None or clearance > best.clearance):
            best = GoalRepair(R_WE_goal=R_candidate, q_goal=q, tilt=tilt, clearance=clearance,
                              candidates_tried=tried)
        if best is not None and tilt > best.tilt:
            break  # prefer the smallest tilt that works
    if best is not None:
        best.candidates_tried = tried
    return best


# -- the check inside the station's diagram ------------------------------------------------------
class CheckCode(enum.Enum):
    """The check's verdict on a plan (the code written to summary.json beside a sentence)."""

    FREE = "free"
    START_COLLIDES = "start_collides"
    PATH_COLLIDES = "path_collides"
    GOAL_CONFIGURATION_COLLIDES = "goal_configuration_collides"
    IK_STRAYS = "ik_strays"
    REMAINING_COLLIDES = "remaining_collides"


@dataclass(frozen=True)
class CheckStage(Immutable):
    """The scene as it is from ``start`` s on: its checker and what is in it.

    Attributes:
        start: s after the motion starts.
        checker: a whole-arm SceneGraphCollisionChecker of that scene.
        late_models: names of the ``late_*`` models present.
    """

    start: float
    checker: object
    late_models: tuple = ()
    scene: object = None  # the checker plant's Scene handles (for inverse kinematics with distance constraints)

    @property
    def label(self) -> str:
        return "the scene with " + ", ".join(self.late_models) if self.late_models else "the scene as taught"


@dataclass(frozen=True)
class Rollout(Immutable):
    """The joints differential IK will command for a plan, predicted when it was checked.

    Attributes:
        plan_id: the PLAN motion rolled out.
        times: (K,) simulated times of the differential IK states (the first: the check's time).
        q: (K, nq) joint positions. tool_W: (K, 3) their tool positions (forward kinematics).
        desired_W: (K, 3) the commanded tool positions they answer.
        arc: (K,) m along the plan's path of those commanded positions.
    """

    plan_id: int
    times: np.ndarray
    q: np.ndarray
    tool_W: np.ndarray
    desired_W: np.ndarray
    arc: np.ndarray

    def __post_init__(self):
        for name in ("times", "q", "tool_W", "desired_W", "arc"):
            object.__setattr__(self, name, frozen_array(getattr(self, name)))

    @property
    def ik_error(self) -> float:
        """Largest distance (m) between the rolled-out tool and the commanded position."""
        return float(np.max(np.linalg.norm(self.tool_W - self.desired_W, axis=1)))


def roll_out(dik, motion, q0, t_check: float, X_hold: RigidTransform, *, check_period: float,
             settle: float) -> Rollout:
    """The joints differential IK ``dik`` commands for ``motion`` released at the planner's
    first update after ``t_check`` (``check_period`` later), from ``q0`` with the tool held at
    ``X_hold`` until then, and ``settle`` s past the motion's end: the station's steps exactly
    (:meth:`~fml_drake.systems.station.control.DifferentialIK.step`, one per ``dik.time_step``).
    The commanded poses are interpolated for all the steps at once (:meth:`Motion.poses_at`)."""
    h = dik.time_step
    t_release = t_check + check_period
    end = t_release + motion.duration + settle
    steps = np.arange(int(np.ceil((end - t_check) / h)) + 1)
    t = t_check + steps * h
    # the planner's update at t_release comes before differential IK's step at that time
    moving = t >= t_release - 1e-9
    poses, arcs = motion.poses_at(t[moving] - t_release)
    first = len(t) - len(poses)  # the steps before the release hold the tool
    commanded = [X_hold] * first + poses
    qs, tool = [np.asarray(q0, dtype=float)], []
    for X in commanded:  # each step gives the tool position at the joints it starts from
        q, p_WE = dik.step_with_tool_position(qs[-1], X)
        qs.append(q)
        tool.append(p_WE)
    tool.append(dik.tool_position(qs[-1]))
    qs = np.asarray(qs)
    held = np.asarray(X_hold.translation())
    desired = np.concatenate([np.tile(held, (first + 1, 1)), np.asarray([X.translation() for X in poses]).reshape(-1, 3)])
    arc = np.concatenate([[0.0], motion.arc_offset + np.concatenate([np.zeros(first), arcs])])
    return Rollout(plan_id=motion.root, times=np.concatenate([[t_check], t]), q=qs, tool_W=np.stack(tool),
                   desired_W=desired, arc=arc)


@dataclass(frozen=True)
class CheckStatus(Immutable):
    """One verdict of :class:`WholeArmCheck`.

    Attributes:
        plan_id: the motion it is about. code: the verdict. text: one sentence.
        time: simulated time of the check. stage: index of the scene stage checked against.
        ik_error: m, differential IK's largest deviation from the commanded tool path.
        configurations: how many configurations were checked (with their edges).
        colliding_positions: (k, 3) tool positions of the colliding (or straying) samples.
        first_collision_arc: m along the plan's path where the first collision would be.
        first_collision_time: simulated time it would happen at.
        R_WE_goal: a tilted goal orientation that frees a colliding goal configuration, or None.
    """

    plan_id: int
    code: CheckCode
    text: str
    time: float
    stage: int
    ik_error: float = 0.0
    configurations: int = 0
    colliding_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    first_collision_arc: float | None = None
    first_collision_time: float | None = None
    R_WE_goal: RotationMatrix | None = None

    def __post_init__(self):
        object.__setattr__(self, "colliding_positions", frozen_array(self.colliding_positions).reshape(-1, 3))


@dataclass(frozen=True)
class CheckWorld:
    """What one check tests against (:meth:`WholeArmCheck.world_at`).

    Attributes:
        index: the scene stage's index, or the perceived map's version (what a verdict's
            ``stage`` holds: a running motion is checked again when it changes).
        checker: the collision checker. label: how a verdict names it.
        start: s, since when it holds. tool_frame: the tool frame of the checker's plant.
    """

    index: int
    checker: object
    label: str
    start: float
    tool_frame: object


@dataclass(frozen=True)
class CheckState(Immutable):
    """The check's abstract state: the latest verdict, the running plan's rollout, every verdict."""

    status: CheckStatus | None = None
    rollout: Rollout | None = None
    history: tuple = ()


class WholeArmCheck(LeafSystem):
    """
    .. pydrake_system::

        name: WholeArmCheck
        input_ports:
        - plan
        - X_WE_desired
        - joint_positions_commanded
        output_ports:
        - check_status
        - check_history

    Checks every new plan's joint path before the planner releases it, and the rest of the
    running motion whenever the scene changes.

    Every ``policy.check_period`` seconds: a plan waiting for release (``plan`` input, a
    :class:`~fml_drake.systems.planner.system.Motion` without ``released_at``) is rolled out with the
    station's differential IK from ``joint_positions_commanded``, the pose held until the
    planner's next update (``X_WE_desired``) and the plan's poses after it; the joint path is
    then checked for the tool straying from the plan (more than ``policy.max_ik_deviation``),
    and for whole-arm collisions, configuration by configuration and along every edge, against
    the scene as it is at that time. A running motion is checked again, from where it is to its
    end, when the scene changes (the stage of ``stages`` the time falls in) or when the planner
    releases a stop along it.

    ``check_status`` is the latest :class:`CheckStatus` (None before the first);
    ``check_history`` the tuple of all of them.

    Perceived obstacles (``perceived`` given): the scene checked against is the first stage's
    plus the cells the cameras have seen so far (the ``perceived_occupancy`` input's ``seen``, as
    boxes in the stage's checker: :class:`~fml_drake.systems.check.perceived.PerceivedWorld`);
    a verdict's ``stage`` is then the perceived map's ``version``, and a running motion is
    checked again whenever it grows.

    Args:
        stages: :class:`CheckStage` s, in time order, the first starting at 0.
        dik: the station's :class:`~fml_drake.systems.station.control.DifferentialIK` (its ``step`` is reused).
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy`.
        perceived: a :class:`~fml_drake.systems.check.perceived.PerceivedWorld` on a checker of
            the first stage's scene (then ``stages`` must be that one stage), or None.
    """

    def __init__(self, *, stages, dik, policy, perceived=None):
        super().__init__()
        self._stages = tuple(sorted(stages, key=lambda stage: stage.start))
        if not self._stages or self._stages[0].start > 0:
            raise ValueError("the first check stage must start at 0 s")
        if perceived is not None and len(self._stages) != 1:
            raise ValueError("a check of perceived obstacles takes one stage (the scene without them), "
                             f"got {len(self._stages)}")
        self._dik = dik
        self._policy = policy
        self._perceived = perceived
        self._tool_frames = [stage.scene.tool_frame for stage in self._stages]
        nq = dik.num_positions
        self._plan_port = self.DeclareAbstractInputPort("plan", AbstractValue.Make(NO_PLAN))
        self._pose_port = self.DeclareAbstractInputPort("X_WE_desired", AbstractValue.Make(RigidTransform()))
        self._q_port = self.DeclareVectorInputPort("joint_positions_commanded", BasicVector(nq))
        self._perceived_port = None
        if perceived is not None:
            self._perceived_port = self.DeclareAbstractInputPort("perceived_occupancy",
                                                                 AbstractValue.Make(NO_OCCUPANCY))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(CheckState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(policy.check_period, 0.0, self._update)
        ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareAbstractOutputPort("check_status", lambda: AbstractValue.Make(NO_VERDICT), self._calc_status,
                                       prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("check_history", lambda: AbstractValue.Make(()), self._calc_history,
                                       prerequisites_of_calc=ticket)

    def state(self, context) -> CheckState:
        return context.get_abstract_state(self._state_index).get_value()

    def stage_at(self, t: float) -> int:
        """Index of the scene stage at simulated time ``t``."""
        return max(i for i, stage in enumerate(self._stages) if stage.start <= t + 1e-9)

    @property
    def stages(self) -> tuple:
        return self._stages

    @property
    def perceives(self) -> bool:
        return self._perceived is not None

    def world_at(self, context) -> "CheckWorld":
        """What a check in ``context`` tests against: the scene stage of its time, or the scene as
        taught plus what the cameras have seen."""
        if self._perceived is None:
            stage = self.stage_at(context.get_time())
            info = self._stages[stage]
            return CheckWorld(index=stage, checker=info.checker, label=info.label, start=info.start,
                              tool_frame=self._tool_frames[stage])
        perceived = present(self._perceived_port.Eval(context)) if self._perceived_port.HasValue(context) else None
        checker = self._perceived.checker_for(perceived)
        if not perceived or perceived.version == 0:
            return CheckWorld(index=0, checker=checker, label=self._stages[0].label, start=0.0,
                              tool_frame=self._tool_frames[0])
        last = perceived.changes[-1][0]
        return CheckWorld(index=perceived.version, checker=checker, start=last, tool_frame=self._tool_frames[0],
                          label=f"the scene with the {int(perceived.seen.sum())} cells perceived by {last:.2f} s")

    def _update(self, context, state):
        motion = present(self._plan_port.Eval(context))
        current = self.state(context)
        if motion is None:
            return EventStatus.DidNothing()
        t = context.get_time()
        world = self.world_at(context)
        stage = world.index
        status = current.status
        if motion.released_at is None:
            if status is not None and status.plan_id == motion.id:
                return EventStatus.DidNothing()
            q0 = np.asarray(self._q_port.Eval(context), dtype=float).copy()
            rollout = self.rollout(motion, q0, t, self._pose_port.Eval(context))
            new = CheckState(status=self._check_plan(motion, rollout, t, world), rollout=rollout,
                             history=current.history)
        elif status is None or status.plan_id != motion.id or status.stage != stage:
            if current.rollout is None or current.rollout.plan_id != motion.root:
                return EventStatus.DidNothing()
            new = CheckState(status=self._check_remaining(motion, current.rollout, t, world),
                             rollout=current.rollout, history=current.history)
        else:
            return EventStatus.DidNothing()
        new = CheckState(status=new.status, rollout=new.rollout, history=new.history + (new.status,))
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        return EventStatus.Succeeded()

    def rollout(self, motion, q0, t_check: float, X_hold: RigidTransform) -> Rollout:
        """The joints the station's differential IK will produce for ``motion`` if the planner
        releases it at its next update after ``t_check``, starting from ``q0``."""
        return roll_out(self._dik, motion, q0, t_check, X_hold, check_period=self._policy.check_period,
                        settle=self._policy.rollout_settle)

    def _check_plan(self, motion, rollout: Rollout, t, world: "CheckWorld") -> CheckStatus:
        checker = world.checker
        base = dict(plan_id=motion.id, time=t, stage=world.index, ik_error=rollout.ik_error,
                    configurations=len(rollout.q))
        if not checker.CheckConfigCollisionFree(rollout.q[0]):
            return CheckStatus(code=CheckCode.START_COLLIDES, text=f"the start configuration collides "
                               f"({describe_collision(checker, rollout.q[0])})", **base)
        deviation = np.linalg.norm(rollout.tool_W - rollout.desired_W, axis=1)
        if rollout.ik_error > self._policy.max_ik_deviation:
            strayed = rollout.desired_W[deviation > self._policy.max_ik_deviation]
            return CheckStatus(code=CheckCode.IK_STRAYS, colliding_positions=strayed, text=(
                f"differential IK did not follow the planned tool path (deviation up to {rollout.ik_error * 1000:.1f} mm, "
                f"allowed {self._policy.max_ik_deviation * 1000:.1f} mm, first at {np.round(strayed[0], 3).tolist()} m)"),
                **base)
        result = check_joint_path(checker, rollout.q)
        if result.collision_free:
            return CheckStatus(code=CheckCode.FREE, text=f"free: {len(rollout.q)} configurations and their edges "
                               f"checked against {world.label}", **base)
        first = int(result.colliding_indices[0])
        collision = dict(colliding_positions=rollout.tool_W[result.colliding_indices],
                         first_collision_arc=float(rollout.arc[first]), first_collision_time=float(rollout.times[first]))
        if result.goal_collides:
            return self._goal_verdict(motion, rollout, checker, world.tool_frame, base, collision)
        return CheckStatus(code=CheckCode.PATH_COLLIDES, text=f"whole-arm collision on the way "
                           f"({result.first_collision})", **base, **collision)

    def _goal_verdict(self, motion, rollout, checker, tool_frame, base, collision) -> CheckStatus:
        q_goal = rollout.q[-1]
        # a held tool tilts from the orientation it holds, a turning one from the one it ends with
        R_from = motion.R_WE if motion.orientations is None else motion.end_orientation
        repair = repair_goal_orientation(checker, tool_frame, q_goal, motion.goal, R_from)
        text = f"the arm collides at the goal configuration ({describe_collision(checker, q_goal)})"
        if repair is None:
            text += ("; no tilted tool orientation up to 1 rad frees it, and a tool path alone cannot change the "
                     "arm's configuration at the goal")
        else:
            text += f"; the tool tilted {repair.tilt:.2f} rad at the goal clears it by {repair.clearance * 1000:.1f} mm"
        return CheckStatus(code=CheckCode.GOAL_CONFIGURATION_COLLIDES, text=text,
                           R_WE_goal=None if repair is None else repair.R_WE_goal, **base, **collision)

    def _check_remaining(self, motion, rollout: Rollout, t, world: "CheckWorld") -> CheckStatus:
        """Check the rolled-out joints from the motion's current arc to its end."""
        now = motion.arc_offset + motion.arc_at(t - motion.released_at)
        end = motion.arc_offset + motion.length
        # the samples still ahead (a plan's include the arm settling at its goal)
        indices = np.flatnonzero((rollout.arc >= now - 1e-9) & (rollout.arc <= end + 1e-9))
        base = dict(plan_id=motion.id, time=t, stage=world.index, ik_error=rollout.ik_error,
                    configurations=len(indices))
        if len(indices) == 0:
            return CheckStatus(code=CheckCode.FREE, text="nothing left to check", **base)
        result = check_joint_path(world.checker, rollout.q[indices])
        if result.collision_free:
            return CheckStatus(code=CheckCode.FREE, text=f"the rest of the motion ({len(indices)} configurations) stays "
                               f"free in {world.label}", **base)
        colliding = indices[result.colliding_indices]
        first = int(colliding[0])
        return CheckStatus(
            code=CheckCode.REMAINING_COLLIDES, colliding_positions=rollout.tool_W[colliding],
            first_collision_arc=float(rollout.arc[first]), first_collision_time=float(rollout.times[first]),
            text=(f"{world.label} from {world.start:.2f} s on: the rest of the motion would collide "
                  f"({result.first_collision}) {rollout.arc[first] - now:.3f} m further along the path"), **base)

    def _calc_status(self, context, output):
        output.set_value(optional_value(self.state(context).status, NO_VERDICT))

    def _calc_history(self, context, output):
        output.set_value(self.state(context).history)
