import importlib.util
import sys
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "demo_2d.py"


def _example():
    spec = importlib.util.spec_from_file_location("demo_2d_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


def test_the_2d_demo_runs_headless_and_shows_each_behaviour(tmp_path):
    outcome = _example().run_demo(str(tmp_path), resolution=0.01, show_progress=False)
    with open(outcome.figure, "rb") as stream:
        assert stream.read(8) == b"\x89PNG\r\n\x1a\n"
    plans = outcome.plans
    explored = plans["explore: start off the demonstrations, auto-learning"]
    assert explored.auto_learned and explored.kappa < 0.6
    assert plans["replan: same query"].kappa >= 0.6
    assert not plans["exploit: far start, no auto-learning"].auto_learned
    learner = outcome.learner
    avoided = plans["dynamic obstacle across the demonstrations"]
    assert np.all(learner.velocity_map[tuple(learner.grid.cell_of(avoided.path).T)] > 0)
