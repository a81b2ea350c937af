"""The project's build backend: setuptools, and for an editable install its kernels compiled ahead.

``pip install -e .`` builds the editable wheel with setuptools, then runs
``python -m fml_drake._warm`` in the build environment: every compiled kernel of the core is
compiled once and written to numba's cache in ``fml_drake/__pycache__`` — the folder the
installed package loads them from, since an editable install runs the source tree. The
first ``fml-drake loop`` then loads machine code instead of compiling it for about 15 s.

To do that, the editable build asks for the kernels' own dependencies (numpy, scipy, numba,
edt, scikit-fmm, as ``pyproject.toml`` requires them) in its build environment; numba is
pinned to the version the target environment already has, if it has one, because numba
ignores a cache written by another version.

The warm-up never fails an install: if it cannot run, the install goes on and says so (the
kernels then compile on the first run, or with ``fml-drake compile``). Set
``FML_DRAKE_NO_PRECOMPILE=1`` to skip it. A regular wheel (``pip install .``,
``pip wheel .``) is built by setuptools unchanged: a wheel's files get new times when it is
installed, which numba would read as changed sources, so its users run ``fml-drake compile``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403  (every other hook is setuptools')

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# the distributions the core's kernels import (the Drake layer's are not needed to compile them)
KERNEL_DISTRIBUTIONS = ("numpy", "scipy", "numba", "edt", "scikit-fmm")


def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared_requirements() -> dict[str, str]:
    """``[project].dependencies`` of pyproject.toml, by normalised distribution name."""
    import tomllib
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as file:
        dependencies = tomllib.load(file)["project"]["dependencies"]
    requirements = {}
    for requirement in dependencies:
        name = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement).group(1)
        requirements[_normalized(name)] = requirement
    return requirements


def _installed_version(distribution: str) -> str | None:
    """The version of ``distribution`` in the environment being installed into, or None.

    The hook runs in pip's isolated build environment; ``-I`` drops the variables that set
    it up, so the interpreter sees its own site-packages: the target's."""
    probe = f"import importlib.metadata as m\ntry: print(m.version({distribution!r}))\nexcept m.PackageNotFoundError: pass"
    try:
        found = subprocess.run([sys.executable, "-I", "-c", probe], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return None
    version = found.stdout.strip()
    return version if found.returncode == 0 and re.fullmatch(r"[0-9][0-9A-Za-z.+!-]*", version) else None


def _admits(requirement: str, version: str) -> bool:
    """Whether ``version`` satisfies ``requirement`` (False when that cannot be told)."""
    try:
        from packaging.requirements import InvalidRequirement, Requirement
        from packaging.version import InvalidVersion
    except ImportError:
        return False
    try:
        return Requirement(requirement).specifier.contains(version, prereleases=True)
    except (InvalidRequirement, InvalidVersion):
        return False


def _skipped() -> bool:
    return os.environ.get("FML_DRAKE_NO_PRECOMPILE", "").strip().lower() not in ("", "0", "false", "no")


def kernel_requirements() -> list[str]:
    """What the build environment needs to compile the kernels."""
    declared = _declared_requirements()
    requirements = []
    for distribution in KERNEL_DISTRIBUTIONS:
        requirement = declared.get(_normalized(distribution), distribution)
        if distribution == "numba":
            # numba ignores a cache written by another numba: compile with the target's own,
            # unless the install is about to replace it (it is outside the declared range)
            version = _installed_version("numba")
            if version is not None and _admits(requirement, version):
                requirement = f"numba=={version}"
        requirements.append(requirement)
    return requirements


def get_requires_for_build_editable(config_settings=None):
    requires = list(_setuptools.get_requires_for_build_editable(config_settings))
    return requires if _skipped() else requires + kernel_requirements()


def _say(text: str) -> None:
    print(f"fml_drake build: {text}", file=sys.stderr, flush=True)


def compile_kernels() -> bool:
    """Run the warm-up in the build environment; True if it finished. Never raises."""
    began = time.perf_counter()
    _say("compiling the fast-marching kernels into fml_drake/__pycache__ (about a minute, once)")
    try:
        done = subprocess.run([sys.executable, "-m", "fml_drake._warm"], cwd=ROOT, timeout=1800)
    except (OSError, subprocess.SubprocessError) as error:
        _say(f"could not compile the kernels ({error}); they will compile on the first run")
        return False
    if done.returncode != 0:
        _say(f"compiling the kernels failed (exit {done.returncode}); they will compile on the first run, "
             "or run `fml-drake compile`")
        return False
    _say(f"kernels compiled in {time.perf_counter() - began:.0f} s")
    return True


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    wheel = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    if not _skipped():
        compile_kernels()
    return wheel
