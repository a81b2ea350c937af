"""Shared by the Drake-layer tests: demonstrations taught once per test process, small learners."""

import functools

import numpy as np


@functools.cache
def default_taught():
    """The default scenario's task, taught once (the teaching does not depend on the grid)."""
    from fml_drake.systems.station.diagram import make_workcell
    from fml_drake.systems.teaching.kinesthetic import teach_task

    return teach_task(make_workcell("default", resolution=0.03))


def save_default_demonstrations(path):
    from fml_drake.systems.teaching.demonstrations import save_demonstrations

    return save_demonstrations(path, default_taught().demonstrations)


# Three hand-drawn tool paths in the default scene (W frame, metres), from the home tool position
# over the box to behind the arm.
HAND_DRAWN = [
    np.array([[0.2514, 0.9377, 1.0737], [0.25, 1.05, 1.14], [0.25, 1.22, 1.06], [0.25, 1.27, 0.92]]),
    np.array([[0.2514, 0.9377, 1.0737], [0.29, 1.03, 1.16], [0.29, 1.23, 1.08], [0.30, 1.28, 0.90]]),
    np.array([[0.2514, 0.9377, 1.0737], [0.21, 1.07, 1.13], [0.20, 1.23, 1.04], [0.19, 1.29, 0.94]]),
]


def densify(path, step=0.005):
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    return np.array(out)


def hand_drawn_learner(workcell, aoi=3):
    """A learner on the workcell's grid (obstacles as taught) from :data:`HAND_DRAWN`: no teaching."""
    from fml_drake import FastMarchingLearner

    learner = FastMarchingLearner(workcell.grid, sat=0.25, aoi=aoi, kappa_threshold=0.6,
                                  obstacles=workcell.taught_occupancy, auto_learning=False)
    return learner.learn([densify(d) for d in HAND_DRAWN])


def with_box(scenario, name, centre, *, box="box_05x05x05", half_height=0.025):
    """``scenario`` (a name or Scenario) plus a box model ``name`` centred at ``centre`` (W, m).

    A name starting with ``late_`` makes it an obstacle absent while teaching.
    """
    import dataclasses

    from pydrake.common.schema import Transform
    from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective

    from fml_drake.systems.scenario.schema import load_scenario

    scenario = load_scenario(scenario)
    bottom = np.asarray(centre, dtype=float) - [0.0, 0.0, half_height]
    added = [ModelDirective(add_model=AddModel(name=name, file=f"package://fml_drake_models/{box}.sdf")),
             ModelDirective(add_weld=AddWeld(parent="world", child=f"{name}::box_link",
                                             X_PC=Transform(translation=bottom.tolist())))]
    return dataclasses.replace(scenario, directives=list(scenario.directives) + added, name=f"{scenario.name}+{name}")


def brisk(scenario):
    """``scenario`` (a name or Scenario) with motions twice as fast as the loop's and a short settle:
    for tests of what the station decides, where a shorter simulation tells the same."""
    import dataclasses

    from fml_drake.systems.scenario.schema import MotionConfig, load_scenario

    return dataclasses.replace(load_scenario(scenario),
                               motion=MotionConfig(max_tool_speed=0.25, max_tool_acceleration=0.5, settle_time=0.2))


def brisk_file(path, scenario="default"):
    """:func:`brisk` written as a scenario file (for the command line)."""
    from fml_drake.systems.scenario.schema import dump_scenario

    path.write_text(dump_scenario(brisk(scenario)))
    return path


def check_screenshot(html, *, least_bbox: float = 0.40, least_mark_pixels: int = 20, marks=None):
    """Render a playback page in headless Chromium at 1400 x 900 (``<page>.png`` beside it, and
    copied to ``$FML_DRAKE_ARTEFACTS`` when that is set) and check what it shows: the scene's
    bounding box covers ``least_bbox`` of the frame and the start, goal, planned path and
    demonstrations are on screen. Skips when Chromium is not installed, except under CI."""
    import os
    import pathlib
    import shutil

    import pytest

    from fml_drake.systems.playback import screenshot as shot

    if shot.chromium() is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed: .ci/run installs it (apt-get install chromium)")
        pytest.skip("chromium is not installed (Debian: apt-get install chromium); the screenshot check needs it")
    kept = ("start", "goal", "planned", "demonstrations") if marks is None else marks
    result = shot.measure(shot.screenshot(html), marks=kept)
    artefacts = os.environ.get("FML_DRAKE_ARTEFACTS")
    if artefacts:
        target = pathlib.Path(artefacts)
        target.mkdir(parents=True, exist_ok=True)
        html = pathlib.Path(html)
        shutil.copy(result["png"], target / f"{html.parent.name}_{html.stem}.png")
    print(f"{html}: bbox {100 * result['bbox_fraction']:.1f} %, fill {100 * result['fill_fraction']:.1f} %, "
          f"marks {result['marks']}")
    assert result["bbox_fraction"] >= least_bbox, result
    for key in kept:
        assert result["marks"][key] >= least_mark_pixels, (key, result)
    return result
