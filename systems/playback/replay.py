"""Playback files: a self-contained meshcat HTML animation and a rerun ``.rrd`` recording.

Nothing here opens a browser or a viewer: meshcat serves on localhost only while it runs and
its recording is written out with ``StaticHtml()``; rerun writes straight to a file
(``spawn=False``).

The ``.rrd`` holds (entity paths):

- ``world/demonstrations/<i>``: the taught tool paths (line strips, W frame);
- ``world/obstacles``: the obstacle cells as points (subsampled for size);
- ``world/velocity_map_slice``: F on the horizontal slice through the goal, as coloured points,
  and ``velocity_map/slice`` the same slice as an image;
- ``world/planned_path`` (the plan that reached the goal), every plan the check rejected under
  ``world/rejected_plans/<i>`` and every plan stopped while running under ``world/stopped_plans/<i>``;
- ``world/executed_tool``: the executed tool trace, also animated as ``world/tool`` over
  timeline ``time``;
- ``world/arm``: the arm as a chain of its joint origins, animated over ``time``;
- ``joints/q<i>`` and ``joints/q<i>_desired``: joint curves over timeline ``time``;
- with learned tool orientations: ``world/planned_tool_frames`` (the planned tool frame every
  3 cm along the plan, x red, y green, z blue: the pointer) and ``world/tool_frame``, the
  executed tool frame animated over ``time``.

- ``world/start`` and ``world/goal``: the start and goal points.

Colours follow :mod:`fml_drake.style` (docs/playback.md). The recording's blueprint
(:func:`rerun_blueprint`) opens a 3-D view of ``world`` framed like the HTML page's camera, beside
the joint curves and the velocity map's slice.

The meshcat HTML shows the paths as tubes (``paths/...``), the start and goal as spheres
(``markers/start``, ``markers/goal``), the same planned tool frames as line segments
(``paths/planned_tool_frames``), a title and a legend; its camera is framed on the scene
(:func:`set_view`).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Mesh, Meshcat, ReadObjToTriangleSurfaceMesh, Rgba, Role, Sphere
from pydrake.math import RigidTransform
from scipy.spatial.transform import Rotation

from fml_drake.metrics import resample_by_arc_length
from fml_drake.style import COLOURS, LABELS, VIEW_AZIMUTH_DEG, VIEW_ELEVATION_DEG, hex_colour, rgb01
from fml_drake.style import view_direction as view_direction_at
from fml_drake.systems.check.whole_arm import CheckCode

__all__ = ["ArmMesh", "Playback", "arm_chain", "arm_meshes", "arm_poses", "best_view", "frame_view", "legend_html", "playback_of", "save_meshcat_html", "scene_points",
           "tool_axes", "tube_mesh", "velocity_slice_rgb", "write_playback", "write_rerun_recording"]

AXIS_RGB = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # tool x, y, z (the pointer)
FRAME_SPACING = 0.03  # m of path between drawn tool frames
FRAME_LENGTH = 0.025  # m, length of a drawn tool axis
# m, radii of the tubes drawn for the paths (meshcat draws lines 1 pixel wide whatever their width)
TUBE_RADII = {"demonstrations": 0.0035, "planned": 0.007, "rejected": 0.0045, "stopped": 0.0045}
MARKER_RADIUS = 0.022  # m, start and goal spheres
ARM_PAD = 0.07  # m, how far an arm's links reach from the chain of its joint origins (a small arm's)
CAMERA_FOV_DEG = 40.0  # vertical field of view of the playback camera
CAMERA_ASPECT = 1.4  # the narrowest width / height the framing is made for (1400 x 900 is 1.56)
LINK_RADIUS = 0.08  # m round the chain of joint origins the arm's links may hide a marker (their offsets, their size)
CAMERA_FILL = 0.92  # share of the frame's half-height (and half-width) the framed points may reach


def tool_axes(positions, orientations, *, spacing: float = FRAME_SPACING, length: float = FRAME_LENGTH):
    """Tool frames every ``spacing`` m along a path, for drawing.

    Args:
        positions: (m, 3) tool positions in W. orientations: (m, 4) R_WE as unit quaternions (w, x, y, z).

    Returns:
        ``(origins (k, 3), axes (3, k, 3))``: the frames' origins and, for x, y and z, the axis
        vectors (scaled to ``length``) in W.
    """
    origins, quaternions = resample_by_arc_length(positions, spacing, np.asarray(orientations))
    matrices = Rotation.from_quat(quaternions, scalar_first=True).as_matrix()  # (k, 3, 3), columns the axes
    return origins, length * np.transpose(matrices, (2, 0, 1))


def save_meshcat_html(meshcat, path, *, title: str | None = None, legend: str | None = None) -> pathlib.Path:
    """Write meshcat's current scene (and its published recording) as one HTML file.

    ``title`` replaces the page's title; ``legend`` (HTML, see :func:`legend_html`) is laid over
    the scene's top-left corner."""
    path = pathlib.Path(path)
    page = meshcat.StaticHtml()
    if title is not None:
        page = page.replace("<title>Drake MeshCat</title>", f"<title>{_escape(title)}</title>", 1)
    if legend is not None:
        at = page.rfind("</body>")
        page = page[:at] + legend + "\n" + page[at:]
    path.write_text(page, encoding="utf-8")
    return path


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def legend_html(title: str, entries) -> str:
    """A small fixed box over the page's top-left corner: ``title`` and one line per ``(style key,
    "line" | "dot")`` entry of :data:`fml_drake.style.COLOURS`, named by :data:`fml_drake.style.LABELS`."""
    rows = []
    for key, kind in entries:
        swatch = ("width:18px;height:5px;border-radius:2px" if kind == "line"
                  else "width:10px;height:10px;border-radius:50%;margin:0 4px")
        rows.append(f'<div style="display:flex;align-items:center;gap:6px;margin-top:3px">'
                    f'<span style="display:inline-block;{swatch};background:{hex_colour(key)}"></span>'
                    f"{_escape(LABELS[key])}</div>")
    return ('<div id="fml-legend" style="position:fixed;top:8px;left:8px;z-index:10;max-width:300px;'
            "padding:6px 9px;background:rgba(255,255,255,0.85);border:1px solid #bbb;border-radius:4px;"
            'font:12px/1.3 sans-serif;color:#222;pointer-events:none">'
            f"<div style=\"font-weight:bold\">{_escape(title)}</div>{''.join(rows)}</div>")


