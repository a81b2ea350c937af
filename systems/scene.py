"""Scenes: a scenario file (Drake model directives) turned into a plant, a checker, a grid.

Frames: the world W is the planner's grid frame (see :mod:`fml_drake.models`); the UR3 base
B is ``ur3::base_link``; the tool T is ``ur3::tool_tip``. Model instances whose names start
with ``late_`` are obstacles that appear only after teaching; every builder here takes
``include_late`` to say whether they are present.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field

import numpy as np

from pydrake.geometry import Box as DrakeBox  # noqa: E402
from pydrake.geometry import Capsule as DrakeCapsule  # noqa: E402
from pydrake.geometry import Convex as DrakeConvex  # noqa: E402
from pydrake.geometry import Cylinder as DrakeCylinder  # noqa: E402
from pydrake.geometry import Mesh as DrakeMesh  # noqa: E402
from pydrake.geometry import Role  # noqa: E402
from pydrake.geometry import Sphere as DrakeSphere  # noqa: E402
from pydrake.math import RigidTransform  # noqa: E402
from pydrake.multibody.parsing import (  # noqa: E402
    LoadModelDirectives,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant  # noqa: E402
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from fml_drake import obstacles as shapes  # noqa: E402
from fml_drake.grid import Grid  # noqa: E402
from fml_drake.models import register_package, scenario_path  # noqa: E402

ROBOT_NAME = "ur3"
BASE_FRAME = "base_link"
FLANGE_FRAME = "tool0"
TOOL_FRAME = "tool_tip"
LATE_PREFIX = "late_"

# The paper's workspace: a 1.5 m cube at 1 cm (150^3 cells), corner at the world origin.
WORKSPACE_LOWER = (0.0, 0.0, 0.0)
WORKSPACE_UPPER = (1.5, 1.5, 1.5)

__all__ = [
    "ROBOT_NAME",
    "TOOL_FRAME",
    "Scene",
    "add_scene",
    "build_scene",
    "load_scenario",
    "make_parser",
    "make_collision_checker",
    "make_controller_plant",
    "obstacle_occupancy",
    "obstacle_shapes",
    "workspace_grid",
]


def workspace_grid(resolution: float = 0.01) -> Grid:
    """The paper's 1.5 m workspace cube in the world (= grid) frame; 150^3 cells at 1 cm."""
    return Grid(WORKSPACE_LOWER, WORKSPACE_UPPER, resolution)


def _is_late(directive) -> bool:
    if directive.add_model is not None:
        return directive.add_model.name.startswith(LATE_PREFIX)
    if directive.add_weld is not None:
        return directive.add_weld.child.startswith(LATE_PREFIX)
    if directive.add_frame is not None:
        return directive.add_frame.name.startswith(LATE_PREFIX)
    return False


def load_scenario(scenario, include_late: bool = True) -> ModelDirectives:
    """Model directives of a scenario given by shipped name or file path.

    Args:
        scenario: a shipped name (``"default"``, ``"empty"``, ...) or a ``*.dmd.yaml`` path.
        include_late: keep the ``late_*`` obstacles (False: the scene as taught).
    """
    path = scenario_path(scenario)
    directives = LoadModelDirectives(str(path))
    if not include_late:
        directives = ModelDirectives(directives=[d for d in directives.directives if not _is_late(d)])
    return directives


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


def _add_directives(plant: MultibodyPlant, scenario, include_late: bool):
    parser = make_parser(plant)
    infos = ProcessModelDirectives(load_scenario(scenario, include_late), parser)
    if not plant.HasModelInstanceNamed(ROBOT_NAME):
        raise ValueError(f"scenario {scenario!r} has no model instance named {ROBOT_NAME!r} (the UR3)")
    return infos


@dataclass
class Scene:
    """Handles on a finalized plant built from a scenario.

    Attributes:
        plant, scene_graph: the MultibodyPlant and its SceneGraph (None for a bare plant).
        robot: model instance of the UR3.
        base_frame, tool_frame: UR3 base (B) and tool tip (T) frames.
        X_WB: pose of the base in the world (= grid) frame.
        q_home: the scenario's default joint positions, shape (6,).
        scenario: the scenario name or path this scene came from.
        obstacle_models: names of the non-robot model instances.
    """

    plant: MultibodyPlant
    scene_graph: object
    robot: object
    base_frame: object
    tool_frame: object
    X_WB: RigidTransform
    q_home: np.ndarray
    scenario: str
    obstacle_models: list = field(default_factory=list)


def _scene_handles(plant, scene_graph, scenario, infos) -> Scene:
    robot = plant.GetModelInstanceByName(ROBOT_NAME)
    context = plant.CreateDefaultContext()
    base_frame = plant.GetFrameByName(BASE_FRAME, robot)
    return Scene(
        plant=plant,
        scene_graph=scene_graph,
        robot=robot,
        base_frame=base_frame,
        tool_frame=plant.GetFrameByName(TOOL_FRAME, robot),
        X_WB=base_frame.CalcPoseInWorld(context),
        q_home=plant.GetPositions(context, robot).copy(),
        scenario=str(scenario),
        obstacle_models=[info.model_name for info in infos if info.model_name != ROBOT_NAME],
    )


