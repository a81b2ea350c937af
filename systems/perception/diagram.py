"""A scene seen by cameras: plant, RGB-D sensors and the perceived occupancy in one Diagram.

:func:`make_perception_diagram` is what the tests and ``benchmarks/bench_perception.py`` look
through, and a model of what the station will wire in: the scene's plant (continuous, without gravity
and without a controller: the arm stays where a context puts it, so a simulation only steps
from one camera frame to the next), one RgbdSensor per camera config, one
``DepthImageToPointCloud`` per sensor and a
:class:`~fml_drake.systems.perception.occupancy.PerceivedOccupancy` ignoring the arm and the
``known`` models.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from fml_drake.grid import Grid
from fml_drake.obstacles import occupancy
from fml_drake.systems.perception.cameras import add_cameras
from fml_drake.systems.perception.occupancy import (
    OccupancyParams,
    PerceivedOccupancy,
    add_perceived_occupancy,
    cloud_points,
    scene_labels,
)
from fml_drake.systems.scenario.scene import Scene, add_scene, obstacle_shapes, workspace_grid

__all__ = ["PerceptionDiagram", "make_perception_diagram"]


@dataclass
class PerceptionDiagram:
    """A built perception diagram and handles on its parts.

    Attributes:
        diagram: the Diagram (no exported ports; reach the parts through the handles).
        scene: handles on its plant.
        grid: the learner's grid the occupancy is on.
        rigs: the cameras (:class:`~fml_drake.systems.perception.cameras.CameraRig`), in config order.
        occupancy: the :class:`~fml_drake.systems.perception.occupancy.PerceivedOccupancy` system.
        converters: camera name -> its ``DepthImageToPointCloud``.
        ignore_labels: the labels the occupancy drops (the arm's and the known models').
        known: the known models' names (besides the arm).
    """

    diagram: object
    scene: Scene
    grid: Grid
    rigs: list
    occupancy: PerceivedOccupancy
    converters: dict
    ignore_labels: frozenset
    known: tuple

    def rig(self, name: str):
        for rig in self.rigs:
            if rig.name == name:
                return rig
        raise KeyError(f"no camera named {name!r}: {[rig.name for rig in self.rigs]}")

    def set_arm(self, context, q) -> None:
        """Put the arm at joint positions ``q`` (nq,) in the root ``context``."""
        plant_context = self.scene.plant.GetMyMutableContextFromRoot(context)
        self.scene.plant.SetPositions(plant_context, self.scene.robot, np.asarray(q, dtype=float))

    def images(self, context, name: str):
        """``(depth, label)``: camera ``name``'s ImageDepth32F and ImageLabel16I in the root ``context``
        (rendered on evaluation, once per change of the scene)."""
        sensor = self.rig(name).sensor
        sensor_context = sensor.GetMyContextFromRoot(context)
        return (sensor.depth_image_32F_output_port().Eval(sensor_context),
                sensor.label_image_output_port().Eval(sensor_context))

    def points(self, context, name: str) -> np.ndarray:
        """Camera ``name``'s (H·W, 3) points in W, pixel order (its DepthImageToPointCloud's output)."""
        converter = self.converters[name]
        return cloud_points(converter.point_cloud_output_port().Eval(converter.GetMyContextFromRoot(context)))

    def views(self, context, names=None) -> list:
        """``[(points, label image)]`` of the cameras ``names`` (default all), for
        :func:`~fml_drake.systems.perception.occupancy.occupancy_from_views`."""
        names = [rig.name for rig in self.rigs] if names is None else list(names)
        return [(self.points(context, name), self.images(context, name)[1]) for name in names]

    def true_occupancy(self, models) -> np.ndarray:
        """bool ``grid.shape``: the cells of the models ``models`` (names) as the planner's map has them
        (:func:`fml_drake.obstacles.occupancy` of their proximity shapes)."""
        models = list(models)
        if not models:
            return np.zeros(self.grid.shape, dtype=bool)
        return occupancy(self.grid, obstacle_shapes(self.diagram, self.scene, models=models))


def make_perception_diagram(directives, *, robot, configs, known=(), grid: Grid | None = None,
                            params: OccupancyParams | None = None, period: float | None = None) -> PerceptionDiagram:
    """Build a :class:`PerceptionDiagram`: the models of ``directives`` seen by ``configs``.

    Args:
        directives: Drake ModelDirectives (e.g. ``scene_directives(scenario)``: every ``late_*``
            model present, so the cameras see it).
        robot: the arm's :class:`~fml_drake.systems.scenario.schema.Robot` description (its points
            are always dropped).
        configs: the cameras' :class:`~pydrake.systems.sensors.CameraConfig` s.
        known: names of the models whose points are dropped too (the table, the obstacles
            already in the learner's map).
        grid: the learner's grid (default :func:`~fml_drake.systems.scenario.scene.workspace_grid`).
        params, period: as :func:`~fml_drake.systems.perception.occupancy.add_perceived_occupancy`.
    """
    grid = workspace_grid() if grid is None else grid
    builder = DiagramBuilder()
    scene = add_scene(builder, directives, robot=robot, time_step=0.0)
    scene.plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])  # the arm does not fall
    rigs = add_cameras(builder, scene.plant, scene.scene_graph, configs)
    known = tuple(known)
    ignore = scene_labels(scene.plant, scene.scene_graph, [scene.robot, *known])
    system, converters = add_perceived_occupancy(builder, rigs, grid=grid, ignore_labels=ignore, params=params,
                                                 period=period)
    diagram = builder.Build()
    diagram.set_name("perception")
    return PerceptionDiagram(diagram=diagram, scene=scene, grid=grid, rigs=rigs, occupancy=system,
                             converters=converters, ignore_labels=ignore, known=known)