def tube_mesh(points, radius: float, *, sides: int = 8, max_rings: int = 400):
    """A tube of ``radius`` round a polyline, as a triangle mesh for meshcat.

    Args:
        points: (n, 3) the polyline (repeated points are dropped; at most ``max_rings`` of the
            rest are kept, evenly by index, ends included).

    Returns:
        ``(vertices (3, V) float64, faces (3, F) int32)``, both Fortran-ordered, or None when the
        polyline does not move.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) > 1:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
        points = points[keep]
    if len(points) < 2:
        return None
    if len(points) > max_rings:
        points = points[np.unique(np.linspace(0, len(points) - 1, max_rings).round().astype(int))]
    tangents = np.gradient(points, axis=0)
    tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-15)
    # the ring's frame carried along the path (parallel transport), so the tube does not twist
    normal = np.cross(tangents[0], [0.0, 0.0, 1.0] if abs(tangents[0][2]) < 0.9 else [1.0, 0.0, 0.0])
    normals = np.empty_like(points)
    for i, t in enumerate(tangents):
        normal = normal - np.dot(normal, t) * t
        norm = np.linalg.norm(normal)
        if norm < 1e-9:
            normal = np.cross(t, [0.0, 0.0, 1.0] if abs(t[2]) < 0.9 else [1.0, 0.0, 0.0])
            norm = np.linalg.norm(normal)
        normal = normal / norm
        normals[i] = normal
    binormals = np.cross(tangents, normals)
    angles = 2 * np.pi * np.arange(sides) / sides
    rings = (points[:, None, :] + radius * (np.cos(angles)[None, :, None] * normals[:, None, :]
                                             + np.sin(angles)[None, :, None] * binormals[:, None, :]))
    i, k = np.meshgrid(np.arange(len(points) - 1), np.arange(sides), indexing="ij")
    a, b = i * sides + k, i * sides + (k + 1) % sides
    c, d = a + sides, b + sides
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return np.asfortranarray(rings.reshape(-1, 3).T), np.asfortranarray(faces.T.astype(np.int32))


def scene_points(playback, *, pad: float = ARM_PAD) -> np.ndarray:
    """The points a view of the playback must hold: the arm's joint origins at about 30 of its
    drawn times, each also ``pad`` m off along every axis (for the links' own size), every path,
    the start and the goal (W, m)."""
    arm = np.asarray(playback.arm_points_W)
    if arm.size:
        arm = arm[:: max(1, len(arm) // 30)].reshape(-1, 3)  # about 30 drawn times are enough
        offsets = pad * np.concatenate([np.zeros((1, 3)), np.eye(3), -np.eye(3)])
        arm = (arm[:, None, :] + offsets[None]).reshape(-1, 3)
    else:
        arm = arm.reshape(-1, 3)
    parts = [arm, np.asarray(playback.goal_W).reshape(-1, 3),
             np.asarray(playback.planned_path_W).reshape(-1, 3), np.asarray(playback.tool_W).reshape(-1, 3)]
    parts += [np.asarray(p).reshape(-1, 3) for p in playback.demonstrations_W]
    parts += [np.asarray(p).reshape(-1, 3) for p in list(playback.rejected_paths_W) + list(playback.stopped_paths_W)]
    if playback.start_W is not None:
        parts.append(np.asarray(playback.start_W).reshape(-1, 3))
    return np.concatenate([p for p in parts if len(p)])


def frame_view(points, direction, *, fov_deg: float = CAMERA_FOV_DEG, aspect: float = CAMERA_ASPECT,
               fill: float = CAMERA_FILL):
    """Where a perspective camera looking along ``-direction`` (z up) must stand to frame ``points``.

    The camera is moved along ``direction`` until every point lies within ``fill`` of the
    frame's half-height (vertical field of view ``fov_deg``) and half-width (``aspect`` times
    that), and its target is shifted so the points' extent sits in the middle of the frame.

    Returns:
        ``(eye (3,), target (3,))`` in the points' frame.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    u = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    forward = -u
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half_height = np.tan(np.radians(fov_deg) / 2) * fill
    half_width = half_height * aspect
    target = 0.5 * (points.min(axis=0) + points.max(axis=0))
    size = float(np.max(np.linalg.norm(points - target, axis=1))) or 0.1

    def extents(distance, target):
        relative = points - (target + distance * u)
        depth = relative @ forward
        return (relative @ right) / depth, (relative @ up) / depth, depth

    def fitted(target):
        near, far = 1e-3, 1e3 * size
        for _ in range(40):
            distance = 0.5 * (near + far)
            x, y, depth = extents(distance, target)
            fits = np.all(depth > 1e-6) and np.max(np.abs(x)) <= half_width and np.max(np.abs(y)) <= half_height
            near, far = (near, distance) if fits else (distance, far)
        return far

    for _ in range(4):  # fit the distance, then centre the extent; repeat as the two interact
        distance = fitted(target)
        x, y, _ = extents(distance, target)
        target = target + distance * (0.5 * (x.max() + x.min()) * right + 0.5 * (y.max() + y.min()) * up)
    distance = fitted(target)
    return target + distance * u, target


