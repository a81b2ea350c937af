"""Demonstrations on disk: a small CSV format a real arm's log can be converted to.

File format (UTF-8 text, one sample per line)::

    # fml_drake demonstrations, format 1
    # frame: base
    # X_WB: 0.55 1.05 0.8 1 0 0 0
    demo,t,x,y,z
    0,0.000,-0.2986,-0.1124,0.2737
    0,0.020,-0.2981,-0.1119,0.2731
    ...
    1,0.000,...

- Lines starting with ``#`` are comments; two of them carry metadata:
  ``frame:`` is ``base`` (positions in the robot base frame B, as the recorder writes them)
  or ``world`` (positions in W, the planner's grid frame); ``X_WB:`` is the pose of B in W
  as ``x y z qw qx qy qz`` (metres, unit quaternion). ``X_WB`` is needed to use
  base-frame data in the planner; without it the data are taken as they are.
- The header row ``demo,t,x,y,z`` follows; ``demo`` is a 0-based demonstration index,
  ``t`` the sample time in seconds from that demonstration's start (may be left empty),
  ``x y z`` the tool position in metres. Rows of one demonstration are contiguous and in
  time order.

Poses are ``RigidTransform`` s (``X_WB``: the base B in the world W).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform

__all__ = ["Demonstrations", "save_demonstrations", "load_demonstrations", "pose_from_xyz_quaternion"]

FORMAT_LINE = "# fml_drake demonstrations, format 1"
FRAMES = ("base", "world")


def pose_from_xyz_quaternion(values) -> RigidTransform:
    """The pose ``x y z qw qx qy qz`` (metres, a quaternion that is normalised here)."""
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape != (7,):
        raise ValueError(f"X_WB needs 7 numbers 'x y z qw qx qy qz', got {values.size}")
    norm = np.linalg.norm(values[3:])
    if not (np.isfinite(norm) and norm > 0):
        raise ValueError(f"X_WB's quaternion must be finite and non-zero, got {values[3:].tolist()}")
    return RigidTransform(Quaternion(values[3:] / norm), values[:3])


def _xyz_quaternion(X: RigidTransform) -> np.ndarray:
    q = X.rotation().ToQuaternion().wxyz()
    if q[0] < 0:
        q = -q
    return np.concatenate([X.translation(), q])


@dataclass
class Demonstrations:
    """Recorded tool paths.

    Attributes:
        paths: list of arrays, each (N_i, 3), metres, in ``frame``.
        times: list of arrays (N_i,) in seconds, or None where unknown.
        frame: ``"base"`` (robot base B) or ``"world"`` (W = grid frame).
        X_WB: pose of B in W (RigidTransform) or None.
    """

    paths: list
    times: list = field(default_factory=list)
    frame: str = "base"
    X_WB: RigidTransform | None = None

    def __post_init__(self):
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        paths = []
        for i, path in enumerate(self.paths):
            path = np.asarray(path, dtype=float)
            if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
                raise ValueError(f"demonstration {i} must have shape (N >= 2, 3), got {path.shape}")
            if not np.all(np.isfinite(path)):
                raise ValueError(f"demonstration {i} contains NaN or infinite positions")
            paths.append(path)
        self.paths = paths
        if not self.times:
            self.times = [None] * len(paths)
        if len(self.times) != len(paths):
            raise ValueError(f"{len(self.times)} time arrays for {len(paths)} demonstrations")
        self.times = [None if t is None else np.asarray(t, dtype=float).reshape(-1) for t in self.times]
        for i, (t, path) in enumerate(zip(self.times, paths)):
            if t is not None and len(t) != len(path):
                raise ValueError(f"demonstration {i} has {len(path)} points but {len(t)} times")
        if self.X_WB is not None and not isinstance(self.X_WB, RigidTransform):
            raise TypeError(f"X_WB must be a RigidTransform, got {type(self.X_WB).__name__}")

    def in_world(self) -> list:
        """The paths expressed in W (the planner's grid frame), each (N_i, 3)."""
        if self.frame == "world":
            return [p.copy() for p in self.paths]
        if self.X_WB is None:
            raise ValueError("these demonstrations are in the base frame and carry no X_WB; cannot map them to W")
        R, p = self.X_WB.rotation().matrix(), self.X_WB.translation()
        return [path @ R.T + p for path in self.paths]


def save_demonstrations(path, demonstrations: Demonstrations) -> pathlib.Path:
    """Write ``demonstrations`` in the format described in this module's docstring."""
    path = pathlib.Path(path)
    lines = [FORMAT_LINE, f"# frame: {demonstrations.frame}"]
    if demonstrations.X_WB is not None:
        lines.append("# X_WB: " + " ".join(f"{v:.12g}" for v in _xyz_quaternion(demonstrations.X_WB)))
    lines.append("demo,t,x,y,z")
    for index, (points, times) in enumerate(zip(demonstrations.paths, demonstrations.times)):
        for row, point in enumerate(points):
            t = "" if times is None else f"{times[row]:.6f}"
            lines.append(f"{index},{t},{point[0]:.9f},{point[1]:.9f},{point[2]:.9f}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def load_demonstrations(path) -> Demonstrations:
    """Read a demonstrations file; errors name the file and the offending line."""
    path = pathlib.Path(path)
    frame, X_WB = "base", None
    rows: dict[int, list] = {}
    header_seen = False
    for number, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.startswith("frame:"):
                frame = body.split(":", 1)[1].strip()
                if frame not in FRAMES:
                    raise ValueError(f"{path}:{number}: frame must be one of {FRAMES}, got {frame!r}")
            elif body.startswith("X_WB:"):
                try:
                    X_WB = pose_from_xyz_quaternion([float(v) for v in body.split(":", 1)[1].split()])
                except ValueError as error:
                    raise ValueError(f"{path}:{number}: bad X_WB line ({error})") from None
            continue
        if not header_seen:
            if [c.strip() for c in line.split(",")] != ["demo", "t", "x", "y", "z"]:
                raise ValueError(f"{path}:{number}: expected the header 'demo,t,x,y,z', got {line!r}")
            header_seen = True
            continue
        fields = [c.strip() for c in line.split(",")]
        if len(fields) != 5:
            raise ValueError(f"{path}:{number}: expected 5 comma-separated fields, got {len(fields)}")
        try:
            index = int(fields[0])
            t = float(fields[1]) if fields[1] else np.nan
            point = [float(v) for v in fields[2:]]
        except ValueError:
            raise ValueError(f"{path}:{number}: not numbers: {line!r}") from None
        rows.setdefault(index, []).append([t] + point)
    if not rows:
        raise ValueError(f"{path}: no demonstration samples found")
    indices = sorted(rows)
    if indices != list(range(len(indices))):
        raise ValueError(f"{path}: demonstration indices must be 0..{len(indices) - 1}, got {indices}")
    paths, times = [], []
    for index in indices:
        data = np.asarray(rows[index])
        paths.append(data[:, 1:])
        times.append(None if np.any(np.isnan(data[:, 0])) else data[:, 0])
    return Demonstrations(paths=paths, times=times, frame=frame, X_WB=X_WB)
