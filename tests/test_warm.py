"""Kernels compiled ahead: ``fml-drake compile`` fills the cache so that a first ``fml-drake loop``
compiles nothing, and the build backend asks for what the compilation needs."""

import importlib.util
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fml_drake import _jit

ROOT = Path(__file__).resolve().parents[1]
NOTICE_START = _jit.NOTICE.split("{")[0].strip()


def _backend():
    spec = importlib.util.spec_from_file_location("fml_build", ROOT / "build_backend" / "fml_build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_build_backend_is_the_one_pyproject_names():
    with open(ROOT / "pyproject.toml", "rb") as file:
        system = tomllib.load(file)["build-system"]
    assert system["build-backend"] == "fml_build"
    assert (ROOT / system["backend-path"][0] / "fml_build.py").is_file()
    assert "build_backend/fml_build.py" in (ROOT / "MANIFEST.in").read_text()  # travels with an sdist


def test_the_editable_build_asks_for_the_kernels_dependencies_as_pyproject_declares_them(monkeypatch):
    backend = _backend()
    with open(ROOT / "pyproject.toml", "rb") as file:
        declared = tomllib.load(file)["project"]["dependencies"]
    monkeypatch.setattr(backend, "_installed_version", lambda name: None)
    asked = backend.kernel_requirements()
    assert [re.split(r"[<>=!~ ;]", r)[0] for r in asked] == list(backend.KERNEL_DISTRIBUTIONS)
    assert set(asked) <= set(declared)
    # numba ignores a cache written by another numba: the build uses the target's version
    monkeypatch.setattr(backend, "_installed_version", lambda name: "0.68.1" if name == "numba" else None)
    assert "numba==0.68.1" in backend.kernel_requirements()
    # an installed numba the declared range refuses is about to be replaced: ask for the range
    numba_declared = next(r for r in declared if r.startswith("numba"))
    monkeypatch.setattr(backend, "_installed_version", lambda name: "0.50.0" if name == "numba" else None)
    assert numba_declared in backend.kernel_requirements() and "numba==0.50.0" not in backend.kernel_requirements()


def test_the_version_probe_reads_this_environment():
    backend = _backend()
    import numba

    assert backend._installed_version("numba") == numba.__version__
    assert backend._installed_version("no-such-distribution-anywhere") is None


def test_precompiling_can_be_switched_off(monkeypatch):
    backend = _backend()
    monkeypatch.setattr(backend._setuptools, "get_requires_for_build_editable", lambda config=None: ["wheel"])
    monkeypatch.setattr(backend, "_installed_version", lambda name: None)
    monkeypatch.setenv("FML_DRAKE_NO_PRECOMPILE", "1")
    assert backend.get_requires_for_build_editable() == ["wheel"]
    monkeypatch.setenv("FML_DRAKE_NO_PRECOMPILE", "0")
    assert len(backend.get_requires_for_build_editable()) == 1 + len(backend.KERNEL_DISTRIBUTIONS)


def test_a_failed_warm_up_never_fails_the_install(monkeypatch, capsys):
    backend = _backend()
    monkeypatch.setattr(backend.sys, "executable", str(ROOT / "no-such-python"))
    assert backend.compile_kernels() is False
    assert "will compile on the first run" in capsys.readouterr().err


@pytest.mark.slow
def test_after_fml_drake_compile_a_first_loop_compiles_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "kernels"), MPLBACKEND="Agg", RERUN_ANALYTICS="false",
               DRAKE_ALLOW_NETWORK="meshcat")
    warm = subprocess.run([sys.executable, "-m", "fml_drake", "compile"], env=env, capture_output=True, text=True,
                          timeout=1200)
    assert warm.returncode == 0, warm.stderr
    assert NOTICE_START in warm.stderr  # an empty cache: it compiled, and said so
    assert f"kernels ready in {tmp_path / 'kernels'}" in warm.stderr
    assert "[5/5]" in warm.stderr  # a line per stage: a minute of work shows its progress
    loop = subprocess.run([sys.executable, "-m", "fml_drake", "loop", "--no-html", "--no-rrd",
                           "--out", str(tmp_path / "loop")], env=env, capture_output=True, text=True, timeout=1200)
    assert loop.returncode == 0, loop.stderr
    assert ": reached" in loop.stdout
    assert NOTICE_START not in loop.stderr, loop.stderr
