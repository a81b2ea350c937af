"""Playback files: a self-contained meshcat HTML animation and a rerun ``.rrd`` recording.

Nothing here opens a browser or a viewer: meshcat serves on localhost only while it runs and
its recording is written out with ``StaticHtml()``; rerun writes straight to a file
(``spawn=False``).

The ``.rrd`` holds (entity paths):

- ``world/demonstrations/<i>``: the taught tool paths (line strips, W frame);
- ``world/obstacles``: the obstacle cells as points (subsampled for size);
- ``world/velocity_map_slice``: F on the horizontal slice through the goal, as coloured points,
  and ``velocity_map/slice`` the same slice as an image;
- ``world/planned_path`` and every rejected plan under ``world/rejected_plans/<i>``;
- ``world/executed_tool``: the executed tool trace, also animated as ``world/tool`` over
  timeline ``time``;
- ``world/arm``: the arm as a chain of its joint origins, animated over ``time``;
- ``joints/q<i>`` and ``joints/q<i>_desired``: joint curves over timeline ``time``.
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["save_meshcat_html", "write_rerun_recording", "velocity_slice_rgb", "arm_chain"]


def save_meshcat_html(meshcat, path) -> pathlib.Path:
    """Write meshcat's current scene (and its published recording) as one HTML file."""
    path = pathlib.Path(path)
    path.write_text(meshcat.StaticHtml(), encoding="utf-8")
    return path


def arm_chain(scene, times, q, period: float = 0.05):
    """The arm drawn as a chain, for ``write_rerun_recording``'s ``arm_points_W``.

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


def write_rerun_recording(
    path,
    *,
    grid,
    velocity_map: np.ndarray,
    demonstrations_W,
    planned_path_W,
    executed_times,
    executed_tool_W,
    joint_times,
    q,
    q_desired=None,
    goal_W=None,
    obstacles=None,
    rejected_paths_W=(),
    arm_times=None,
    arm_points_W=None,
    application_id: str = "fml_drake_loop",
) -> pathlib.Path:
    """Write the loop's data to a rerun ``.rrd`` file (see the module docstring for its layout).

    Args:
        grid: the planner's Grid (W frame).
        velocity_map: F, array of ``grid.shape``.
        demonstrations_W: list of (N_i, 3) paths in W.
        planned_path_W: (M, 3) executed plan's path.
        executed_times, executed_tool_W: (K,), (K, 3) the executed tool trace.
        joint_times, q: (K,), (K, 6) executed joints; ``q_desired`` (K, 6) optional.
        goal_W: (3,) goal.
        obstacles: bool array of ``grid.shape`` (optional).
        rejected_paths_W: plans that failed the whole-arm check.
        arm_times, arm_points_W: (F,), (F, n, 3) the arm's joint origins over time (optional).
    """
    import rerun as rr

    path = pathlib.Path(path)
    recording = rr.RecordingStream(application_id, recording_id=f"{application_id}-{path.stem}")
    recording.save(str(path))
    recording.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    colours = [(31, 119, 180), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194)]
    for i, demo in enumerate(demonstrations_W):
        recording.log(
            f"world/demonstrations/{i}",
            rr.LineStrips3D([np.asarray(demo)], colors=[colours[i % len(colours)]], radii=0.002),
            static=True,
        )
    for i, rejected in enumerate(rejected_paths_W):
        recording.log(f"world/rejected_plans/{i}", rr.LineStrips3D([np.asarray(rejected)], colors=[(214, 39, 40)], radii=0.002), static=True)
    recording.log("world/planned_path", rr.LineStrips3D([np.asarray(planned_path_W)], colors=[(255, 127, 14)], radii=0.003), static=True)
    recording.log("world/executed_tool", rr.LineStrips3D([np.asarray(executed_tool_W)], colors=[(23, 190, 207)], radii=0.0015), static=True)
    if goal_W is not None:
        recording.log("world/goal", rr.Points3D([np.asarray(goal_W)], colors=[(214, 39, 40)], radii=0.008), static=True)
    if obstacles is not None and np.any(obstacles):
        cells = np.argwhere(obstacles)
        stride = max(1, len(cells) // 40000)
        centres = grid.lower + (cells[::stride] + 0.5) * grid.resolution
        recording.log("world/obstacles", rr.Points3D(centres, colors=[(120, 120, 120)], radii=0.3 * grid.resolution), static=True)
    # velocity map slice through the goal's height (or the middle)
    k = int(grid.cell_of(goal_W)[0][2]) if goal_W is not None else grid.shape[2] // 2
    slice_values = np.asarray(velocity_map)[:, :, k]
    rgb = velocity_slice_rgb(slice_values)
    # image rows run along y (top = largest y), columns along x
    recording.log("velocity_map/slice", rr.Image(np.ascontiguousarray(np.flipud(rgb.transpose(1, 0, 2)))), static=True)
    xs, ys = grid.axes()[0], grid.axes()[1]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    z = grid.lower[2] + (k + 0.5) * grid.resolution
    points = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    recording.log(
        "world/velocity_map_slice",
        rr.Points3D(points, colors=rgb.reshape(-1, 3), radii=0.45 * grid.resolution),
        static=True,
    )
    # animated tool and joint curves
    executed_times = np.asarray(executed_times, dtype=float)
    recording.send_columns(
        "world/tool",
        indexes=[rr.TimeColumn("time", duration=executed_times)],
        columns=rr.Points3D.columns(positions=np.asarray(executed_tool_W)).partition([1] * len(executed_times)),
    )
    joint_times = np.asarray(joint_times, dtype=float)
    q = np.asarray(q)
    for j in range(q.shape[1]):
        recording.send_columns(f"joints/q{j}", indexes=[rr.TimeColumn("time", duration=joint_times)],
                               columns=rr.Scalars.columns(scalars=q[:, j]))
        if q_desired is not None:
            recording.send_columns(f"joints/q{j}_desired", indexes=[rr.TimeColumn("time", duration=joint_times)],
                                   columns=rr.Scalars.columns(scalars=np.asarray(q_desired)[:, j]))
    if arm_points_W is not None:
        for t, points in zip(np.asarray(arm_times, dtype=float), np.asarray(arm_points_W)):
            recording.set_time("time", duration=float(t))
            recording.log("world/arm", rr.LineStrips3D([points], colors=[(90, 90, 200)], radii=0.012))
    recording.flush()
    recording.disconnect()
    return path
