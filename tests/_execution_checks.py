"""What a station run reports about its execution, recomputed here from what it logged.

A run reports tracking and goal errors and clearances (``MotionRun.execution``); a test that
asserts those numbers checks the report, not the motion. These helpers recompute them from the
logged joint states alone: tool positions by forward kinematics on the arm-only controller
plant (not the scene plant the run measured on), clearances by a collision checker of the full
scene made here (every late model present from the start).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CLEARANCE_EVERY = 20  # logged steps between the clearances a run reports (every 20 ms of 1 ms steps)
INFLUENCE_DISTANCE = 0.3  # m: the distance up to which a run's clearance query looks


@dataclass
class Recomputed:
    tool_W: np.ndarray  # (K, 3) executed tool positions
    tracking_error_max: float  # m, |executed tool - commanded tool| over every logged step
    tracking_error_mean: float
    final_error: float  # m, at the last logged step
    goal_error: float  # m, |executed tool at the end - goal|


def tool_positions(workcell, q) -> np.ndarray:
    """(K, 3) tool positions in W at the joint rows ``q`` (K, nq), on the controller's plant."""
    controller = workcell.controller
    plant = controller.plant
    context = plant.CreateDefaultContext()
    out = np.empty((len(q), 3))
    for i, row in enumerate(np.asarray(q, dtype=float)):
        plant.SetPositions(context, controller.robot, row)
        out[i] = controller.tool_frame.CalcPoseInWorld(context).translation()
    return out


def recompute_execution(workcell, execution, goal) -> Recomputed:
    """The tracking and goal errors of ``execution`` from its logged executed and commanded joints."""
    tool = tool_positions(workcell, execution.q)
    error = np.linalg.norm(tool - tool_positions(workcell, execution.q_desired), axis=1)
    return Recomputed(tool_W=tool, tracking_error_max=float(error.max()), tracking_error_mean=float(error.mean()),
                      final_error=float(error[-1]),
                      goal_error=float(np.linalg.norm(tool[-1] - np.asarray(goal, dtype=float))))


def full_scene_checker(scenario):
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives

    checker, _ = make_collision_checker(scene_directives(scenario))
    return checker


def environment_clearances(checker, q) -> np.ndarray:
    """(K,) smallest signed distance (m) between the arm and the environment at each row of ``q``
    (``INFLUENCE_DISTANCE`` where nothing is that close); the arm's own pairs left out."""
    from pydrake.planning import RobotCollisionType

    out = np.full(len(q), INFLUENCE_DISTANCE)
    for i, row in enumerate(np.asarray(q, dtype=float)):
        clearance = checker.CalcRobotClearance(row, INFLUENCE_DISTANCE)
        distances = np.asarray(clearance.distances())
        environment = np.array([t == RobotCollisionType.kEnvironmentCollision for t in clearance.collision_types()],
                               dtype=bool)
        if environment.any():
            out[i] = min(out[i], float(distances[environment].min()))
    return out


def sampled_clearances(scenario, execution) -> tuple[np.ndarray, np.ndarray]:
    """(times, clearances) at every ``CLEARANCE_EVERY``-th logged step, against the full scene."""
    index = np.arange(0, len(execution.times), CLEARANCE_EVERY)
    return execution.times[index], environment_clearances(full_scene_checker(scenario), execution.q[index])


def distance_to_cells(grid, cells, points) -> float:
    """Smallest distance (m) from ``points`` (n, 3) to the boxes of the ``cells`` (bool mask); 0 inside."""
    lower = grid.lower + np.argwhere(cells) * grid.resolution
    upper = lower + grid.resolution
    points = np.asarray(points, dtype=float)[:, None, :]
    gap = np.maximum(np.maximum(lower[None] - points, points - upper[None]), 0.0)
    return float(np.sqrt(np.min(np.sum(gap * gap, axis=2))))
