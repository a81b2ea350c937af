"""Plants from model directives: the building blocks the station and the teaching rig share.

Frames: the world W is the planner's grid frame (see :mod:`fml_drake.models`); the arm's base
B and tool E (as in Drake's ``X_AE_desired``) are the frames its description names
(:class:`~fml_drake.systems.scenario.schema.Robot`).
Every function here takes Drake ``ModelDirectives`` (a scenario's directives, with or without
its ``late_*`` models, see :func:`scene_directives`), never a scenario name.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box as DrakeBox
from pydrake.geometry import Capsule as DrakeCapsule
from pydrake.geometry import Convex as DrakeConvex
from pydrake.geometry import Cylinder as DrakeCylinder
from pydrake.geometry import Mesh as DrakeMesh
from pydrake.geometry import Role
from pydrake.geometry import Sphere as DrakeSphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.framework import DiagramBuilder

from fml_drake import obstacles as shapes
from fml_drake._deprecation import warn_deprecated
from fml_drake.orientation import consistent_signs
from fml_drake.grid import Grid
from fml_drake.models import register_package
from fml_drake.systems.scenario.schema import DEFAULT_ROBOT, LATE_PREFIX, Robot, Scenario, late_model_names, load_robot, load_scenario

# the tool frame E added at a robot's tool_offset from its tool_frame
OFFSET_TOOL_FRAME = "fml_tool"

# The paper's workspace: a 1.5 m cube at 1 cm (150^3 cells), corner at the world origin.
WORKSPACE_LOWER = (0.0, 0.0, 0.0)
WORKSPACE_UPPER = (1.5, 1.5, 1.5)

__all__ = [
    "OFFSET_TOOL_FRAME",
    "Scene",
    "add_scene",
    "build_scene",
    "make_collision_checker",
    "make_controller_plant",
    "make_parser",
    "obstacle_shapes",
    "quaternions_of",
    "scene_directives",
    "tool_frame_name",
    "with_robot_file",
    "workspace_grid",
]


def workspace_grid(resolution: float = 0.01) -> Grid:
    """The paper's 1.5 m workspace cube in the world (= grid) frame; 150^3 cells at 1 cm."""
    return Grid(WORKSPACE_LOWER, WORKSPACE_UPPER, resolution)


def _mentions(directive, names) -> bool:
    """Whether a directive adds, welds or frames one of the model instances ``names``."""
    if directive.add_model is not None:
        return directive.add_model.name in names
    if directive.add_weld is not None:
        return directive.add_weld.child.split("::")[0] in names
    if directive.add_frame is not None:
        return directive.add_frame.name.split("::")[0] in names
    return False


def scene_directives(scenario, late_present=None) -> ModelDirectives:
    """The scenario's directives with only the ``late_*`` models in ``late_present``.

    Args:
        scenario: a :class:`~fml_drake.systems.scenario.schema.Scenario`.
        late_present: names of the late models to keep; None keeps them all, ``()`` none
            (the scene as taught).
    """
    absent = set(late_model_names(scenario)) - set(late_model_names(scenario) if late_present is None else late_present)
    return ModelDirectives(directives=[d for d in scenario.directives if not _mentions(d, absent)])


