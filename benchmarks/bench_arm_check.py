"""Cost of the whole-arm check on the manufacturer's UR3 meshes against the DH cylinder model.

For each model, in the default scene: the time per configuration of
``CheckConfigsCollisionFree`` over random configurations near home, and the time per plan of
``check_joint_path`` on the default loop's joint path (its configurations and the edges between
them), as the station checks a plan. Medians of ``--repeats`` runs after one warm-up. Run::

    python3 benchmarks/bench_arm_check.py
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

MODELS = {"cylinders (ur3_cylinders.urdf)": "package://fml_drake_models/ur3_cylinders.urdf",
          "meshes (ur3.urdf)": "package://fml_drake_models/ur3.urdf"}


def checker_with(robot_file: str):
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives, with_robot_file

    return make_collision_checker(with_robot_file(scene_directives(load_scenario("default")), robot_file))


def a_plan(scene, samples: int) -> np.ndarray:
    """A joint path of ``samples`` configurations from home over the box (a plan's size)."""
    q_goal = scene.q_home + np.array([0.9, 0.35, -0.5, 0.2, 0.3, 0.0])
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return scene.q_home + s * (q_goal - scene.q_home) + 0.15 * np.sin(np.pi * s) * np.array([0, -1, 1, 0, 0, 0])


def median_time(function, repeats: int) -> float:
    function()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configurations", type=int, default=2000)
    parser.add_argument("--plan-samples", type=int, default=1100, help="configurations in the plan's joint path")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    from fml_drake.systems.check.whole_arm import check_joint_path

    rows = []
    for label, file in MODELS.items():
        checker, scene = checker_with(file)
        rng = np.random.default_rng(0)
        qs = list(scene.q_home + rng.uniform(-0.6, 0.6, size=(args.configurations, scene.plant.num_positions())))
        per_config = median_time(lambda: checker.CheckConfigsCollisionFree(qs), args.repeats) / len(qs)
        path = a_plan(scene, args.plan_samples)
        per_plan = median_time(lambda: check_joint_path(checker, path), args.repeats)
        inspector = checker.model().scene_graph().model_inspector()
        pieces = sum(len(inspector.GetGeometries(scene.plant.GetBodyFrameIdOrThrow(b), _proximity()))
                     for b in scene.plant.GetBodyIndices(scene.robot))
        rows.append((label, pieces, per_config * 1e6, per_plan * 1e3, check_joint_path(checker, path).collision_free))
    print(f"whole-arm check, default scene, medians of {args.repeats} ({args.configurations} configurations; "
          f"a {args.plan_samples}-configuration plan with its edges)")
    print(f"{'model':<32} {'pieces':>6} {'per config (us)':>16} {'per plan (ms)':>14} {'plan free':>9}")
    for label, pieces, per_config, per_plan, free in rows:
        print(f"{label:<32} {pieces:>6} {per_config:>16.1f} {per_plan:>14.1f} {str(free):>9}")
    print(f"meshes / cylinders: {rows[1][2] / rows[0][2]:.2f}x per configuration, {rows[1][3] / rows[0][3]:.2f}x per plan")
    return 0


def _proximity():
    from pydrake.geometry import Role

    return Role.kProximity


if __name__ == "__main__":
    raise SystemExit(main())