def arm_chain(scene, times, q, period: float = 0.05):
    """The arm drawn as a chain, for the recording's ``world/arm``.

    The origins of the robot's body frames (base to flange, in the plant's body order) and
    the tool tip, in W, for every ``period`` seconds of a joint path.

    Args:
        scene: the :class:`~fml_drake.systems.scenario.scene.Scene` of the plant the joints belong to.
        times: (K,) sample times, s.
        q: (K, nq) joint positions of ``scene.robot``.
        period: seconds between drawn frames (at least one sample apart).

    Returns:
        ``(times (F,), points (F, n, 3))``: the sampled times and, per time, the n chain points.
    """
    sampled, poses = arm_poses(scene, times, q, period, with_tool=True)
    return sampled, poses[..., :3, 3]


def arm_poses(scene, times, q, period: float = 0.05, *, with_tool: bool = False):
    """The poses X_WB of the robot's bodies (in the plant's body order; with ``with_tool``, the tool
    frame last) every ``period`` seconds of a joint path: ``(times (F,), X (F, n, 4, 4))``."""
    plant = scene.plant
    context = plant.CreateDefaultContext()
    frames = [plant.get_body(index).body_frame() for index in plant.GetBodyIndices(scene.robot)]
    frames += [scene.tool_frame] if with_tool else []
    times = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    if len(times) != len(q):
        raise ValueError(f"times and q must have the same length, got {len(times)} and {len(q)}")
    stride = max(1, int(round(period / max(float(np.median(np.diff(times))), 1e-9)))) if len(times) > 1 else 1
    poses = []
    for q_sample in q[::stride]:
        plant.SetPositions(context, scene.robot, q_sample)
        poses.append([frame.CalcPoseInWorld(context).GetAsMatrix4() for frame in frames])
    return times[::stride], np.asarray(poses).reshape(-1, len(frames), 4, 4)


@dataclass
class ArmMesh:
    """One visual mesh of the arm, in its body's frame: ``vertices`` (V, 3) m, ``triangles`` (T, 3),
    ``rgba`` (4,) in [0, 1]; ``body`` indexes the robot's bodies in the plant's order."""

    body: int
    vertices: np.ndarray
    triangles: np.ndarray
    rgba: np.ndarray