@contextlib.contextmanager
def _package_map_construction():
    """Let Drake build a default PackageMap even when DRAKE_ALLOW_NETWORK forbids downloads.

    A default PackageMap declares the remote package ``drake_models`` and, if networking is
    disabled by ``DRAKE_ALLOW_NETWORK``, refuses to be constructed at all. We construct it with
    the variable unset and then remove ``drake_models`` (see :func:`_offline`), so nothing can
    be downloaded either way.
    """
    saved = os.environ.pop("DRAKE_ALLOW_NETWORK", None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ["DRAKE_ALLOW_NETWORK"] = saved


def _offline(package_map) -> None:
    """Register our package and drop the remote ``drake_models`` so no file is ever fetched."""
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    register_package(package_map)


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser for ``plant`` that knows ``package://fml_drake_models`` and cannot download."""
    with _package_map_construction():
        parser = Parser(plant)
    _offline(parser.package_map())
    return parser


def _arm(robot: Robot | None) -> Robot:
    return load_robot(DEFAULT_ROBOT) if robot is None else robot


def _process(directives: ModelDirectives, parser: Parser, robot: Robot):
    """Add the directives' models; check the arm is there and add its tool frame when offset."""
    infos = ProcessModelDirectives(directives, parser)
    plant = parser.plant()
    if not plant.HasModelInstanceNamed(robot.name):
        raise ValueError(f"the scenario has no model instance named {robot.name!r} (its robot block's name)")
    _add_tool_frame(plant, plant.GetModelInstanceByName(robot.name), robot)
    return infos


def _add_tool_frame(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """Check the arm has its base and tool frames; add the offset tool frame E when it has one."""
    for frame in (robot.base_frame, robot.tool_frame):
        if not plant.HasFrameNamed(frame, instance):
            raise ValueError(f"the arm {robot.name!r} ({robot.model}) has no frame {frame!r}")
    if robot.has_tool_offset:
        plant.AddFrame(FixedOffsetFrame(OFFSET_TOOL_FRAME, plant.GetFrameByName(robot.tool_frame, instance),
                                        RigidTransform(robot.tool_offset_m)))


def tool_frame_name(robot: Robot) -> str:
    """The name of the frame E the planner moves: the robot's tool frame, or the one added at its offset."""
    return OFFSET_TOOL_FRAME if robot.has_tool_offset else robot.tool_frame


def with_robot_file(directives: ModelDirectives, file: str, robot: Robot | None = None) -> ModelDirectives:
    """A copy of ``directives`` whose arm is added from model ``file`` (a ``package://`` URL or a
    path); the other directives are shared."""
    robot = _arm(robot)
    name = robot.name
    robot_model_file(directives, robot)  # says so when there is no arm
    replaced = []
    for directive in directives.directives:
        if directive.add_model is not None and directive.add_model.name == name:
            directive = copy.deepcopy(directive)
            directive.add_model.file = file
        replaced.append(directive)
    return ModelDirectives(directives=replaced)


def robot_model_file(directives: ModelDirectives, robot: Robot | None = None) -> str:
    """The model file (URL) the directives add the arm from."""
    name = _arm(robot).name
    for directive in directives.directives:
        if directive.add_model is not None and directive.add_model.name == name:
            return directive.add_model.file
    raise ValueError(f"the scenario has no model instance named {name!r} (its robot block's name)")


@dataclass
class Scene:
    """Handles on a finalized plant built from model directives.

    Attributes:
        plant, scene_graph: the MultibodyPlant and its SceneGraph (None for a bare plant).
        robot: model instance of the arm.
        base_frame, tool_frame: the arm's base (B) and tool (E) frames.
        X_WB: pose of the base in the world (= grid) frame.
        q_home: the directives' default joint positions, shape (nq,).
        obstacle_models: names of the non-robot model instances.
        description: the arm's :class:`~fml_drake.systems.scenario.schema.Robot` description (its
            model file as the directives added it).
    """

    plant: MultibodyPlant
    scene_graph: object
    robot: object
    base_frame: object
    tool_frame: object
    X_WB: RigidTransform
    q_home: np.ndarray
    obstacle_models: list = field(default_factory=list)
    description: Robot | None = None

    @property
    def robot_file(self) -> str:
        """The model file (URL) the arm was added from."""
        return self.description.model

    def X_WE(self, q) -> RigidTransform:
        """Tool pose in W at joint positions ``q`` (nq,) (forward kinematics on a scratch context)."""
        context = self.plant.CreateDefaultContext()
        self.plant.SetPositions(context, self.robot, np.asarray(q, dtype=float))
        return self.tool_frame.CalcPoseInWorld(context)

    def tool_poses(self, qs) -> list:
        """The tool poses X_WE (RigidTransform each) at each row of ``qs`` (K, nq)."""
        context = self.plant.CreateDefaultContext()
        poses = []
        for q in qs:
            self.plant.SetPositions(context, self.robot, q)
            poses.append(self.tool_frame.CalcPoseInWorld(context))
        return poses

    def tool_positions(self, qs) -> np.ndarray:
        """(K, 3) tool positions in W at each row of ``qs`` (K, nq)."""
        return np.array([X.translation() for X in self.tool_poses(qs)]).reshape(-1, 3)

    def tool_orientations(self, qs) -> np.ndarray:
        """(K, 4) tool orientations R_WE at each row of ``qs`` (K, nq), unit quaternions (w, x, y, z)
        consistent in sign."""
        return quaternions_of([X.rotation() for X in self.tool_poses(qs)])


def quaternions_of(rotations) -> np.ndarray:
    """(K, 4) unit quaternions (w, x, y, z), consistent in sign, of K RotationMatrix objects."""
    return consistent_signs(np.array([R.ToQuaternion().wxyz() for R in rotations]).reshape(-1, 4))


def _scene_handles(plant, scene_graph, infos, description: Robot) -> Scene:
    robot = plant.GetModelInstanceByName(description.name)
    context = plant.CreateDefaultContext()
    base_frame = plant.GetFrameByName(description.base_frame, robot)
    return Scene(
        plant=plant,
        scene_graph=scene_graph,
        robot=robot,
        base_frame=base_frame,
        tool_frame=plant.GetFrameByName(tool_frame_name(description), robot),
        X_WB=base_frame.CalcPoseInWorld(context),
        q_home=plant.GetPositions(context, robot).copy(),
        obstacle_models=[info.model_name for info in infos if info.model_name != description.name],
        description=description,
    )


def add_scene(builder: DiagramBuilder, directives: ModelDirectives, *, robot: Robot | None = None,
              time_step: float = 0.001, before_finalize=None, include_late: bool | None = None) -> Scene:
    """Add plant + SceneGraph for ``directives`` to ``builder`` and finalize the plant.

    Args:
        builder: the DiagramBuilder to add to.
        directives: the models to add (see :func:`scene_directives`). Deprecated since 0.2.0: a
            scenario (name, file or ``Scenario``) in its place, as in 0.1.0 (it warns).
        robot: the arm's description (the scenario's ``robot``; None: the shipped default arm).
        time_step: plant time step in seconds (0 for a continuous plant).
        before_finalize: optional callable ``f(plant, robot)`` run before ``Finalize()``
            (e.g. to set joint damping).
        include_late: deprecated, with a scenario only: False leaves its ``late_*`` models out.
    """
    directives, robot = _directives(directives, "add_scene", include_late, robot)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    infos = _process(directives, make_parser(plant), robot)
    if before_finalize is not None:
        before_finalize(plant, plant.GetModelInstanceByName(robot.name))
    plant.Finalize()
    return _scene_handles(plant, scene_graph, infos, _as_added(robot, directives))


def build_scene(directives: ModelDirectives, *, robot: Robot | None = None, include_late: bool | None = None):
    """A standalone diagram (continuous plant + SceneGraph) for queries; returns ``(diagram, scene)``.

    ``directives`` and ``robot`` as in :func:`add_scene` (a scenario is deprecated, and warns)."""
    directives, robot = _directives(directives, "build_scene", include_late, robot)
    builder = DiagramBuilder()
    scene = add_scene(builder, directives, robot=robot, time_step=0.0)
    return builder.Build(), scene


def make_controller_plant(scene: Scene, q_default=None):
    """A plant holding only the arm, welded where ``scene`` has it (for IK and control).

    Args:
        scene: the full scene the arm stands in. Deprecated since 0.2.0: a scenario (name, file
            or ``Scenario``) in its place, as in 0.1.0 (it warns).
        q_default: the plant's default joint positions (nq,); default ``scene.q_home``.

    Returns:
        ``(plant, controller_scene)``; ``controller_scene.obstacle_models`` is empty.
    """
    if not isinstance(scene, Scene):
        directives, robot = _directives(scene, "make_controller_plant", None, None, stacklevel=4)
        scene = build_scene(directives, robot=robot)[1]
    description = scene.description
    plant = MultibodyPlant(0.0)
    (instance,) = make_parser(plant).AddModels(url=description.model)
    plant.RenameModelInstance(instance, description.name)
    _add_tool_frame(plant, instance, description)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(description.base_frame, instance), scene.X_WB)
    plant.Finalize()
    plant.SetDefaultPositions(instance, scene.q_home if q_default is None else np.asarray(q_default, dtype=float))
    return plant, _scene_handles(plant, None, [], description)


def _directives(value, caller: str, include_late: bool | None, robot: Robot | None, *, stacklevel: int = 4):
    """``(directives, robot)``: ``value`` if it is ModelDirectives; a scenario (0.1.0's form) warns and
    gives its directives and its arm."""
    if isinstance(value, ModelDirectives):
        if include_late is not None:
            raise TypeError(f"{caller}: include_late goes with a scenario only; pass scene_directives(scenario, ...)")
        return value, _arm(robot)
    if isinstance(value, (str, os.PathLike, Scenario)):
        new = "scene_directives(load_scenario(name), late_present=())" if include_late is False else \
            "scene_directives(load_scenario(name))"
        warn_deprecated(f"{caller}() with a scenario name", f"{caller}() with {new}", since="0.2.0",
                        removed_in="0.4.0", stacklevel=stacklevel)
        scenario = load_scenario(value)
        return scene_directives(scenario, None if include_late in (None, True) else ()), scenario.robot
    raise TypeError(f"{caller}: expected ModelDirectives (see scene_directives), got {type(value).__name__}")


def _as_added(robot: Robot, directives: ModelDirectives) -> Robot:
    """The description with the model file the directives actually add the arm from."""
    file = robot_model_file(directives, robot)
    return robot if file == robot.model else dataclasses.replace(robot, model=file)


def make_collision_checker(directives: ModelDirectives, *, robot: Robot | None = None, edge_step_size: float = 0.02,
                           env_collision_padding: float = 0.0):
    """A whole-arm ``SceneGraphCollisionChecker`` for the arm among ``directives``' models.

    Args:
        robot: the arm's description (None: the shipped default arm).
        edge_step_size: joint-space step (rad) at which edges between configurations are checked.
        env_collision_padding: distance (m) added around the robot for robot-environment checks.

    Returns:
        ``(checker, scene)``; ``scene`` describes the checker's own plant.
    """
    with _package_map_construction():
        robot_builder = RobotDiagramBuilder(time_step=0.0)
    parser = robot_builder.parser()
    _offline(parser.package_map())
    robot = _arm(robot)
    infos = _process(directives, parser, robot)
    plant = robot_builder.plant()
    plant.Finalize()
    scene = _scene_handles(plant, robot_builder.scene_graph(), infos, _as_added(robot, directives))
    checker = SceneGraphCollisionChecker(
        model=robot_builder.Build(),
        robot_model_instances=[scene.robot],
        edge_step_size=edge_step_size,
        env_collision_padding=env_collision_padding,
    )
    return checker, scene


def _to_core_shape(shape, X_WG: RigidTransform):
    X = X_WG.GetAsMatrix4()  # the core is numpy-only: poses cross into it as 4x4 arrays
    if isinstance(shape, DrakeBox):
        return shapes.Box((shape.width(), shape.depth(), shape.height()), X)
    if isinstance(shape, DrakeSphere):
        return shapes.Sphere(shape.radius(), X)
    if isinstance(shape, DrakeCylinder):
        return shapes.Cylinder(shape.radius(), shape.length(), X)
    if isinstance(shape, DrakeCapsule):
        return shapes.Capsule(shape.radius(), shape.length(), X)
    if isinstance(shape, (DrakeMesh, DrakeConvex)):
        hull = shape.GetConvexHull()
        vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        faces = []
        for f in range(hull.num_faces()):
            face = hull.element(f)
            corners = [face.vertex(i) for i in range(face.num_vertices())]
            faces += [(corners[0], corners[i], corners[i + 1]) for i in range(1, len(corners) - 1)]
        return shapes.Mesh(vertices, np.array(faces), X)
    raise TypeError(f"obstacle shape {type(shape).__name__} is not supported by the occupancy grid")


def obstacle_shapes(diagram, scene: Scene, models=None) -> list:
    """Proximity shapes of non-robot bodies as :mod:`fml_drake.obstacles` shapes in W.

    Args:
        models: names of the model instances to take (default: every one but the robot).
    """
    context = diagram.CreateDefaultContext()
    query = scene.scene_graph.get_query_output_port().Eval(scene.scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    result = []
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        body = scene.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        if body is None or body.model_instance() == scene.robot:
            continue
        if models is not None and scene.plant.GetModelInstanceName(body.model_instance()) not in models:
            continue
        result.append(_to_core_shape(inspector.GetShape(geometry_id), query.GetPoseInWorld(geometry_id)))
    return result


def is_late(model_name: str) -> bool:
    """Whether a model instance is an obstacle absent while teaching (name starts with ``late_``)."""
    return model_name.startswith(LATE_PREFIX)
