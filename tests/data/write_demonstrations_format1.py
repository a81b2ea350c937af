"""Writes demonstrations_format1.csv and demonstrations_format1_expected.npz with the demonstrations
module of commit b1b45e6 (format 1, positions only), for tests/test_systems_orientation.py:

    git show b1b45e6:systems/demonstrations.py > /tmp/demonstrations_b1b45e6.py
    python <this file> /tmp/demonstrations_b1b45e6.py <out dir>

That module imports only numpy and pydrake, so it is loaded from its file.
"""

import importlib.util
import os
import sys

import numpy as np

spec = importlib.util.spec_from_file_location("old_demonstrations", sys.argv[1])
old = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = old  # dataclasses look their module up
spec.loader.exec_module(old)
out = sys.argv[2]

# three tool paths over the default scene's box, in the UR3 base frame (base at (0.55, 1.05, 0.8) in W)
X_WB = old.pose_from_xyz_quaternion([0.55, 1.05, 0.8, 1, 0, 0, 0])
t = np.linspace(0.0, 1.0, 40)[:, None]
paths, times = [], []
for k, (dx, height) in enumerate(((0.0, 0.12), (0.04, 0.14), (-0.04, 0.10))):
    start, end = np.array([-0.30 + dx, -0.11, 0.27]), np.array([-0.30 + dx, 0.22, 0.12])
    paths.append((1 - t) * start + t * end + np.array([0.0, 0.0, height]) * np.sin(np.pi * t))
    times.append(None if k == 2 else np.linspace(0.0, 3.0 + k, 40))
demos = old.Demonstrations(paths=paths, times=times, frame="base", X_WB=X_WB)
old.save_demonstrations(os.path.join(out, "demonstrations_format1.csv"), demos)
loaded = old.load_demonstrations(os.path.join(out, "demonstrations_format1.csv"))
np.savez_compressed(os.path.join(out, "demonstrations_format1_expected.npz"),
                    **{f"path_{i}": p for i, p in enumerate(loaded.in_world())})
