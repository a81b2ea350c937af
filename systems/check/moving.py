"""Scoring a run against moving bodies at their true pose: the arm's collision geometry at each step.

Drake's ``SceneGraphCollisionChecker`` moves only the robot: a body that is not the robot stays
where its model puts it. A moving obstacle is therefore scored in a plant of its own
(:class:`MovingBodiesTruth`): the scene's directives with the moving models' welds left out (free
bodies), so each logged step sets the arm's joints and every moving body's logged pose, and
SceneGraph's signed distances between the arm's collision geometries and the moving bodies'
answer. Only arm–moving-body pairs are asked; the rest of the scene is scored by the workcell's
checker as before. A step collides when a pair's signed distance is below zero.

Units: m, s, W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirectives
from pydrake.systems.framework import DiagramBuilder

from fml_drake.systems.scenario.scene import add_scene, scene_directives

__all__ = ["MovingBodiesTruth", "MovingScore"]


@dataclass(frozen=True)
class MovingScore:
    """The arm against the moving bodies over a run's logged steps.

    Attributes:
        colliding: bool (K,), the step's arm touches or enters a moving body.
        clearance: (K,) m, the smallest arm–moving-body signed distance (``inf`` where no body
            is present, or it is farther than the query's reach).
        arm_moving: bool (K,), the arm is commanded to move at that step.
    """

    colliding: np.ndarray
    clearance: np.ndarray
    arm_moving: np.ndarray

    @property
    def while_moving(self) -> int:
        """Colliding steps while the arm moves."""
        return int(np.count_nonzero(self.colliding & self.arm_moving))

    @property
    def while_stopped(self) -> int:
        """Colliding steps with the arm at rest: a body moving into an arm that has stopped."""
        return int(np.count_nonzero(self.colliding & ~self.arm_moving))


class MovingBodiesTruth:
    """A query plant of the scene in which the moving obstacles are free bodies.

    Args:
        scenario: the typed scenario.
        models: names of the moving models (``task.moving_obstacles``).
        reach: m, how far a signed distance is reported (farther reads as ``inf``).
    """

    def __init__(self, scenario, models, *, reach: float = 0.5):
        models = tuple(models)
        directives = ModelDirectives(directives=[
            d for d in scene_directives(scenario).directives
            if d.add_weld is None or d.add_weld.child.split("::")[0] not in models])
        builder = DiagramBuilder()
        self.scene = add_scene(builder, directives, robot=scenario.robot, time_step=0.0)
        self.diagram = builder.Build()
        self.models = models
        self.reach = float(reach)
        plant, scene_graph = self.scene.plant, self.scene.scene_graph
        self._context = self.diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self._bodies = {}
        moving_ids = set()
        for name in models:
            instance = plant.GetModelInstanceByName(name)
            (index,) = plant.GetFloatingBaseBodies() & set(plant.GetBodyIndices(instance))
            body = plant.get_body(index)
            self._bodies[name] = body
            moving_ids.update(plant.GetCollisionGeometriesForBody(body))
        arm_ids = set()
        for index in plant.GetBodyIndices(self.scene.robot):
            arm_ids.update(plant.GetCollisionGeometriesForBody(plant.get_body(index)))
        self._arm_ids, self._moving_ids = arm_ids, moving_ids

    def distances(self, q, poses: dict) -> float:
        """m: the smallest signed distance between the arm at joints ``q`` and the moving bodies
        at ``poses`` (name -> ``RigidTransform``, or None for a body not present)."""
        plant = self.scene.plant
        present = {name: X for name, X in poses.items() if X is not None}
        if not present:
            return np.inf
        plant.SetPositions(self._plant_context, self.scene.robot, np.asarray(q, dtype=float))
        for name, X in present.items():
            plant.SetFreeBodyPose(self._plant_context, self._bodies[name], X)
        query = self.scene.scene_graph.get_query_output_port().Eval(self._sg_context)
        best = np.inf
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.reach):
            a, b = pair.id_A, pair.id_B
            if (a in self._arm_ids and b in self._moving_ids) or (b in self._arm_ids and a in self._moving_ids):
                best = min(best, float(pair.distance))
        return best

    def score(self, times, q, states: dict, arm_velocities, *, present_from: dict, rest_speed: float = 1e-3) -> MovingScore:
        """Score every logged step.

        Args:
            times: (K,) s. q: (K, nq) the arm's joints.
            states: name -> (K, 13) the moving body's logged plant state (quaternion w, x, y, z,
                position, then velocities).
            arm_velocities: (K, nq) rad/s, the commanded joint velocities: the arm moves where
                one exceeds ``rest_speed`` (a body pushing the held arm does not count as the arm
                moving).
            present_from: name -> s, when each body appears (before, it is parked away).
        """
        times = np.asarray(times, dtype=float)
        clearance = np.full(len(times), np.inf)
        for k, t in enumerate(times):
            poses = {}
            for name, state in states.items():
                if t + 1e-9 < present_from[name]:
                    poses[name] = None
                    continue
                quaternion = np.asarray(state[k, :4], dtype=float)
                poses[name] = RigidTransform(Quaternion(quaternion / np.linalg.norm(quaternion)), state[k, 4:7])
            clearance[k] = self.distances(q[k], poses)
        moving = np.abs(np.asarray(arm_velocities, dtype=float)).max(axis=1) > rest_speed
        return MovingScore(colliding=clearance < 0.0, clearance=clearance, arm_moving=moving)