def arm_meshes(scene) -> list:
    """The arm's visual (illustration) meshes, read from their OBJ files, in body frames.

    Primitive shapes (the light model's cylinders, the tool pointer) are left out: the recording
    draws the arm as a chain as well."""
    if scene.scene_graph is None:
        return []
    plant, inspector = scene.plant, scene.scene_graph.model_inspector()
    meshes = []
    for k, index in enumerate(plant.GetBodyIndices(scene.robot)):
        for geometry in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(index), Role.kIllustration):
            shape = inspector.GetShape(geometry)
            if not isinstance(shape, Mesh) or pathlib.Path(shape.source().path()).suffix.lower() != ".obj":
                continue
            surface = ReadObjToTriangleSurfaceMesh(shape.source().path(), shape.scale())
            X_BG = inspector.GetPoseInFrame(geometry).GetAsMatrix4()
            vertices = np.asarray([surface.vertex(i) for i in range(surface.num_vertices())]) @ X_BG[:3, :3].T \
                + X_BG[:3, 3]
            triangles = np.asarray([surface.element(i).vertex(j) for i in range(surface.num_triangles())
                                    for j in range(3)], dtype=np.uint32).reshape(-1, 3)
            properties = inspector.GetIllustrationProperties(geometry)
            colour = np.full(4, 0.7)
            if properties is not None and properties.HasProperty("phong", "diffuse"):
                rgba = properties.GetProperty("phong", "diffuse")
                colour = np.array([rgba.r(), rgba.g(), rgba.b(), rgba.a()])
            meshes.append(ArmMesh(body=k, vertices=vertices, triangles=triangles, rgba=colour))
    return meshes


def velocity_slice_rgb(values: np.ndarray) -> np.ndarray:
    """Colour a (n, m) array in [0, 1] with matplotlib's viridis; returns uint8 (n, m, 3)."""
    from matplotlib import colormaps  # lazy: matplotlib is heavy; only the rerun recording's map slice needs it

    rgba = colormaps["viridis"](np.clip(values, 0.0, 1.0))
    return (255 * rgba[..., :3]).astype(np.uint8)


@dataclass
class Playback:
    """What a recording shows (W frame, metres, seconds).

    Attributes:
        grid: the planner's Grid. velocity_map: F (``grid.shape``). obstacles: bool ``grid.shape``.
        demonstrations_W: list of (N_i, 3). planned_path_W: (M, 3) the plan that reached the goal.
        rejected_paths_W, stopped_paths_W: plans the check rejected, plans stopped while running.
        times: (K,) s. tool_W: (K, 3) executed tool. q, q_desired: (K, nq) joints.
        goal_W: (3,). start_W: (3,) where the tool started (None: the executed path's first point).
        arm_times, arm_points_W: (F,), (F, n, 3) the arm as a chain.
        arm_meshes: the arm's visual meshes (:class:`ArmMesh`, body frames); arm_poses_W: (F, nb, 4, 4)
            the poses of the robot's bodies at ``arm_times``.
        planned_orientations_W: (M, 4) the plan's tool orientations (unit quaternions w, x, y,
            z), None when the tool was held. tool_orientations_W: (K, 4) the executed ones.
        perceived_W: ``(time, centres)`` each time the station's cameras saw new cells: s, and
            (n, 3) the centres of the cells first seen then (empty when it did not perceive).
    """

    grid: object
    velocity_map: np.ndarray
    obstacles: np.ndarray
    demonstrations_W: list
    planned_path_W: np.ndarray
    times: np.ndarray
    tool_W: np.ndarray
    q: np.ndarray
    q_desired: np.ndarray
    goal_W: np.ndarray
    arm_times: np.ndarray
    arm_points_W: np.ndarray
    rejected_paths_W: list = field(default_factory=list)
    stopped_paths_W: list = field(default_factory=list)
    planned_orientations_W: np.ndarray | None = None
    tool_orientations_W: np.ndarray | None = None
    start_W: np.ndarray | None = None
    arm_meshes: list = field(default_factory=list)
    arm_poses_W: np.ndarray | None = None
    perceived_W: list = field(default_factory=list)


