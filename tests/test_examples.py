"""The example scripts of examples/ run as a user runs them (a fresh interpreter each)."""

import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"
ENVIRONMENT = dict(os.environ, MPLBACKEND="Agg", RERUN_ANALYTICS="false", DRAKE_ALLOW_NETWORK="meshcat")


def _run(script, *arguments, timeout=900):
    path = EXAMPLES / script
    if not path.is_file():
        pytest.skip(f"{path} is not in this checkout")
    return subprocess.run([sys.executable, str(path), *arguments], capture_output=True, text=True, timeout=timeout,
                          env=ENVIRONMENT)


def test_teaching_from_a_recorded_csv_plans_and_writes_a_timed_motion(tmp_path):
    from fml_drake.systems.teaching.demonstrations import load_demonstrations

    result = _run("plan_from_recorded_csv.py", "--out", str(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "read 3 demonstrations" in result.stdout and "length" in result.stdout and "arrival time" in result.stdout
    motion = np.loadtxt(tmp_path / "planned_motion.csv", delimiter=",", skiprows=1)
    assert motion.shape[1] == 4 and np.all(np.diff(motion[:, 0]) >= 0) and motion[0, 0] == 0.0
    # the motion ends at the demonstrations' goal (the mean of their last samples), in the base frame
    recorded = load_demonstrations(EXAMPLES / "data" / "recorded_demonstrations.csv")
    goal_B = np.mean([p[-1] for p in recorded.paths], axis=0)
    np.testing.assert_allclose(motion[-1, 1:], goal_B, atol=1e-5)
    length = float(re.search(r"length ([0-9.]+) m", result.stdout).group(1))
    assert length == pytest.approx(np.sum(np.linalg.norm(np.diff(motion[:, 1:], axis=0), axis=1)), abs=2e-3)


@pytest.mark.slow
def test_composing_the_planner_into_a_diagram_brings_the_tool_to_the_goal():
    result = _run("compose_planner_diagram.py")
    assert result.returncode == 0, result.stdout + result.stderr
    error_mm = float(re.search(r"([0-9.]+) mm from the goal", result.stdout).group(1))
    assert error_mm < 5.0
    assert "INFO" not in result.stderr and "Traceback" not in result.stderr
