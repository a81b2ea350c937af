"""The public API: every name docs/api.md lists imports, the version is one, and the names that
moved since 0.1.0 still work through deprecated aliases that warn, naming the new place."""

import pathlib
import re
import tomllib
import warnings

import numpy as np
import pytest

import fml_drake

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _listed_names() -> list[tuple[str, str]]:
    """(module, name) pairs from the public-API tables of docs/api.md: rows ``| `module` | `a`, `b` |``."""
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    section = text[text.index("## The public API"):]
    section = section[: section.index("\n## ", 4)] if "\n## " in section[4:] else section
    pairs = []
    for module, names in re.findall(r"^\| `(fml_drake[\w.]*)` \| (.+?) \|$", section, flags=re.M):
        pairs += [(module, name) for name in re.findall(r"`(\w+)`", names)]
    return pairs


def test_the_api_page_lists_the_public_names_and_each_imports():
    import importlib

    pairs = _listed_names()
    modules = {module for module, _ in pairs}
    assert len(pairs) > 60 and {"fml_drake", "fml_drake.systems.station", "fml_drake.systems.planner"} <= modules
    for module, name in pairs:
        if module.startswith("fml_drake.systems"):
            pytest.importorskip("pydrake")
        imported = importlib.import_module(module)
        assert hasattr(imported, name), f"docs/api.md lists {module}.{name}, which does not exist"
        assert name in getattr(imported, "__all__", ()), f"{module}.{name} is public but not in {module}.__all__"


def test_the_version_is_one_in_the_package_its_metadata_and_the_changelog():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\]", changelog, flags=re.M)
    assert project["version"] == fml_drake.__version__ == released[0], (project["version"], released)
    assert "## [Unreleased]" in changelog


def _warns_moved(old: str, new: str):
    return pytest.warns(DeprecationWarning, match=re.escape(old) + r".*deprecated.*" + re.escape(new))


def test_names_moved_out_of_the_execution_module_still_import_and_warn():
    pytest.importorskip("pydrake")
    from fml_drake.systems.check import whole_arm as check
    from fml_drake.systems.runs import pipeline
    from fml_drake.systems.station import control

    with _warns_moved("fml_drake.systems.execution.GravityFeedForward", "fml_drake.systems.station.control.GravityFeedForward"):
        from fml_drake.systems.execution import GravityFeedForward
    assert GravityFeedForward is control.GravityFeedForward
    for name, module in (("min_clearance", check), ("ExecutionResult", pipeline)):
        with _warns_moved(f"execution.{name}", f"{module.__name__}.{name}"):
            from fml_drake.systems import execution

            assert getattr(execution, name) is getattr(module, name)
    from fml_drake.systems import execution
    from fml_drake.systems.scenario.schema import load_robot

    for old, field in (("PD_STIFFNESS", "pd_stiffness"), ("PD_DAMPING", "pd_damping")):
        with pytest.warns(DeprecationWarning, match=f"control.{old} is deprecated.*{field}"):
            with pytest.warns(DeprecationWarning, match=f"execution.{old} is deprecated.*control.{old}"):
                assert getattr(execution, old) == tuple(getattr(load_robot("default"), field))
    with pytest.warns(DeprecationWarning, match="TEACHING_JOINT_DAMPING is deprecated.*teaching_damping"):
        from fml_drake.systems.teaching import TEACHING_JOINT_DAMPING
    assert TEACHING_JOINT_DAMPING == tuple(load_robot("default").teaching_damping)
    with pytest.raises(ImportError, match="execute_joint_path was removed in fml_drake 0.2.0: .*plan_checked_motion"):
        from fml_drake.systems.execution import execute_joint_path  # noqa: F401
    with pytest.raises(ImportError):
        from fml_drake.systems.execution import no_such_name  # noqa: F401


def test_scene_builders_still_take_a_scenario_name_and_warn():
    pytest.importorskip("pydrake")
    from pydrake.systems.framework import DiagramBuilder

    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import add_scene, build_scene, make_controller_plant, scene_directives

    directives = scene_directives(load_scenario("empty"))
    expected = add_scene(DiagramBuilder(), directives)
    with _warns_moved("add_scene() with a scenario name", "add_scene() with scene_directives(load_scenario(name))"):
        scene = add_scene(DiagramBuilder(), "empty")
    assert scene.plant.num_positions() == expected.plant.num_positions()
    assert scene.obstacle_models == expected.obstacle_models
    np.testing.assert_array_equal(scene.X_WB.GetAsMatrix4(), expected.X_WB.GetAsMatrix4())

    with _warns_moved("make_controller_plant() with a scenario name", "scene_directives"):
        plant, controller_scene = make_controller_plant("empty")
    assert plant.num_positions() == 6 and controller_scene.obstacle_models == []
    np.testing.assert_array_equal(controller_scene.X_WB.GetAsMatrix4(), expected.X_WB.GetAsMatrix4())

    taught = build_scene(scene_directives(load_scenario("box_appears_mid_motion"), late_present=()))[1]
    with _warns_moved("build_scene() with a scenario name", "late_present=()"):
        _, scene = build_scene("box_appears_mid_motion", include_late=False)
    assert scene.obstacle_models == taught.obstacle_models
    with pytest.raises(TypeError, match="include_late goes with a scenario only"):
        build_scene(directives, include_late=False)
    with pytest.raises(TypeError, match="expected ModelDirectives"):
        add_scene(DiagramBuilder(), 3)


def test_the_current_forms_do_not_warn():
    pytest.importorskip("pydrake")
    from pydrake.systems.framework import DiagramBuilder

    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import add_scene, make_controller_plant, scene_directives

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        scene = add_scene(DiagramBuilder(), scene_directives(load_scenario("empty")))
        make_controller_plant(scene)
        from fml_drake.systems.station.control import GravityFeedForward  # noqa: F401


@pytest.mark.parametrize("old, new", [("scene", "scenario.scene"), ("control", "station.control"),
                                      ("pipeline", "runs.pipeline"), ("viewer", "playback.viewer")])
def test_a_flat_module_of_0_2_0_imports_at_its_old_name_warns_and_is_the_moved_module(old, new):
    pytest.importorskip("pydrake")
    import importlib
    import sys

    sys.modules.pop(f"fml_drake.systems.{old}", None)
    with _warns_moved(f"module fml_drake.systems.{old}", f"fml_drake.systems.{new}"):
        module = importlib.import_module(f"fml_drake.systems.{old}")
    assert module is importlib.import_module(f"fml_drake.systems.{new}")
    assert module.__name__ == f"fml_drake.systems.{new}"
