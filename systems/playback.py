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

The meshcat HTML shows the same planned tool frames as line segments (``paths/planned_tool_frames``).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Playback", "arm_chain", "playback_of", "save_meshcat_html", "tool_axes", "velocity_slice_rgb",
           "write_playback", "write_rerun_recording"]

DEMONSTRATION_RGBA = (0.12, 0.47, 0.71, 1.0)
PLAN_RGBA = (1.0, 0.5, 0.05, 1.0)
AXIS_RGB = ((214, 39, 40), (44, 160, 44), (31, 119, 180))  # tool x, y, z (the pointer)
FRAME_SPACING = 0.03  # m of path between drawn tool frames
FRAME_LENGTH = 0.025  # m, length of a drawn tool axis


def tool_axes(positions, orientations, *, spacing: float = FRAME_SPACING, length: float = FRAME_LENGTH):
    """Tool frames every ``spacing`` m along a path, for drawing.

    Args:
        positions: (m, 3) tool positions in W. orientations: (m, 4) R_WE as unit quaternions (w, x, y, z).

    Returns:
        ``(origins (k, 3), axes (3, k, 3))``: the frames' origins and, for x, y and z, the axis
        vectors (scaled to ``length``) in W.
    """
    from scipy.spatial.transform import Rotation

    from fml_drake.systems.experiments import resample_by_arc_length

    origins, quaternions = resample_by_arc_length(positions, spacing, np.asarray(orientations))
    matrices = Rotation.from_quat(quaternions, scalar_first=True).as_matrix()  # (k, 3, 3), columns the axes
    return origins, length * np.transpose(matrices, (2, 0, 1))


def save_meshcat_html(meshcat, path) -> pathlib.Path:
    """Write meshcat's current scene (and its published recording) as one HTML file."""
    path = pathlib.Path(path)
    path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return path


def arm_chain(scene, times, q, period: float = 0.05):
    """The arm drawn as a chain, for the recording's ``world/arm``.

    The origins of the robot's body frames (base to flange, in the plant's body order) and
    the tool tip, in W, for every ``period`` seconds of a joint path.

    Args:
        scene: the :class:`~fml_drake.systems.scene.Scene` of the plant the joints belong to.
        times: (K,) sample times, s.
        q: (K, nq) joint positions of ``scene.robot``.
        period: seconds between drawn frames (at least one sample apart).

    Returns:
        ``(times (F,), points (F, n, 3))``: the sampled times and, per time, the n chain points.
    """
    plant = scene.plant
    context = plant.CreateDefaultContext()
    bodies = [plant.get_body(index) for index in plant.GetBodyIndices(scene.robot)]
    frames = [body.body_frame() for body in bodies] + [scene.tool_frame]
    times = np.asarray(times, dtype=float)
    q = np.asarray(q, dtype=float)
    if len(times) != len(q):
        raise ValueError(f"times and q must have the same length, got {len(times)} and {len(q)}")
    stride = max(1, int(round(period / max(float(np.median(np.diff(times))), 1e-9)))) if len(times) > 1 else 1
    chain = []
    for q_sample in q[::stride]:
        plant.SetPositions(context, scene.robot, q_sample)
        chain.append([frame.CalcPoseInWorld(context).translation() for frame in frames])
    return times[::stride], np.asarray(chain).reshape(-1, len(frames), 3)


def velocity_slice_rgb(values: np.ndarray) -> np.ndarray:
    """Colour a (n, m) array in [0, 1] with matplotlib's viridis; returns uint8 (n, m, 3)."""
    from matplotlib import colormaps

    rgba = colormaps["viridis"](np.clip(values, 0.0, 1.0))
    return (255 * rgba[..., :3]).astype(np.uint8)


