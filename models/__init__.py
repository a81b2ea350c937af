"""Model files of fml_drake: a UR3, a table, boxes and scenario files.

This directory is a Drake package named ``fml_drake_models`` (see ``package.xml``);
model files refer to each other as ``package://fml_drake_models/<file>``.

Frames used by every scenario:

- ``W`` (world) is also the **grid frame** of the planner: the paper's 1.5 m workspace
  cube spans ``[0, 1.5]^3`` m in W, so the paper's points (in cm, grid frame) are
  world points divided by 100. The table top is at ``z = 0.80`` m.
- ``B`` is the UR3 base (``ur3::base_link``, DH frame 0), welded to W by the scenario.
- ``tool_tip`` is the end of a 4 cm pointer on the flange (``tool0``, DH frame 6).

Scenario files live in ``scenarios/<name>.scenario.yaml``: Drake model directives and the
task (the teaching via-points, the start, the goal, when ``late_*`` obstacles appear) in one
typed file (schema: :mod:`fml_drake.systems.scenario.schema`). Model instances whose name starts
with ``late_`` are obstacles absent while teaching (the paper's "box added later" experiment).

Use :func:`find_resource` for a file path and :func:`register_package` to make
``package://fml_drake_models`` resolvable by a Drake ``Parser``; nothing here depends on
the working directory.
"""

from __future__ import annotations

import importlib.resources
import pathlib

PACKAGE_NAME = "fml_drake_models"
SCENARIO_SUFFIX = ".scenario.yaml"
ROBOT_SUFFIX = ".robot.yaml"

__all__ = [
    "PACKAGE_NAME",
    "ROBOT_SUFFIX",
    "SCENARIO_SUFFIX",
    "find_resource",
    "package_directory",
    "register_package",
    "robot_names",
    "robot_path",
    "scenario_names",
    "scenario_path",
]


def package_directory() -> pathlib.Path:
    """The directory holding ``package.xml`` (this package's files on disk)."""
    root = importlib.resources.files(__name__)
    path = pathlib.Path(str(root))
    if not (path / "package.xml").is_file():
        raise FileNotFoundError(f"{PACKAGE_NAME}: package.xml not found in {path}")
    return path


def find_resource(relative_path: str) -> pathlib.Path:
    """Absolute path of a file inside the model package, e.g. ``"ur3.urdf"``.

    Raises:
        FileNotFoundError: naming the file and the package directory searched.
    """
    path = package_directory() / relative_path
    if not path.is_file():
        raise FileNotFoundError(f"{PACKAGE_NAME} has no file {relative_path!r} (looked in {package_directory()})")
    return path


def register_package(package_map) -> None:
    """Add ``fml_drake_models`` to a ``pydrake.multibody.parsing.PackageMap`` (idempotent)."""
    directory = str(package_directory())
    if package_map.Contains(PACKAGE_NAME):
        if package_map.GetPath(PACKAGE_NAME) == directory:
            return
        package_map.Remove(PACKAGE_NAME)
    package_map.Add(PACKAGE_NAME, directory)


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (``scenarios/<name>.scenario.yaml``)."""
    return _names("scenarios", SCENARIO_SUFFIX)


def scenario_path(name_or_file) -> pathlib.Path:
    """Resolve a scenario given by shipped name (``"default"``) or by a file path.

    Raises:
        FileNotFoundError: if it is neither a shipped scenario nor an existing file;
            the message lists the shipped names.
    """
    return _named_file("scenarios", SCENARIO_SUFFIX, name_or_file, "scenario")


def robot_names() -> list[str]:
    """Names of the shipped arm descriptions (``robots/<name>.robot.yaml``)."""
    return _names("robots", ROBOT_SUFFIX)


def robot_path(name_or_file) -> pathlib.Path:
    """Resolve an arm description given by shipped name (``"default"``) or by a file path.

    Raises:
        FileNotFoundError: if it is neither a shipped description nor an existing file.
    """
    return _named_file("robots", ROBOT_SUFFIX, name_or_file, "robot description")


def _names(folder: str, suffix: str) -> list[str]:
    return sorted(p.name[: -len(suffix)] for p in (package_directory() / folder).glob(f"*{suffix}"))


def _named_file(folder: str, suffix: str, name_or_file, what: str) -> pathlib.Path:
    text = str(name_or_file)
    candidate = pathlib.Path(text)
    if candidate.suffix in (".yaml", ".yml") or candidate.is_file():
        if candidate.is_file():
            return candidate.resolve()
        raise FileNotFoundError(f"{what} file {text!r} does not exist")
    path = package_directory() / folder / f"{text}{suffix}"
    if not path.is_file():
        raise FileNotFoundError(f"unknown {what} {text!r}; shipped {what}s: {', '.join(_names(folder, suffix))}")
    return path
