"""RGB-D cameras in the station's scene, described by Drake's own ``CameraConfig``.

A camera is a :class:`pydrake.systems.sensors.CameraConfig` (the schema manipulation's scenarios
use, so ``yaml_load_typed(schema=CameraConfig)`` reads one from a file): its ``name``, its pose
``X_PB`` (sensor body B in a parent frame P named by ``X_PB.base_frame``, the world when unset),
``width`` × ``height``, ``focal`` (``FovDegrees`` or ``FocalLength``), the clipping planes
``clipping_near``/``clipping_far``, the depth range ``z_near``/``z_far`` and ``fps``.

:func:`add_cameras` adds one :class:`~pydrake.systems.sensors.RgbdSensor` per config to a diagram
(with a VTK render engine on the EGL backend, which renders headless on a CPU), but no LCM
publisher: unlike Drake's ``ApplyCameraConfig``, nothing is published, the images stay on the
sensors' output ports. The sensor's body frame is the depth camera's frame D (``X_PB · X_BD``),
so its ``body_pose_in_world`` output is X_WD, the pose a point cloud in W needs
(:mod:`~fml_drake.systems.perception.occupancy`); the color camera C, which renders the label
image, must sit at D (``X_BC == X_BD``) so that label pixel (u, v) is depth pixel (u, v).

:func:`default_camera_configs` gives two cameras on opposite corners of the default scene's
table, looking at its centre.

Camera frames follow Drake: +z along the optical axis, +x to the image's right, +y down.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import (
    ColorRenderCamera,
    DepthRenderCamera,
    GeometryInstance,
    MakeRenderEngineVtk,
    Mesh,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import GetScopedFrameByNameMaybe
from pydrake.systems.sensors import CameraConfig, RgbdSensor

__all__ = [
    "DEFAULT_CAMERA_TARGET",
    "CameraRig",
    "add_cameras",
    "add_render_engine",
    "check_camera_config",
    "default_camera_configs",
    "look_at",
    "perception_mesh_of",
    "use_perception_meshes",
]

DEFAULT_CAMERA_TARGET = (0.50, 1.00, 0.80)
"""m, W: the centre of the default scene's table top, where the default cameras look."""

# the default cameras: offsets from the target (m, W) of the two opposite table corners they stand over
_DEFAULT_CAMERA_OFFSETS = {"camera_front_left": (-0.55, -0.55, 0.70), "camera_back_right": (0.55, 0.55, 0.70)}


@dataclass(frozen=True)
class CameraRig:
    """One camera as :func:`add_cameras` added it.

    Attributes:
        name: the config's name (also the sensor system's name).
        sensor: the :class:`~pydrake.systems.sensors.RgbdSensor`.
        config: the :class:`~pydrake.systems.sensors.CameraConfig` it was made from.
        X_WD: pose of the depth camera frame D in W in the plant's default context (the sensor's
            ``body_pose_in_world`` once the plant moves, when its base frame is on a moving body).
    """

    name: str
    sensor: RgbdSensor
    config: CameraConfig
    X_WD: RigidTransform

    @property
    def camera_info(self):
        """The depth camera's intrinsics (:class:`~pydrake.systems.sensors.CameraInfo`)."""
        return self.sensor.default_depth_render_camera().core().intrinsics()


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> RigidTransform:
    """The pose X_WC of a camera at ``eye`` whose optical axis (+z) points at ``target`` (m, W), image
    +x to the right and +y down as seen with ``up`` (3,) upwards.

    Raises:
        ValueError: ``eye`` and ``target`` coincide, or the line of sight is parallel to ``up``.
    """
    eye, target, up = (np.asarray(v, dtype=float).reshape(3) for v in (eye, target, up))
    z = target - eye
    if not np.linalg.norm(z) > 0:
        raise ValueError(f"a camera at {eye.tolist()} cannot look at itself")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if not np.linalg.norm(x) > 1e-9:
        raise ValueError(f"the line of sight {z.tolist()} is parallel to up {up.tolist()}: no image orientation")
    x /= np.linalg.norm(x)
    return RigidTransform(RotationMatrix(np.column_stack([x, np.cross(z, x), z])), eye)