@dataclass
class Playback:
    """What a recording shows (W frame, metres, seconds).

    Attributes:
        grid: the planner's Grid. velocity_map: F (``grid.shape``). obstacles: bool ``grid.shape``.
        demonstrations_W: list of (N_i, 3). planned_path_W: (M, 3) the plan that reached the goal.
        rejected_paths_W, stopped_paths_W: plans the check rejected, plans stopped while running.
        times: (K,) s. tool_W: (K, 3) executed tool. q, q_desired: (K, 6) joints.
        goal_W: (3,). arm_times, arm_points_W: (F,), (F, n, 3) the arm as a chain.
        planned_orientations_W: (M, 4) the plan's tool orientations (unit quaternions w, x, y,
            z), None when the tool was held. tool_orientations_W: (K, 4) the executed ones.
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


def playback_of(run, learner, demonstrations_W) -> Playback:
    """The :class:`Playback` of a :class:`~fml_drake.systems.pipeline.MotionRun` (its last plan, the
    check's rejections, the stopped plans, the logged motion every 10 ms)."""
    from fml_drake.systems.check import CheckCode

    execution = run.execution
    stride = slice(None, None, 10)
    rejected = [m.waypoints for m in run.plans
                if run.verdict(m.id) is not None and run.verdict(m.id).code is not CheckCode.FREE]
    stopped = [m.waypoints for m in run.plans if m.released_at is not None and m is not run.final_plan]
    arm_times, arm_points = arm_chain(run.station.workcell.scene, execution.times, execution.q)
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
    )


def draw_paths(meshcat, playback: Playback) -> None:
    """Static lines in meshcat: the demonstrations and the plan that reached the goal."""
    from pydrake.geometry import Rgba

    for i, demo in enumerate(playback.demonstrations_W):
        meshcat.SetLine(f"paths/demonstration_{i}", np.asarray(demo, dtype=float).T, 2.0, Rgba(*DEMONSTRATION_RGBA))
    if len(playback.planned_path_W):
        meshcat.SetLine("paths/planned_path", np.asarray(playback.planned_path_W).T, 2.0, Rgba(*PLAN_RGBA))
    if playback.planned_orientations_W is not None:
        origins, axes = tool_axes(playback.planned_path_W, playback.planned_orientations_W)
        for name, axis, rgb in zip("xyz", axes, AXIS_RGB):
            meshcat.SetLineSegments(f"paths/planned_tool_frames/{name}", origins.T, (origins + axis).T, 2.0,
                                    Rgba(*(np.asarray(rgb) / 255.0), 1.0))


def write_playback(out, stem: str, playback: Playback, *, meshcat=None, rrd: bool = True,
                   application_id: str = "fml_drake_loop") -> dict:
    """Write ``<stem>.html`` (if ``meshcat`` holds the recording) and ``<stem>.rrd``; returns their paths."""
    out = pathlib.Path(out)
    files = {}
    if meshcat is not None:
        draw_paths(meshcat, playback)
        files["html"] = str(save_meshcat_html(meshcat, out / f"{stem}.html"))
    if rrd:
        files["rrd"] = str(write_rerun_recording(out / f"{stem}.rrd", playback, application_id=application_id))
    return files


def write_rerun_recording(path, playback: Playback, *, application_id: str = "fml_drake_loop") -> pathlib.Path:
    """Write a :class:`Playback` to a rerun ``.rrd`` file (see the module docstring for its layout)."""
    import rerun as rr

    path = pathlib.Path(path)
    recording = rr.RecordingStream(application_id, recording_id=f"{application_id}-{path.stem}")
    recording.save(str(path))
    recording.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_paths(rr, recording, playback)
    _log_obstacles_and_map(rr, recording, playback)
    _log_motion(rr, recording, playback)
    if playback.planned_orientations_W is not None:
        _log_tool_frames(rr, recording, playback)
    recording.flush()
    recording.disconnect()
    return path


def _log_paths(rr, recording, playback: Playback) -> None:
    colours = [(31, 119, 180), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194)]
    for i, demo in enumerate(playback.demonstrations_W):
        recording.log(f"world/demonstrations/{i}", rr.LineStrips3D([np.asarray(demo)], colors=[colours[i % len(colours)]],
                                                                   radii=0.002), static=True)
    for group, paths, colour in (("rejected_plans", playback.rejected_paths_W, (214, 39, 40)),
                                 ("stopped_plans", playback.stopped_paths_W, (188, 189, 34))):
        for i, path in enumerate(paths):
            recording.log(f"world/{group}/{i}", rr.LineStrips3D([np.asarray(path)], colors=[colour], radii=0.002),
                          static=True)
    recording.log("world/planned_path", rr.LineStrips3D([np.asarray(playback.planned_path_W)], colors=[(255, 127, 14)],
                                                        radii=0.003), static=True)
    recording.log("world/executed_tool", rr.LineStrips3D([np.asarray(playback.tool_W)], colors=[(23, 190, 207)],
                                                         radii=0.0015), static=True)
    recording.log("world/goal", rr.Points3D([np.asarray(playback.goal_W)], colors=[(214, 39, 40)], radii=0.008),
                  static=True)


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
