"""The compiled kernels are cached on disk: a process with an empty cache folder says on
stderr that it compiles them, the next one loads them from the cache without a word."""

import json
import os
import subprocess
import sys

from fml_drake import _jit

# one small kernel: compiles in a few seconds
PROGRAM = """
import json
import numpy as np
from fml_drake import speed_map
out = np.zeros(27, bool)
ball = np.array([[0, 0, 0], [1, 0, 0], [0, 0, -1]], np.int64)
speed_map._stamp(np.array([[1, 1, 1]], np.int64), ball, np.array([3, 3, 3], np.int64), out)
stats = speed_map._stamp.stats
print(json.dumps({"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values()),
                  "marked": np.flatnonzero(out).tolist()}))
"""


def _run(cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    done = subprocess.run([sys.executable, "-c", PROGRAM], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_a_first_run_says_it_compiles_and_a_second_loads_the_cache(tmp_path):
    cache = tmp_path / "kernels"
    first, first_err = _run(cache)
    assert first["misses"] == 1 and first["hits"] == 0
    assert first_err.count("fml_drake: compiling the fast-marching kernels") == 1, first_err
    assert str(cache) in first_err
    assert any(name.endswith(".nbc") for _, _, files in os.walk(cache) for name in files)
    second, second_err = _run(cache)
    assert second["hits"] == 1 and second["misses"] == 0
    assert "compiling" not in second_err, second_err
    assert second["marked"] == first["marked"] == [12, 13, 22]


def test_an_install_folder_that_cannot_be_written_caches_in_the_users_folder(tmp_path, monkeypatch):
    monkeypatch.setattr(_jit.config, "CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    blocked = tmp_path / "file"
    blocked.write_text("a file, so no folder can be made below it")
    assert _jit.cache_location(str(blocked / "package")) == str(tmp_path / "xdg" / "fml_drake" / "numba")
    writable = tmp_path / "package"
    writable.mkdir()
    assert _jit.cache_location(str(writable)) == str(writable / "__pycache__")
    monkeypatch.setattr(_jit.config, "CACHE_DIR", str(tmp_path / "chosen"))
    assert _jit.cache_location(str(blocked / "package")) == str(tmp_path / "chosen")


def test_the_users_folder_follows_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _jit.user_cache_dir() == os.path.join(str(tmp_path), "fml_drake", "numba")
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _jit.user_cache_dir() == os.path.join(str(tmp_path / "home"), ".cache", "fml_drake", "numba")
