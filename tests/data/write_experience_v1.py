"""Writes experience_v1.npz and experience_v1_expected.npz with the code of commit 7f75c11
(format version 1), for tests/test_persistence.py. Run from a checkout of that commit:

    git worktree add /tmp/v1 7f75c11 && cd /tmp/v1 && PYTHONPATH=. python <this file> <out dir>
"""

import os
import sys

import numpy as np

from fml_drake import FastMarchingLearner, Grid

out = sys.argv[1]
grid = Grid((0.0, 0.0), (0.3, 0.2), 0.01)
obstacles = np.zeros(grid.shape, dtype=bool)
obstacles[14:16, 0:12] = True
t = np.linspace(0.0, 1.0, 40)[:, None]
demo = (1 - t) * np.array([0.03, 0.05]) + t * np.array([0.27, 0.05]) + np.array([0.0, 0.12]) * np.sin(np.pi * t)
learner = FastMarchingLearner(grid, sat=0.2, aoi=2, kappa_threshold=0.7, obstacles=obstacles, step=0.3,
                              depth_scale="max", anisotropy=4.0, tangent_neighbours=6)
learner.learn([demo], times=[np.linspace(0.0, 2.0, 40)])
learner.add_path(np.array([[0.02, 0.18], [0.28, 0.18]]), auto_learned=True)
late = np.zeros(grid.shape, dtype=bool)
late[25:27, 15:20] = True
learner.add_obstacles(late)
learner.save(os.path.join(out, "experience_v1.npz"))
np.savez_compressed(os.path.join(out, "experience_v1_expected.npz"), velocity_map=learner.velocity_map,
                    tube=learner.tube, obstacles=learner.obstacles)