def default_camera_configs(*, width: int = 640, height: int = 480, fov_y_degrees: float = 60.0, fps: float = 15.0,
                           z_near: float = 0.1, z_far: float = 3.0, target=None, offsets=None) -> list:
    """Two RGB-D cameras over opposite corners of the default scene's table, looking at its centre.

    ``camera_front_left`` stands 0.55 m before and left of the table centre (0.50, 1.00, 0.80)
    and 0.70 m above it (at (-0.05, 0.45, 1.50) in W), ``camera_back_right`` at the opposite corner
    (1.05, 1.55, 1.50); both are 1.05 m from the centre, 42° above the table, their vertical field
    of view 60° (75° horizontally at 4:3) takes in the whole 0.95 × 0.90 m table top and the arm
    above it. The arm's base (0.55, 1.05, 0.80) is near the centre, so each camera sees the far
    side of the table past the arm, and the two together see round it.

    Args:
        width, height: image size, pixels.
        fov_y_degrees: vertical field of view.
        fps: frames per second (the perception's update rate).
        z_near, z_far: the depth range, m (depths outside it are invalid pixels).
        target: (3,) m, W, where both cameras look (default :data:`DEFAULT_CAMERA_TARGET`).
        offsets: {name: (3,) m} the cameras' positions from ``target`` (default: the two corners).

    Returns:
        list of :class:`~pydrake.systems.sensors.CameraConfig` (X_PB in the world frame).
    """
    target = np.asarray(DEFAULT_CAMERA_TARGET if target is None else target, dtype=float)
    configs = []
    for name, offset in (_DEFAULT_CAMERA_OFFSETS if offsets is None else offsets).items():
        config = CameraConfig()
        config.name = name
        config.width, config.height = int(width), int(height)
        config.focal = CameraConfig.FovDegrees(y=float(fov_y_degrees))
        config.clipping_near, config.clipping_far = min(0.01, float(z_near)), max(10.0, float(z_far))
        config.z_near, config.z_far = float(z_near), float(z_far)
        config.fps = float(fps)
        config.X_PB = Transform(look_at(target + np.asarray(offset, dtype=float), target))
        config.rgb, config.depth, config.label = True, True, True
        configs.append(config)
    return configs


def add_render_engine(scene_graph, name: str = "default", params: RenderEngineVtkParams | None = None) -> str:
    """Add a VTK render engine on the EGL backend (headless, CPU) to ``scene_graph`` as ``name``,
    unless it has a renderer of that name already; returns ``name``.

    Args:
        scene_graph: the SceneGraph (before a Context is made from it).
        name: the renderer's name (a CameraConfig's ``renderer_name``).
        params: RenderEngineVtkParams to use (its backend is set to EGL when empty); default
            Drake's defaults on EGL (the GLX default needs an X display).
    """
    if scene_graph.HasRenderer(name):
        return name
    params = RenderEngineVtkParams() if params is None else params
    if not params.backend:
        params.backend = "EGL"
    scene_graph.AddRenderer(name, MakeRenderEngineVtk(params))
    return name


def check_camera_config(config: CameraConfig) -> None:
    """Raise ValueError naming the camera when ``config`` cannot make the cameras this module adds.

    Checked: a name; width and height positive; fps positive and finite; the focal
    length or field of view valid; 0 < clipping_near < clipping_far; 0 < z_near < z_far within
    the clipping range; X_PB, X_BC and X_BD deterministic (no random poses); X_BC equal to
    X_BD (the label image is rendered by the color camera and must line up with the depth
    image); a renderer class this module makes (VTK).
    """
    name = config.name
    if not name:
        raise ValueError("a camera config needs a name")

    def fail(text):
        raise ValueError(f"camera {name!r}: {text}")

    if not (config.width > 0 and config.height > 0):
        fail(f"the image must have a positive size, got {config.width} x {config.height} pixels")
    if not (math.isfinite(config.fps) and config.fps > 0):
        fail(f"fps must be a positive number, got {config.fps}")
    if not (0 < config.clipping_near < config.clipping_far and math.isfinite(config.clipping_far)):
        fail(f"the clipping range needs 0 < clipping_near < clipping_far, got {config.clipping_near}, "
             f"{config.clipping_far}")
    if not (0 < config.z_near < config.z_far and math.isfinite(config.z_far)):
        fail(f"the depth range needs 0 < z_near < z_far, got z_near {config.z_near}, z_far {config.z_far}")
    if not (config.clipping_near <= config.z_near and config.z_far <= config.clipping_far):
        fail(f"the depth range [{config.z_near}, {config.z_far}] must lie within the clipping range "
             f"[{config.clipping_near}, {config.clipping_far}]")
    for pose in ("X_PB", "X_BC", "X_BD"):
        if not getattr(config, pose).IsDeterministic():
            fail(f"{pose} must be a fixed pose (this module makes no random cameras)")
    for pose in ("X_BC", "X_BD"):
        if getattr(config, pose).base_frame:
            fail(f"{pose} is a pose in the sensor body B: it takes no base_frame")
    X_BC, X_BD = config.X_BC.GetDeterministicValue(), config.X_BD.GetDeterministicValue()
    if not X_BC.IsNearlyEqualTo(X_BD, 1e-12):
        fail("X_BC must equal X_BD: the label image (rendered by the color camera) must line up with the depth image")
    renderer = config.renderer_class
    if not (renderer in ("", "RenderEngineVtk") or isinstance(renderer, RenderEngineVtkParams)):
        fail(f"renderer_class {renderer!r} is not a VTK renderer (this module adds RenderEngineVtk on EGL)")
    try:
        config.MakeCameras()
    except Exception as error:  # Drake's own checks (focal, principal point) do not name the camera
        fail(str(error).strip())


def _base_frame(plant, config: CameraConfig):
    name = config.X_PB.base_frame or "world"
    frame = GetScopedFrameByNameMaybe(plant, name)
    if frame is None:
        raise ValueError(f"camera {config.name!r}: X_PB.base_frame {name!r} is no frame of the plant "
                         f"(a scoped name such as 'model::frame', or 'world')")
    return frame


