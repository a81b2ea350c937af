"""Shared by the Drake-layer tests: demonstrations taught once per test process, small learners."""

import functools

import numpy as np


@functools.cache
def default_taught():
    """The default scenario's task, taught once (the teaching does not depend on the grid)."""
    from fml_drake.systems.station import make_workcell
    from fml_drake.systems.teaching import teach_task

    return teach_task(make_workcell("default", resolution=0.03))


def save_default_demonstrations(path):
    from fml_drake.systems.demonstrations import save_demonstrations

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