def playback_of(run, learner, demonstrations_W) -> Playback:
    """The :class:`Playback` of a :class:`~fml_drake.systems.runs.pipeline.MotionRun` (its last plan, the
    check's rejections, the stopped plans, the logged motion every 10 ms)."""
    execution = run.execution
    stride = slice(None, None, 10)
    rejected = [m.waypoints for m in run.plans
                if run.verdict(m.id) is not None and run.verdict(m.id).code is not CheckCode.FREE]
    stopped = [m.waypoints for m in run.plans if m.released_at is not None and m is not run.final_plan]
    scene = run.station.workcell.scene
    arm_times, poses = arm_poses(scene, execution.times, execution.q, with_tool=True)
    arm_points = poses[..., :3, 3]
    final = run.final_plan
    return Playback(
        grid=learner.grid, velocity_map=np.asarray(learner.velocity_map), obstacles=np.asarray(learner.obstacles),
        demonstrations_W=list(demonstrations_W), planned_path_W=final.waypoints if final is not None else np.zeros((0, 3)),
        times=execution.times[stride], tool_W=execution.tool_W[stride], q=execution.q[stride],
        q_desired=execution.q_desired[stride], goal_W=np.asarray(run.goal), arm_times=arm_times,
        arm_points_W=arm_points, rejected_paths_W=rejected, stopped_paths_W=stopped,
        planned_orientations_W=None if final is None else final.orientations,
        tool_orientations_W=None if final is None or final.orientations is None or execution.tool_orientations_W is None
        else execution.tool_orientations_W[stride],
        start_W=np.asarray(execution.tool_W[0], dtype=float),
        arm_meshes=arm_meshes(scene), arm_poses_W=poses[:, :-1], perceived_W=perceived_cells(run),
    )


def perceived_cells(run) -> list:
    """``(time, centres (n, 3))`` of each growth of what a run's cameras saw (see :class:`Playback`)."""
    perceived = getattr(run, "perceived", None)
    if perceived is None:
        return []
    grid = run.station.workcell.grid
    return [(float(t), grid.centres_of(cells)) for t, cells in perceived.changes]


def _start(playback: Playback) -> np.ndarray | None:
    if playback.start_W is not None:
        return np.asarray(playback.start_W, dtype=float)
    for path in (playback.tool_W, playback.planned_path_W):
        if len(path):
            return np.asarray(path[0], dtype=float)
    return None


def _groups(playback: Playback):
    """(style key, meshcat name, path) of every path drawn, in drawing order."""
    yield from (("demonstrations", f"demonstration_{i}", d) for i, d in enumerate(playback.demonstrations_W))
    yield from (("rejected", f"rejected_plan_{i}", d) for i, d in enumerate(playback.rejected_paths_W))
    yield from (("stopped", f"stopped_plan_{i}", d) for i, d in enumerate(playback.stopped_paths_W))
    if len(playback.planned_path_W):
        yield "planned", "planned_path", playback.planned_path_W


def legend_entries(playback: Playback) -> list:
    """The legend's ``(style key, kind)`` entries for what the playback draws."""
    drawn = []
    for key, _, _ in _groups(playback):
        if (key, "line") not in drawn:
            drawn.append((key, "line"))
    if _start(playback) is not None:
        drawn.append(("start", "dot"))
    if playback.perceived_W:
        drawn.append(("perceived", "dot"))
    return drawn + [("goal", "dot")]


def draw_paths(meshcat, playback: Playback) -> None:
    """Static marks in meshcat: every path as a tube in its :data:`fml_drake.style.COLOURS` colour
    (the planned one thickest, drawn last), start and goal spheres, and the planned tool frames.
    The executed tool path is the animated arm's own (it keeps within a millimetre of the plan);
    the rerun recording draws it as a line."""
    for key, name, path in _groups(playback):
        mesh = tube_mesh(path, TUBE_RADII[key])
        if mesh is not None:
            meshcat.SetTriangleMesh(f"paths/{name}", *mesh, Rgba(*rgb01(key), 1.0))
    for key, point in (("start", _start(playback)), ("goal", playback.goal_W)):
        if point is not None:
            meshcat.SetObject(f"markers/{key}", Sphere(MARKER_RADIUS), Rgba(*rgb01(key), 1.0))
            meshcat.SetTransform(f"markers/{key}", RigidTransform(np.asarray(point, dtype=float)))
    if playback.planned_orientations_W is not None:
        origins, axes = tool_axes(playback.planned_path_W, playback.planned_orientations_W)
        for name, axis, rgb in zip("xyz", axes, AXIS_RGB):
            meshcat.SetLineSegments(f"paths/planned_tool_frames/{name}", origins.T, (origins + axis).T, 2.0,
                                    Rgba(*(np.asarray(rgb) / 255.0), 1.0))


def _sight_blocked(eye, marker, chain, *, radius: float = LINK_RADIUS, keep_clear: float = 0.0) -> bool:
    """Whether the arm drawn as the chain of joint origins ``chain`` ((n, 3), W), links
    ``radius`` m thick, crosses the line of sight from ``eye`` to ``marker`` (the last
    ``keep_clear`` m before the marker left out)."""
    sight = np.asarray(marker, dtype=float) - eye
    length = float(np.linalg.norm(sight))
    if length <= keep_clear or len(chain) < 2:
        return False
    ray = eye + np.linspace(0.0, 1.0 - keep_clear / length, 64)[:, None] * sight  # points along the sight
    a, b = chain[:-1], chain[1:]
    ab = b - a
    lengths2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    along = np.clip(np.einsum("kij,ij->ki", ray[:, None, :] - a[None], ab) / lengths2, 0.0, 1.0)
    nearest = a[None] + along[..., None] * ab[None]
    return bool(np.min(np.linalg.norm(ray[:, None, :] - nearest, axis=-1)) < radius)