def _cameras_at_D(config: CameraConfig):
    """The config's color and depth cameras, their poses in the sensor body the identity (the body is D)."""
    color, depth = config.MakeCameras()

    def at_body(core):
        return RenderCameraCore(core.renderer_name(), core.intrinsics(), core.clipping(), RigidTransform())

    return (ColorRenderCamera(at_body(color.core()), False),
            DepthRenderCamera(at_body(depth.core()), depth.depth_range()))


def add_cameras(builder, plant, scene_graph, configs, *, plant_context=None, light_meshes: bool = True) -> list:
    """Add one RgbdSensor per camera config to ``builder``, rendering ``scene_graph``'s scene.

    Each renderer a config names (``renderer_name``) is added once, a VTK engine on EGL
    (:func:`add_render_engine`; ``renderer_class`` may hold RenderEngineVtkParams). ``X_PB`` is
    resolved against ``plant``: its ``base_frame`` is a frame of the plant (scoped,
    ``model::frame``; the world when unset), and the sensor is attached to that frame's body, so
    a camera on a moving link moves with it. The sensor's body frame is the depth camera's D.
    No LCM publisher is added (see the module docstring).

    Args:
        builder: the DiagramBuilder holding ``plant`` and ``scene_graph``.
        plant: the finalized MultibodyPlant registered with ``scene_graph``.
        scene_graph: its SceneGraph (renderers are added to it).
        configs: iterable of :class:`~pydrake.systems.sensors.CameraConfig`, distinct names.
        plant_context: context for the cameras' :attr:`CameraRig.X_WD` (default: the plant's default).
        light_meshes: render the light copies of meshes that have one
            (:func:`use_perception_meshes`).

    Returns:
        list of :class:`CameraRig`, in the order of ``configs``.

    Raises:
        ValueError: naming the camera, for a config :func:`check_camera_config` refuses, a
            repeated name, or a base frame the plant does not have.
    """
    configs = list(configs)
    names = [config.name for config in configs]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"camera names must be distinct, repeated: {repeated}")
    for config in configs:
        check_camera_config(config)
    frames = [_base_frame(plant, config) for config in configs]
    if configs and light_meshes:
        use_perception_meshes(plant, scene_graph)
    context = plant.CreateDefaultContext() if plant_context is None else plant_context
    rigs = []
    for config, frame in zip(configs, frames):
        params = config.renderer_class if isinstance(config.renderer_class, RenderEngineVtkParams) else None
        add_render_engine(scene_graph, config.renderer_name, params)
        X_PD = config.X_PB.GetDeterministicValue() @ config.X_BD.GetDeterministicValue()
        X_BodyD = frame.GetFixedPoseInBodyFrame() @ X_PD  # body = the frame's body
        color, depth = _cameras_at_D(config)
        sensor = builder.AddSystem(RgbdSensor(plant.GetBodyFrameIdOrThrow(frame.body().index()), X_BodyD, color, depth))
        sensor.set_name(config.name)
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        rigs.append(CameraRig(name=config.name, sensor=sensor, config=config,
                              X_WD=frame.body().EvalPoseInWorld(context) @ X_BodyD))
    return rigs


def perception_mesh_of(filename: str) -> str | None:
    """The cameras' light copy of a visual mesh file, ``.../<arm>/perception/<name>.obj`` beside
    ``.../<arm>/visual/<name>.obj`` (None when there is none)."""
    path = pathlib.Path(filename)
    if path.parent.name != "visual":
        return None
    light = path.parent.parent / "perception" / path.name
    return str(light) if light.is_file() else None


def use_perception_meshes(plant, scene_graph) -> int:
    """Let the cameras draw each visual mesh that has a light copy (:func:`perception_mesh_of`) as
    that copy: the copy is registered on the same frame, at the same pose, with the original's
    perception properties (its label and colour), and the original loses its perception role
    (meshcat, which draws the illustration role, still shows it). The shipped arms' meshes have
    copies with a tenth of their faces (``models/tools/make_arm_models.py``): the cameras draw the
    arm to know what it hides, and its pixels are then dropped by their labels.

    Call before the diagram is built. Returns how many meshes were swapped.
    """
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    swapped = 0
    for geometry in inspector.GetAllGeometryIds(Role.kPerception):
        shape = inspector.GetShape(geometry)
        if not isinstance(shape, Mesh) or inspector.GetPerceptionProperties(geometry) is None:
            continue
        source_file = shape.source()
        light = perception_mesh_of(str(source_file.path())) if source_file.is_path() else None
        if light is None:
            continue
        properties = PerceptionProperties(inspector.GetPerceptionProperties(geometry))
        instance = GeometryInstance(inspector.GetPoseInFrame(geometry), Mesh(light, np.asarray(shape.scale3())),
                                    inspector.GetName(geometry) + "_perception")
        copy = scene_graph.RegisterGeometry(source, inspector.GetFrameId(geometry), instance)
        scene_graph.AssignRole(source, copy, properties)
        scene_graph.RemoveRole(source, geometry, Role.kPerception)
        swapped += 1
    return swapped