def add_scene(
    builder: DiagramBuilder,
    scenario,
    *,
    time_step: float = 0.001,
    include_late: bool = True,
    before_finalize=None,
) -> Scene:
    """Add plant + SceneGraph for ``scenario`` to ``builder`` and finalize the plant.

    Args:
        builder: the DiagramBuilder to add to.
        scenario: shipped name or scenario file.
        time_step: plant time step in seconds (0 for a continuous plant).
        include_late: whether ``late_*`` obstacles are present.
        before_finalize: optional callable ``f(plant, robot)`` run before ``Finalize()``
            (e.g. to set joint damping).
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    infos = _add_directives(plant, scenario, include_late)
    if before_finalize is not None:
        before_finalize(plant, plant.GetModelInstanceByName(ROBOT_NAME))
    plant.Finalize()
    return _scene_handles(plant, scene_graph, scenario, infos)


def build_scene(scenario, *, include_late: bool = True):
    """A standalone diagram (plant + SceneGraph) for queries; returns ``(diagram, scene)``."""
    builder = DiagramBuilder()
    scene = add_scene(builder, scenario, time_step=0.0, include_late=include_late)
    return builder.Build(), scene


def make_controller_plant(scenario):
    """A plant holding only the UR3, welded where the scenario puts it (for IK and control).

    Returns:
        ``(plant, scene)``; ``scene.obstacle_models`` is empty.
    """
    _, full = build_scene(scenario)
    plant = MultibodyPlant(0.0)
    make_parser(plant).AddModels(url="package://fml_drake_models/ur3.urdf")
    robot = plant.GetModelInstanceByName(ROBOT_NAME)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_FRAME, robot), full.X_WB)
    for joint_index, q in zip(plant.GetJointIndices(robot), full.q_home):
        joint = plant.get_joint(joint_index)
        if joint.num_positions() == 1:
            joint.set_default_positions([q])
    plant.Finalize()
    return plant, _scene_handles(plant, None, scenario, [])


def make_collision_checker(
    scenario,
    *,
    include_late: bool = True,
    edge_step_size: float = 0.02,
    env_collision_padding: float = 0.0,
):
    """A whole-arm ``SceneGraphCollisionChecker`` for the UR3 in ``scenario``.

    Args:
        edge_step_size: joint-space step (rad) at which edges between configurations are checked.
        env_collision_padding: distance (m) added around the robot for robot-environment checks.

    Returns:
        ``(checker, scene)``; ``scene`` describes the checker's own plant.
    """
    with _package_map_construction():
        robot_builder = RobotDiagramBuilder(time_step=0.0)
    plant = robot_builder.plant()
    parser = robot_builder.parser()
    _offline(parser.package_map())
    infos = ProcessModelDirectives(load_scenario(scenario, include_late), parser)
    if not plant.HasModelInstanceNamed(ROBOT_NAME):
        raise ValueError(f"scenario {scenario!r} has no model instance named {ROBOT_NAME!r} (the UR3)")
    plant.Finalize()
    scene = _scene_handles(plant, robot_builder.scene_graph(), scenario, infos)
    diagram = robot_builder.Build()
    checker = SceneGraphCollisionChecker(
        model=diagram,
        robot_model_instances=[scene.robot],
        edge_step_size=edge_step_size,
        env_collision_padding=env_collision_padding,
    )
    return checker, scene


def _to_core_shape(shape, X_WG: RigidTransform):
    X = X_WG.GetAsMatrix4()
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


def obstacle_shapes(diagram, scene: Scene, context=None) -> list:
    """The proximity shapes of every non-robot body, as :mod:`fml_drake.obstacles` shapes in W."""
    if context is None:
        context = diagram.CreateDefaultContext()
    scene_graph_context = scene.scene_graph.GetMyContextFromRoot(context)
    query = scene.scene_graph.get_query_output_port().Eval(scene_graph_context)
    inspector = query.inspector()
    result = []
    for geometry_id in inspector.GetAllGeometryIds(Role.kProximity):
        body = scene.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        if body is None or body.model_instance() == scene.robot:
            continue
        result.append(_to_core_shape(inspector.GetShape(geometry_id), query.GetPoseInWorld(geometry_id)))
    return result


def obstacle_occupancy(scenario, grid: Grid | None = None, *, include_late: bool = True, padding: float = 0.0):
    """Occupancy grid of the scenario's obstacles (everything except the UR3).

    Args:
        grid: the grid (default: :func:`workspace_grid` at 1 cm, 150^3 cells).
        include_late: whether the ``late_*`` obstacles count.
        padding: grow every cell by this distance (m).

    Returns:
        bool array of ``grid.shape``.
    """
    grid = workspace_grid() if grid is None else grid
    diagram, scene = build_scene(scenario, include_late=include_late)
    return shapes.occupancy(grid, obstacle_shapes(diagram, scene), padding=padding)