def best_view(points, *, elevations=(25.0, 40.0), azimuth_step: float = 30.0, fov_deg: float = CAMERA_FOV_DEG,
              aspect: float = CAMERA_ASPECT, towards=None, markers=(), chain=None):
    """The view of ``points`` that fills most of the frame: :func:`frame_view` from every
    azimuth ``azimuth_step`` degrees apart at each elevation, the one whose points' extent on
    screen covers the largest share of the frame (the default view of
    :func:`fml_drake.style.view_direction` wins ties within 5 %). With ``towards`` (a horizontal
    direction), only eyes on that side of the scene are tried (all if none is). Views in which the arm's
    ``chain`` (its joint origins at the end of the motion, (n, 3)) hides one of ``markers``
    (the start, the goal) are left out while any view sees them all. Returns
    ``(eye, target)``."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    half_height = np.tan(np.radians(fov_deg) / 2)

    def covered(eye, target):
        forward = (target - eye) / np.linalg.norm(target - eye)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        relative = points - eye
        depth = relative @ forward
        x, y = relative @ right / depth, relative @ up / depth
        return float(np.ptp(x) * np.ptp(y) / (4 * half_height ** 2 * aspect))

    def allowed(direction):
        return towards is None or float(np.dot(direction[:2], np.asarray(towards, dtype=float)[:2])) > 0.0

    candidates = [view_direction_at(e, a) for e in elevations
                  for a in VIEW_AZIMUTH_DEG + np.arange(0.0, 360.0, azimuth_step)]
    candidates = [d for d in candidates if allowed(d)] or candidates
    chain = np.zeros((0, 3)) if chain is None else np.asarray(chain, dtype=float).reshape(-1, 3)

    def sees_markers(view):
        return not any(_sight_blocked(view[0], m, chain) for m in markers)

    views = [frame_view(points, d, fov_deg=fov_deg, aspect=aspect) for d in candidates]
    default = (frame_view(points, view_direction_at(), fov_deg=fov_deg, aspect=aspect)
               if allowed(view_direction_at()) else None)
    unblocked = [v for v in views if sees_markers(v)]
    if unblocked:
        views = unblocked
        default = default if default is not None and sees_markers(default) else None
    best, best_share = None, -1.0
    if default is not None:
        best, best_share = default, covered(*default) * 1.05
    for view in views:
        share = covered(*view)
        if share > best_share:
            best, best_share = view, share
    return best


def _view(playback: Playback, direction=None):
    """``(eye, target)`` of the playback: framed from ``direction``, or the :func:`best_view`."""
    points = scene_points(playback)
    if direction is not None:
        return frame_view(points, direction)
    # look from beyond the goal, away from the arm's base: the arm stands behind the paths, not before them
    arm = np.asarray(playback.arm_points_W).reshape(-1, 3)
    towards = None
    if len(arm):
        towards = np.asarray(playback.goal_W, dtype=float) - arm[0]
        towards[2] = 0.0
        towards = towards if np.linalg.norm(towards) > 1e-6 else None
    # the start: the goal is where the tool ends, drawn round it from every side
    markers = [m for m in (_start(playback),) if m is not None]
    chain = np.asarray(playback.arm_points_W)[-1] if len(arm) else None  # the arm at the end of the motion
    return best_view(points, towards=towards, markers=markers, chain=chain)


def set_view(meshcat, playback: Playback, direction=None) -> tuple:
    """The playback's camera framed on the scene (:func:`frame_view` of :func:`scene_points`,
    looking along ``-direction``, default the :func:`best_view`), on a plain white background
    without meshcat's grid and axes; returns ``(eye, target)``."""
    eye, target = _view(playback, direction)
    meshcat.SetCamera(Meshcat.PerspectiveCamera(fov=CAMERA_FOV_DEG, aspect=CAMERA_ASPECT, near=0.01, far=100.0))
    meshcat.SetCameraPose(eye, target)
    meshcat.SetProperty("/Background/<object>", "top_color", [1.0, 1.0, 1.0])
    meshcat.SetProperty("/Background/<object>", "bottom_color", [1.0, 1.0, 1.0])
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    return eye, target


