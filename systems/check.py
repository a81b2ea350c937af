"""The whole-arm check: the planner only knows the tool point, this looks at every link.

A joint path (K, 6) is checked configuration by configuration and along every edge between
consecutive configurations (at the checker's ``edge_step_size``) with Drake's
``SceneGraphCollisionChecker``. When it collides, the tool positions of the colliding
configurations, grown by a radius, become the *colliding region*: cells the planner is then
told are obstacles (Eq. 7) so that its next path keeps the tool, and with it the arm, away.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CheckResult",
    "GoalRepair",
    "check_joint_path",
    "colliding_region",
    "describe_collision",
    "distance_to_polyline",
    "repair_goal_orientation",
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
    other = f"{plant.GetModelInstanceName(other_body.model_instance())}::{other_body.name()}"
    return f"{robot_body.name()} - {other} (signed distance {distances[i] * 1000:.1f} mm)"


def check_joint_path(checker, q_path) -> CheckResult:
    """Check configurations and edges of a joint path (K, nq) against the whole scene."""
    import time

    started = time.perf_counter()
    q_path = np.asarray(q_path, dtype=float)
    if q_path.ndim != 2 or q_path.shape[1] != checker.plant().num_positions() or len(q_path) < 1:
        raise ValueError(f"q_path must have shape (K >= 1, {checker.plant().num_positions()}), got {q_path.shape}")
    free = np.asarray(checker.CheckConfigsCollisionFree(list(q_path)), dtype=bool)
    edge_free = np.ones(max(len(q_path) - 1, 0), dtype=bool)
    for k in range(len(q_path) - 1):
        # both ends already checked; the edge test covers the motion in between
        if free[k] and free[k + 1]:
            edge_free[k] = bool(checker.CheckEdgeCollisionFree(q_path[k], q_path[k + 1]))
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
    """Distance (n,) from each point (n, 3) to the nearest point of a polyline (m, 3)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    polyline = np.asarray(polyline, dtype=float).reshape(-1, 3)
    if len(polyline) == 1:
        return np.linalg.norm(points - polyline[0], axis=1)
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    best = np.full(len(points), np.inf)
    for start in range(0, len(points), 256):  # chunks keep the (chunk, segments, 3) array small
        p = points[start:start + 256, None, :]
        u = np.clip(np.sum((p - a) * ab, axis=2) / length2, 0.0, 1.0)
        nearest = a + u[..., None] * ab
        best[start:start + 256] = np.min(np.linalg.norm(p - nearest, axis=2), axis=1)
    return best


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


@dataclass
class GoalRepair:
    """A tool orientation at the goal whose arm configuration is free.

    Attributes:
        R_WE_goal: 3x3 orientation of the tool at the goal.
        q_goal: (nq,) the arm configuration reaching the goal with it.
        tilt: angle (rad) between it and the orientation first tried.
        clearance: arm-environment signed distance at ``q_goal``, m.
        candidates_tried: how many orientations were examined.
    """

    R_WE_goal: np.ndarray
    q_goal: np.ndarray
    tilt: float
    clearance: float
    candidates_tried: int


def _tilts(R_WE: np.ndarray, angles, directions: int):
    """Orientations tilted from ``R_WE`` about horizontal world axes, smallest tilt first."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix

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
        tool_frame: the tool frame T **of the checker's plant**.
        q_goal: (nq,) the colliding goal configuration (initial guess).
        goal: (3,) tool goal position in W.
        R_WE: 3x3 orientation that was held.
    """
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from fml_drake.systems.execution import min_clearance

    plant = checker.plant()
    goal = np.asarray(goal, dtype=float)
    best, tried = None, 0
    for tilt, R_candidate in _tilts(np.asarray(R_WE), angles, directions):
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
            best = GoalRepair(R_WE_goal=R_candidate.matrix(), q_goal=q, tilt=tilt, clearance=clearance,
                              candidates_tried=tried)
        if best is not None and tilt > best.tilt:
            break  # prefer the smallest tilt that works
    if best is not None:
        best.candidates_tried = tried
    return best
