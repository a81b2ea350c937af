"""Cost and accuracy of the perceived occupancy (fml_drake.systems.perception), printed as tables.

1. **Time per frame and camera** in the scene ``box_appears_mid_motion`` (the default scene's table
   and demonstrations, and its late post present, so the cameras see it), the arm moving
   through ``--frames`` poses near home so that every frame renders anew: milliseconds of the
   render (depth image, label image), the point cloud (``DepthImageToPointCloud``), the
   self-filter (finite, label not the arm's or the table's, inside the grid), the voxels (cells,
   support fill, 1 cm dilation, mask) and the map update (``FastMarchingLearner.add_obstacles``
   of that mask, on a learner of the scene: its workcell's grid and taught obstacles, the task's
   via-point polylines as demonstrations). Medians and 95th percentiles over the frames. The
   first map update (the obstacle first seen) is timed apart, on fresh copies of the learner;
   the frames after it add what the new viewpoint adds.
2. **Perceived against true occupancy** on every shipped scene, all ``late_*`` obstacles present,
   the arm at home: every model but the arm and the support (``table``, ``pedestal``) is an
   obstacle to perceive; its true cells are ``fml_drake.obstacles.occupancy`` of its shapes (as
   the planner's map has them). Cells missed and invented per camera setup (each default camera
   alone, both).

Run (the figures in docs/perception.md)::

    python3 benchmarks/bench_perception.py            # 640 x 480, 30 frames
    python3 benchmarks/bench_perception.py --frames 60 --width 320 --height 240
    python3 benchmarks/bench_perception.py --skip-accuracy --robot ur3_cylinders   # the arm without meshes
"""

from __future__ import annotations

import argparse
import copy
import importlib.metadata
import os
import platform
import time

import numpy as np

TIMING_SCENARIO = "box_appears_mid_motion"
SUPPORT_MODELS = ("table", "pedestal")  # known: what the obstacles stand on
SUPPORT_HEIGHT = 0.80  # m, the table top (and the pedestal's)
AWAY = 0.03  # m, an invented cell farther than this from every true cell is counted apart


def perception_diagram(scenario, width: int, height: int, known, robot: str | None = None):
    """The scene with every late obstacle, seen by the default cameras; ``robot`` names another
    arm description to render (e.g. ``ur3_cylinders``: the render's cost without the meshes)."""
    from fml_drake.systems.perception import OccupancyParams, default_camera_configs
    from fml_drake.systems.perception.diagram import make_perception_diagram
    from fml_drake.systems.scenario.schema import load_robot
    from fml_drake.systems.scenario.scene import scene_directives, with_robot_file

    directives, arm = scene_directives(scenario), scenario.robot
    if robot is not None:
        arm = load_robot(robot)
        directives = with_robot_file(directives, arm.model, arm)
    return make_perception_diagram(directives, robot=arm, configs=default_camera_configs(width=width, height=height),
                                   known=known, params=OccupancyParams(support_height=SUPPORT_HEIGHT))


def scene_learner(workcell):
    """A learner of the scene: its grid, its obstacles as taught, the via-point polylines learned."""
    from fml_drake.learning import FastMarchingLearner

    demonstrations = [np.asarray(demo.via_points, dtype=float) for demo in workcell.scenario.task.demonstrations]
    return FastMarchingLearner(workcell.grid, workcell.scenario.learner, obstacles=workcell.taught_occupancy).learn(
        demonstrations)


def arm_poses(q_home: np.ndarray, frames: int) -> np.ndarray:
    """(frames, nq) poses swinging the shoulder, upper arm and elbow round home (each frame new)."""
    phase = 2 * np.pi * np.arange(frames)[:, None] / frames
    swing = np.zeros((frames, len(q_home)))
    swing[:, :3] = 0.35 * np.sin(phase + np.array([0.0, 1.0, 2.0]))
    return q_home + swing


def _ms(start: float) -> float:
    return 1e3 * (time.perf_counter() - start)