def write_playback(out, stem: str, playback: Playback, *, meshcat=None, rrd: bool = True,
                   application_id: str = "fml_drake_loop", title: str | None = None, view_direction=None) -> dict:
    """Write ``<stem>.html`` (if ``meshcat`` holds the recording) and ``<stem>.rrd``; returns their paths.

    Both open framed on the scene (:func:`frame_view` looking along ``-view_direction``, default the
    :func:`best_view`); the HTML page carries ``title`` and a legend of its marks."""
    out = pathlib.Path(out)
    title = application_id.replace("_", " ") if title is None else title
    files = {}
    if meshcat is not None:
        draw_paths(meshcat, playback)
        set_view(meshcat, playback, view_direction)
        files["html"] = str(save_meshcat_html(meshcat, out / f"{stem}.html", title=title,
                                              legend=legend_html(title, legend_entries(playback))))
    if rrd:
        files["rrd"] = str(write_rerun_recording(out / f"{stem}.rrd", playback, application_id=application_id,
                                                 view_direction=view_direction))
    return files


def rerun_blueprint(playback: Playback, view_direction=None):
    """The recording's layout: the 3-D view of ``world`` framed on the scene (the eye as in the
    HTML playback), beside the joint curves over time (``joints``) above the velocity map's slice."""
    import rerun.blueprint as rrb  # lazy: rerun loads pyarrow; only writing a recording needs it

    eye, target = _view(playback, view_direction)
    scene = rrb.Spatial3DView(origin="world", name="scene (m)",
                              eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=[0.0, 0.0, 1.0]))
    joints = rrb.TimeSeriesView(origin="joints", name="joints (rad): q and q_desired")
    speed = rrb.Spatial2DView(origin="velocity_map", name="F on the slice through the goal")
    return rrb.Blueprint(rrb.Horizontal(scene, rrb.Vertical(joints, speed, row_shares=[2, 1]), column_shares=[3, 2]),
                         collapse_panels=True)


def write_rerun_recording(path, playback: Playback, *, application_id: str = "fml_drake_loop",
                          view_direction=None) -> pathlib.Path:
    """Write a :class:`Playback` to a rerun ``.rrd`` file (see the module docstring for its layout),
    with :func:`rerun_blueprint` as its default layout."""
    import rerun as rr  # lazy: rerun loads pyarrow; only writing a recording needs it

    path = pathlib.Path(path)
    recording = rr.RecordingStream(application_id, recording_id=f"{application_id}-{path.stem}")
    recording.save(str(path), default_blueprint=rerun_blueprint(playback, view_direction))
    recording.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_paths(rr, recording, playback)
    _log_obstacles_and_map(rr, recording, playback)
    _log_perceived(rr, recording, playback)
    _log_motion(rr, recording, playback)
    if playback.planned_orientations_W is not None:
        _log_tool_frames(rr, recording, playback)
    recording.flush()
    recording.disconnect()
    return path


def _log_paths(rr, recording, playback: Playback) -> None:
    for i, demo in enumerate(playback.demonstrations_W):
        recording.log(f"world/demonstrations/{i}", rr.LineStrips3D([np.asarray(demo)], colors=[COLOURS["demonstrations"]],
                                                                   radii=0.002), static=True)
    for group, paths, key in (("rejected_plans", playback.rejected_paths_W, "rejected"),
                              ("stopped_plans", playback.stopped_paths_W, "stopped")):
        for i, path in enumerate(paths):
            recording.log(f"world/{group}/{i}", rr.LineStrips3D([np.asarray(path)], colors=[COLOURS[key]], radii=0.002),
                          static=True)
    recording.log("world/planned_path", rr.LineStrips3D([np.asarray(playback.planned_path_W)],
                                                        colors=[COLOURS["planned"]], radii=0.003), static=True)
    recording.log("world/executed_tool", rr.LineStrips3D([np.asarray(playback.tool_W)], colors=[COLOURS["executed"]],
                                                         radii=0.0015), static=True)
    recording.log("world/goal", rr.Points3D([np.asarray(playback.goal_W)], colors=[COLOURS["goal"]], radii=MARKER_RADIUS,
                                            labels=["goal"]), static=True)
    start = _start(playback)
    if start is not None:
        recording.log("world/start", rr.Points3D([start], colors=[COLOURS["start"]], radii=MARKER_RADIUS,
                                                 labels=["start"]), static=True)


