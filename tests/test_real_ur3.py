"""The whole-arm check on the manufacturer's UR3 meshes against the DH cylinder model.

Both models move the same (their FK equals the DH table, tests/test_models.py); only their
geometry differs, and the check must see that difference: a seeded search over configurations
in the default scene finds arms that the real meshes put in collision and the cylinders do not.
"""

import numpy as np
import pytest

pytest.importorskip("pydrake")

from fml_drake.systems.scenario.schema import load_scenario  # noqa: E402
from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives, with_robot_file  # noqa: E402

CYLINDERS = "package://fml_drake_models/ur3_cylinders.urdf"
MESHES = "package://fml_drake_models/ur3.urdf"


def checker_with(robot_file: str, scenario: str = "default"):
    return make_collision_checker(with_robot_file(scene_directives(load_scenario(scenario)), robot_file))


@pytest.fixture(scope="module")
def checkers():
    return {"cylinders": checker_with(CYLINDERS), "meshes": checker_with(MESHES)}


def test_both_models_are_free_at_home_and_the_scenes_robot_file_is_kept(checkers):
    for name, (checker, scene) in checkers.items():
        assert checker.CheckConfigCollisionFree(scene.q_home), name
    assert checkers["meshes"][1].robot_file == MESHES and checkers["cylinders"][1].robot_file == CYLINDERS


def test_the_real_meshes_catch_collisions_the_cylinders_miss(checkers):
    (cylinders, scene), (meshes, _) = checkers["cylinders"], checkers["meshes"]
    rng = np.random.default_rng(24)
    q = scene.q_home + rng.uniform(-0.6, 0.6, size=(3000, 6))
    free_cylinders = np.array(cylinders.CheckConfigsCollisionFree(list(q)), dtype=bool)
    free_meshes = np.array(meshes.CheckConfigsCollisionFree(list(q)), dtype=bool)
    only_meshes = np.flatnonzero(free_cylinders & ~free_meshes)
    assert len(only_meshes) > 0, "no configuration where the real geometry collides and the cylinders do not"
    # such a configuration has a real link closer to the scene than any cylinder (the distance says why)
    q_bad = q[only_meshes[0]]
    assert meshes.CalcRobotClearance(q_bad, 0.3).distances().min() < 0.0
    assert cylinders.CalcRobotClearance(q_bad, 0.3).distances().min() > 0.0