def time_frames(args) -> dict:
    """{row: [ms per frame]} of every step, per camera and for both cameras together."""
    from fml_drake.systems.perception import cells_mask, dilate_cells, fill_down, select_points, voxel_cells
    from fml_drake.systems.scenario.schema import late_model_names, load_scenario
    from fml_drake.systems.station.diagram import make_workcell

    scenario = load_scenario(TIMING_SCENARIO)
    workcell = make_workcell(scenario)
    known = [name for name in workcell.scene.obstacle_models if name not in late_model_names(scenario)]
    seen = perception_diagram(scenario, args.width, args.height, known, robot=args.robot)
    grid, params = seen.grid, seen.occupancy.params
    context = seen.diagram.CreateDefaultContext()
    cameras = [rig.name for rig in seen.rigs]
    for name in cameras:  # the first render of a camera sets VTK up (~1 s): not a frame's cost
        seen.images(context, name)
    base = scene_learner(workcell)
    learners = {name: copy.deepcopy(base) for name in cameras + ["both"]}
    times: dict = {}

    def record(row, value):
        times.setdefault(row, []).append(value)

    first_masks = {}
    for q in arm_poses(workcell.scene.q_home, args.frames):
        seen.set_arm(context, q)
        kept = {}
        for name in cameras:
            sensor = seen.rig(name).sensor
            sensor_context = sensor.GetMyContextFromRoot(context)
            start = time.perf_counter()
            sensor.depth_image_32F_output_port().Eval(sensor_context)
            record((name, "render depth"), _ms(start))
            start = time.perf_counter()
            labels = sensor.label_image_output_port().Eval(sensor_context)
            record((name, "render label"), _ms(start))
            start = time.perf_counter()
            points = seen.points(context, name)
            record((name, "point cloud"), _ms(start))
            start = time.perf_counter()
            kept[name] = select_points(points, labels, grid, seen.ignore_labels)
            record((name, "self-filter"), _ms(start))
            start = time.perf_counter()
            mask = cells_mask(dilate_cells(fill_down(voxel_cells(kept[name], grid), grid, params.support_height),
                                           grid, params.dilation), grid)
            record((name, "voxels"), _ms(start))
            first_masks.setdefault(name, mask)
            start = time.perf_counter()
            learners[name].add_obstacles(mask)
            record((name, "map update"), _ms(start))
        start = time.perf_counter()
        mask = cells_mask(dilate_cells(fill_down(voxel_cells(np.vstack(list(kept.values())), grid), grid,
                                                 params.support_height), grid, params.dilation), grid)
        record(("both", "voxels"), _ms(start))
        first_masks.setdefault("both", mask)
        start = time.perf_counter()
        learners["both"].add_obstacles(mask)
        record(("both", "map update"), _ms(start))
    for name, mask in first_masks.items():
        for _ in range(args.first_sight_repeats):
            learner = copy.deepcopy(base)
            start = time.perf_counter()
            learner.add_obstacles(mask)
            record((name, "map update, first sight"), _ms(start))
    steps = ("render depth", "render label", "point cloud", "self-filter", "voxels", "map update")
    for name in cameras:
        times[(name, "total (map update after first sight)")] = list(np.sum([times[(name, s)] for s in steps], axis=0))
    seeing = [times[(name, s)] for name in cameras for s in steps[:4]]
    times[("both", "total (map update after first sight)")] = list(
        np.sum(seeing + [times[("both", "voxels")], times[("both", "map update")]], axis=0))
    return times


def accuracy(args) -> list:
    """Rows (scene, obstacles, dilation, setup, OccupancyErrors) on every shipped scene."""
    from fml_drake.models import scenario_names
    from fml_drake.systems.perception import OccupancyParams, compare_occupancy, occupancy_from_views
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import scene_directives

    rows = []
    for name in scenario_names() if not args.scenarios else args.scenarios:
        scenario = load_scenario(name)
        added = [d.add_model.name for d in scene_directives(scenario).directives
                 if d.add_model is not None and d.add_model.name != scenario.robot.name]
        support = [m for m in added if m in SUPPORT_MODELS]
        models = [m for m in added if m not in SUPPORT_MODELS]
        seen = perception_diagram(scenario, args.width, args.height, known=support)
        truth = seen.true_occupancy(models)
        context = seen.diagram.CreateDefaultContext()
        cameras = [rig.name for rig in seen.rigs]
        for setup, names in [(camera, [camera]) for camera in cameras] + [("both", cameras)]:
            views = seen.views(context, names)
            for dilation in (0.01, 0.0):
                params = OccupancyParams(dilation=dilation, support_height=SUPPORT_HEIGHT)
                mask = occupancy_from_views(seen.grid, views, seen.ignore_labels, params)
                rows.append((name, ", ".join(models) or "-", dilation, setup,
                             compare_occupancy(mask, truth, seen.grid, away=AWAY)))
    return rows


def _percentile(values, q) -> float:
    return float(np.percentile(np.asarray(values), q))


def print_times(times: dict, args) -> None:
    arm = f", arm {args.robot}" if args.robot else ""
    print(f"\nTime per frame, {args.width} x {args.height}, {args.frames} frames, scene {TIMING_SCENARIO}{arm} "
          f"(ms: median / 95th percentile)")
    print(f"| camera | step | median | p95 |\n|---|---|---:|---:|")
    for (camera, step), values in times.items():
        print(f"| {camera} | {step} | {np.median(values):.1f} | {_percentile(values, 95):.1f} |")


def print_accuracy(rows) -> None:
    print(f"\nPerceived against true occupancy (arm at home, every late obstacle present; cells of 1 cm; "
          f"'away': invented cells > {AWAY * 100:.0f} cm from every true cell)")
    print("| scene | obstacles | dilation | cameras | true | perceived | missed | missed % | invented | away |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for scene, models, dilation, setup, e in rows:
        print(f"| {scene} | {models} | {dilation * 100:.0f} cm | {setup} | {e.true} | {e.perceived} | {e.missed} | "
              f"{100 * e.missed_fraction:.1f} | {e.invented} | {e.invented_away} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--first-sight-repeats", type=int, default=10, help="fresh learners timed for the first update")
    parser.add_argument("--scenarios", nargs="*", default=None, help="shipped scenes to score (default: all)")
    parser.add_argument("--robot", default=None,
                        help="arm description rendered in the timing (default: the scene's; ur3_cylinders: no meshes)")
    parser.add_argument("--skip-timing", action="store_true")
    parser.add_argument("--skip-accuracy", action="store_true")
    args = parser.parse_args(argv)
    print(f"Python {platform.python_version()}, Drake {importlib.metadata.version('drake')}, {platform.machine()}, "
          f"{os.cpu_count()} cores")
    if not args.skip_timing:
        print_times(time_frames(args), args)
    if not args.skip_accuracy:
        print_accuracy(accuracy(args))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