def _log_obstacles_and_map(rr, recording, playback: Playback) -> None:
    grid = playback.grid
    if np.any(playback.obstacles):
        cells = np.argwhere(playback.obstacles)
        stride = max(1, len(cells) // 40000)
        centres = grid.lower + (cells[::stride] + 0.5) * grid.resolution
        recording.log("world/obstacles", rr.Points3D(centres, colors=[(120, 120, 120)], radii=0.3 * grid.resolution),
                      static=True)
    # velocity map slice through the goal's height
    k = int(grid.cell_of(playback.goal_W)[0][2])
    rgb = velocity_slice_rgb(np.asarray(playback.velocity_map)[:, :, k])
    # image rows run along y (top = largest y), columns along x
    recording.log("velocity_map/slice", rr.Image(np.ascontiguousarray(np.flipud(rgb.transpose(1, 0, 2)))), static=True)
    X, Y = np.meshgrid(grid.axes()[0], grid.axes()[1], indexing="ij")
    z = grid.lower[2] + (k + 0.5) * grid.resolution
    points = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    recording.log("world/velocity_map_slice", rr.Points3D(points, colors=rgb.reshape(-1, 3), radii=0.45 * grid.resolution),
                  static=True)


def _log_perceived(rr, recording, playback: Playback) -> None:
    """``world/perceived``: every cell the cameras have seen so far, from the time each was first seen."""
    if not playback.perceived_W:
        return
    times = np.array([t for t, _ in playback.perceived_W])
    seen, positions, lengths = np.zeros((0, 3)), [], []
    for _, centres in playback.perceived_W:
        seen = np.vstack([seen, centres])
        positions.append(seen)
        lengths.append(len(seen))
    columns = rr.Points3D.columns(positions=np.vstack(positions)).partition(lengths)
    recording.send_columns("world/perceived", indexes=[rr.TimeColumn("time", duration=times)], columns=columns)
    recording.log("world/perceived", rr.Points3D.from_fields(colors=[COLOURS["perceived"]],
                                                             radii=0.5 * playback.grid.resolution), static=True)


def _log_tool_frames(rr, recording, playback: Playback) -> None:
    origins, axes = tool_axes(playback.planned_path_W, playback.planned_orientations_W)
    colours = np.repeat(np.asarray(AXIS_RGB), len(origins), axis=0)
    recording.log("world/planned_tool_frames", rr.Arrows3D(origins=np.tile(origins, (3, 1)),
                                                           vectors=np.concatenate(list(axes)), colors=colours),
                  static=True)
    recording.log("world/tool_frame/axes", rr.Arrows3D(vectors=FRAME_LENGTH * np.eye(3), colors=np.asarray(AXIS_RGB)),
                  static=True)
    times = np.asarray(playback.times, dtype=float)
    xyzw = np.roll(np.asarray(playback.tool_orientations_W), -1, axis=1)
    recording.send_columns("world/tool_frame", indexes=[rr.TimeColumn("time", duration=times)],
                           columns=rr.Transform3D.columns(translation=np.asarray(playback.tool_W), quaternion=xyzw))


def _log_motion(rr, recording, playback: Playback) -> None:
    times = np.asarray(playback.times, dtype=float)
    recording.send_columns("world/tool", indexes=[rr.TimeColumn("time", duration=times)],
                           columns=rr.Points3D.columns(positions=np.asarray(playback.tool_W)).partition([1] * len(times)))
    for j in range(playback.q.shape[1]):
        for name, values in ((f"joints/q{j}", playback.q), (f"joints/q{j}_desired", playback.q_desired)):
            recording.send_columns(name, indexes=[rr.TimeColumn("time", duration=times)],
                                   columns=rr.Scalars.columns(scalars=np.asarray(values)[:, j]))
    for t, points in zip(np.asarray(playback.arm_times, dtype=float), np.asarray(playback.arm_points_W)):
        recording.set_time("time", duration=float(t))
        recording.log("world/arm", rr.LineStrips3D([points], colors=[(90, 90, 200)], radii=0.012))
    _log_arm_meshes(rr, recording, playback)


def _log_arm_meshes(rr, recording, playback: Playback) -> None:
    """The arm's meshes under ``world/arm_meshes/body_<k>``, each body moved at ``arm_times``."""
    if not playback.arm_meshes or playback.arm_poses_W is None:
        return
    poses = np.asarray(playback.arm_poses_W)
    times = np.asarray(playback.arm_times, dtype=float)
    for i, mesh in enumerate(playback.arm_meshes):
        recording.log(f"world/arm_meshes/body_{mesh.body}/mesh_{i}",
                      rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                                albedo_factor=np.asarray(mesh.rgba, dtype=float)), static=True)
    for body in sorted({mesh.body for mesh in playback.arm_meshes}):
        xyzw = Rotation.from_matrix(poses[:, body, :3, :3]).as_quat()
        recording.send_columns(f"world/arm_meshes/body_{body}", indexes=[rr.TimeColumn("time", duration=times)],
                               columns=rr.Transform3D.columns(translation=poses[:, body, :3, 3], quaternion=xyzw))
