"""Inverse kinematics for a tool position: where the arm can be put, and whether a goal is in reach.

Two questions, both asked before anything slow runs:

- :func:`tool_position_configurations`: collision-free joint configurations putting the tool
  tip E at a point (the arm placed at a start, or at a taught move's first via-point).
- :func:`check_reach`: can the tool reach the goal at all, with the orientation it holds or one
  tilted from it? A goal 1 m beyond a 0.5 m arm fails here in milliseconds with a message
  saying so, instead of a planner and differential IK trying for a minute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

__all__ = [
    "GoalOutOfReach",
    "Reach",
    "REACH_TILTS",
    "arm_reach",
    "check_reach",
    "solve_tool_pose",
    "solve_tool_position_ik",
    "tool_position_configurations",
]

# rad: orientations tried at the goal, as angles from the orientation the tool holds
REACH_TILTS = (0.0, 0.15, 0.3, 0.45, 0.6, 0.8, 1.0)
# rad: the orientation tolerances tried when placing the arm at a point (tool pointing down first)
PLACEMENT_TOLERANCES = (0.0, 0.15, 0.3, 0.45, 0.6)


class GoalOutOfReach(ValueError):
    """No joint configuration puts the tool at the goal; the message says how far it is."""


@dataclass(frozen=True)
class Reach:
    """How the arm reaches a goal.

    Attributes:
        q_goal: (nq,) a joint configuration putting the tool at the goal (collisions not checked).
        tilt: rad between its tool orientation and the one held (0: the held one reaches).
        R_WE_goal: that orientation when the held one does not reach the goal, else None.
        distance: m from the shoulder to the goal.
    """

    q_goal: np.ndarray
    tilt: float
    R_WE_goal: RotationMatrix | None
    distance: float


def arm_reach(controller) -> tuple[np.ndarray, float]:
    """``(p_WS, radius)``: the shoulder-lift joint's origin in W and an upper bound (m) on the tool's
    distance from it (the sum of the joint-origin offsets from there to the tool tip)."""
    plant = controller.plant
    context = plant.CreateDefaultContext()
    joints = [plant.get_joint(index) for index in plant.GetJointIndices(controller.robot)
              if plant.get_joint(index).num_positions() == 1]
    points = [joint.frame_on_child().CalcPoseInWorld(context).translation() for joint in joints[1:]]
    points.append(controller.tool_frame.CalcPoseInWorld(context).translation())
    return points[0], float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def solve_tool_pose(plant, tool_frame, p_W, R_WE, tolerance, q_nominal, guess, position_tolerance=1e-4, *,
                    plant_context=None, min_distance=None):
    """Joint positions putting ``tool_frame`` at ``p_W`` (within ``position_tolerance``, m) turned
    within ``tolerance`` (rad) of ``R_WE``, nearest ``q_nominal`` (a quadratic cost), solved from
    ``guess`` within the joint limits; None when the solver fails.

    With ``min_distance`` (m), every pair of geometries keeps at least that far apart
    (``AddMinimumDistanceLowerBoundConstraint``; needs ``plant_context``, a context of the plant in
    a diagram with its SceneGraph)."""
    if plant_context is None:
        ik = InverseKinematics(plant, with_joint_limits=True)
    else:
        ik = InverseKinematics(plant, plant_context, with_joint_limits=True)
    ik.AddPositionConstraint(tool_frame, np.zeros(3), plant.world_frame(), p_W - position_tolerance,
                             p_W + position_tolerance)
    ik.AddOrientationConstraint(plant.world_frame(), R_WE, tool_frame, RotationMatrix(), tolerance)
    if min_distance is not None:
        ik.AddMinimumDistanceLowerBoundConstraint(min_distance)
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(len(q_nominal)), q_nominal, ik.q())
    result = Solve(program, guess)
    return np.asarray(result.GetSolution(ik.q())) if result.is_success() else None


def check_reach(controller, q_start, goal, *, R_WE=None, tilts=REACH_TILTS, guesses: int = 4, seed: int = 0) -> Reach:
    """Whether the tool can reach ``goal`` holding its orientation at ``q_start`` (or ``R_WE``), or a tilted one.

    The arm's workspace bound is checked first (instant); then inverse kinematics (joint limits,
    no collision constraint: collisions are the whole-arm check's job) tries the held
    orientation and orientations within growing ``tilts`` of it, from ``q_start``, home and a
    few seeded guesses.

    Args:
        controller: the arm-only :class:`~fml_drake.systems.scenario.scene.Scene` (see ``make_controller_plant``).
        q_start: (nq,) the configuration the motion starts from (its tool orientation is held).
        goal: (3,) tool goal in W, m.
        R_WE: the orientation wanted at the goal (RotationMatrix; default the one held at ``q_start``).

    Raises:
        GoalOutOfReach: no configuration reaches the goal within the largest tilt.
    """
    plant, tool_frame = controller.plant, controller.tool_frame
    goal = np.asarray(goal, dtype=float)
    q_start = np.asarray(q_start, dtype=float)
    shoulder, radius = arm_reach(controller)
    distance = float(np.linalg.norm(goal - shoulder))
    where = (f"the goal {np.round(goal, 4).tolist()} m is out of the arm's reach: it is {distance:.2f} m from the "
             f"shoulder, and the arm reaches at most {radius:.2f} m")
    if distance > radius:
        raise GoalOutOfReach(where)
    R_held = controller.X_WE(q_start).rotation() if R_WE is None else RotationMatrix(R_WE)
    rng = np.random.default_rng(seed)
    starts = [q_start, controller.q_home] + [q_start + rng.uniform(-np.pi, np.pi, len(q_start)) for _ in range(guesses)]
    for tilt in tilts:
        for guess in starts:
            q = solve_tool_pose(plant, tool_frame, goal, R_held, tilt, q_start, guess)
            if q is not None:
                R_goal = controller.X_WE(q).rotation()
                held = tilt == 0 or (R_held.inverse() @ R_goal).ToAngleAxis().angle() <= 1e-3
                return Reach(q_goal=q, tilt=0.0 if held else float(tilt), R_WE_goal=None if held else R_goal,
                             distance=distance)
    raise GoalOutOfReach(f"{where} with the tool's orientation within {max(tilts):.2f} rad of the one it holds "
                         "(no joint configuration found)")


def tool_position_configurations(diagram, scene, p_W, *, R_WE=None, q_guess=None, tolerances=PLACEMENT_TOLERANCES,
                                 min_distance: float = 0.01, attempts: int = 16, seed: int = 0):
    """Collision-free joint configurations putting the tool tip at ``p_W``, best first (a generator).

    Yields ``(q (nq,), tolerance)``: configurations whose tool orientation is within
    ``tolerance`` (rad) of ``R_WE`` (default: the home pose's, tool pointing down), all those
    found at the smallest tolerance first, each distinct from the ones before (another arm
    branch; joint angles compared modulo 2 pi), each kept near ``q_guess`` (default home).
    Each candidate is first solved without collision constraints (fast); if it comes closer
    than ``min_distance`` to the scene or to the arm itself it is solved again from there
    with a minimum-distance constraint. Deterministic: extra initial guesses come from a
    seeded RNG.

    Args:
        diagram, scene: a diagram holding ``scene.plant`` and its SceneGraph (e.g. a collision
            checker's model and scene), for the distance queries.
    """
    plant = scene.plant
    root_context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    scene_graph_context = scene.scene_graph.GetMyContextFromRoot(root_context)
    if R_WE is None:
        R_WE = scene.tool_frame.CalcPoseInWorld(plant.CreateDefaultContext()).rotation()
    q_nominal = scene.q_home if q_guess is None else np.asarray(q_guess, dtype=float)
    p_W = np.asarray(p_W, dtype=float)
    rng = np.random.default_rng(seed)
    guesses = [q_nominal, scene.q_home] + [q_nominal + rng.uniform(-np.pi, np.pi, len(q_nominal)) for _ in range(attempts)]

    def solve(tolerance, guess, avoid_collisions):
        return solve_tool_pose(plant, scene.tool_frame, p_W, R_WE, tolerance, q_nominal, guess, 1e-5,
                               plant_context=plant_context, min_distance=min_distance if avoid_collisions else None)

    def clear(q, margin):
        plant.SetPositions(plant_context, scene.robot, q)
        query = scene.scene_graph.get_query_output_port().Eval(scene_graph_context)
        return all(pair.distance >= margin for pair in query.ComputeSignedDistancePairwiseClosestPoints(margin))

    found = []
    for tolerance in tolerances:
        for guess in guesses:
            q = solve(tolerance, guess, avoid_collisions=False)
            if q is None:
                continue
            if not clear(q, min_distance):
                q = solve(tolerance, q, avoid_collisions=True)
                # the constraint holds to the solver's tolerance: accept 1 mm less
                if q is None or not clear(q, min_distance - 1e-3):
                    continue
            if all(_branch_distance(q, other) > 0.3 for other in found):
                found.append(q)
                yield q, float(tolerance)


def _branch_distance(q, other) -> float:
    """Largest joint difference (rad), angles compared modulo 2 pi."""
    return float(np.max(np.abs(np.angle(np.exp(1j * (np.asarray(q) - np.asarray(other)))))))


def solve_tool_position_ik(diagram, scene, p_W, **options):
    """The first of :func:`tool_position_configurations`: ``(q (nq,), tolerance)``.

    Raises:
        ValueError: no configuration within the largest tolerance (``p_W`` out of reach).
    """
    for solution in tool_position_configurations(diagram, scene, p_W, **options):
        return solution
    tolerances = options.get("tolerances", PLACEMENT_TOLERANCES)
    raise ValueError(f"no collision-free configuration puts the tool at {np.asarray(p_W).tolist()} m "
                     f"(orientation within {max(tolerances):.2f} rad of the home pose's)")
