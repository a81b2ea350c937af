"""Demonstrations on disk: a small CSV format a real arm's log can be converted to.

File format (UTF-8 text, one sample per line)::

    # fml_drake demonstrations, format 2
    # frame: base
    # X_WB: 0.55 1.05 0.8 1 0 0 0
    demo,t,x,y,z,qw,qx,qy,qz
    0,0.000,-0.2986,-0.1124,0.2737,0.000000000,0.707106781,0.707106781,0.000000000
    0,0.020,-0.2981,-0.1119,0.2731,0.000112000,0.707106772,0.707106772,0.000000000
    ...
    1,0.000,...

- Lines starting with ``#`` are comments; two of them carry metadata:
  ``frame:`` is ``base`` (positions in the robot base frame B, as the recorder writes them)
  or ``world`` (positions in W, the planner's grid frame); ``X_WB:`` is the pose of B in W
  as ``x y z qw qx qy qz`` (metres, unit quaternion). ``X_WB`` is needed to use
  base-frame data in the planner; without it the data are taken as they are.
- The header row ``demo,t,x,y,z,qw,qx,qy,qz`` follows; ``demo`` is a 0-based demonstration
  index, ``t`` the sample time in seconds from that demonstration's start (may be left
  empty), ``x y z`` the tool position in metres and ``qw qx qy qz`` the tool orientation as a
  unit quaternion (normalised when read; its sign does not matter), both in ``frame``: the
  tool pose X_BE (or X_WE). The four orientation fields may be left empty for a
  demonstration recorded without orientation (all its rows, not some).
  Rows of one demonstration are contiguous and in time order.
- Format 1, the same without orientations (header ``demo,t,x,y,z``), is read too, and
  written when no demonstration carries orientations.

Poses are ``RigidTransform`` s (``X_WB``: the base B in the world W).
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from scipy.spatial.transform import Rotation

from fml_drake.orientation import as_quaternions

__all__ = ["Demonstrations", "save_demonstrations", "load_demonstrations", "pose_from_xyz_quaternion"]

FORMAT_LINES = {1: "# fml_drake demonstrations, format 1", 2: "# fml_drake demonstrations, format 2"}
HEADERS = {1: ["demo", "t", "x", "y", "z"], 2: ["demo", "t", "x", "y", "z", "qw", "qx", "qy", "qz"]}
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
        orientations: list of arrays (N_i, 4), the tool orientation in ``frame`` at each
            sample as unit quaternions (w, x, y, z), or None where not recorded.
    """

    paths: list
    times: list = field(default_factory=list)
    frame: str = "base"
    X_WB: RigidTransform | None = None
    orientations: list = field(default_factory=list)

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
        if not self.orientations:
            self.orientations = [None] * len(paths)
        if len(self.orientations) != len(paths):
            raise ValueError(f"{len(self.orientations)} orientation arrays for {len(paths)} demonstrations")
        self.orientations = [None if q is None else as_quaternions(q, f"demonstration {i}'s orientations", len(path))
                             for i, (q, path) in enumerate(zip(self.orientations, paths))]
        if self.X_WB is not None and not isinstance(self.X_WB, RigidTransform):
            raise TypeError(f"X_WB must be a RigidTransform, got {type(self.X_WB).__name__}")

    @property
    def carry_orientations(self) -> bool:
        """Whether any demonstration carries tool orientations."""
        return any(q is not None for q in self.orientations)

    def in_world(self) -> list:
        """The paths expressed in W (the planner's grid frame), each (N_i, 3)."""
        if self.frame == "world":
            return [p.copy() for p in self.paths]
        R, p = self._base_pose().rotation().matrix(), self.X_WB.translation()
        return [path @ R.T + p for path in self.paths]

    def orientations_in_world(self) -> list:
        """The tool orientations R_WE as unit quaternions (w, x, y, z), each (N_i, 4), or None."""
        if self.frame == "world":
            return [None if q is None else q.copy() for q in self.orientations]
        R_WB = Rotation.from_matrix(self._base_pose().rotation().matrix())
        return [None if q is None else (R_WB * Rotation.from_quat(q, scalar_first=True)).as_quat(scalar_first=True)
                for q in self.orientations]

    def _base_pose(self) -> RigidTransform:
        if self.X_WB is None:
            raise ValueError("these demonstrations are in the base frame and carry no X_WB; cannot map them to W")
        return self.X_WB


def save_demonstrations(path, demonstrations: Demonstrations) -> pathlib.Path:
    """Write ``demonstrations`` in the format described in this module's docstring (format 2 if
    any demonstration carries orientations, else format 1)."""
    path = pathlib.Path(path)
    version = 2 if demonstrations.carry_orientations else 1
    lines = [FORMAT_LINES[version], f"# frame: {demonstrations.frame}"]
    if demonstrations.X_WB is not None:
        lines.append("# X_WB: " + " ".join(f"{v:.12g}" for v in _xyz_quaternion(demonstrations.X_WB)))
    lines.append(",".join(HEADERS[version]))
    for index, (points, times, quaternions) in enumerate(zip(demonstrations.paths, demonstrations.times,
                                                             demonstrations.orientations)):
        for row, point in enumerate(points):
            t = "" if times is None else f"{times[row]:.6f}"
            line = f"{index},{t},{point[0]:.9f},{point[1]:.9f},{point[2]:.9f}"
            if version == 2:
                line += ",,,," if quaternions is None else "".join(f",{v:.9f}" for v in quaternions[row])
            lines.append(line)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def load_demonstrations(path) -> Demonstrations:
    """Read a demonstrations file; errors name the file and the offending line."""
    path = pathlib.Path(path)
    frame, X_WB = "base", None
    rows: dict[int, list] = {}
    header = None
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
        if header is None:
            header = [c.strip() for c in line.split(",")]
            if header not in HEADERS.values():
                raise ValueError(f"{path}:{number}: expected the header 'demo,t,x,y,z' or 'demo,t,x,y,z,qw,qx,qy,qz', "
                                 f"got {line!r}")
            continue
        fields = [c.strip() for c in line.split(",")]
        if len(fields) != len(header):
            raise ValueError(f"{path}:{number}: expected {len(header)} comma-separated fields, got {len(fields)}")
        if len(fields) > 5 and any(fields[5:]) and not all(fields[5:]):
            raise ValueError(f"{path}:{number}: give all four of qw,qx,qy,qz or none: {line!r}")
        try:
            index = int(fields[0])
            values = [float(v) if v else np.nan for v in fields[1:]]
        except ValueError:
            raise ValueError(f"{path}:{number}: not numbers: {line!r}") from None
        if np.any(np.isnan(values[1:4])):
            raise ValueError(f"{path}:{number}: a sample needs its position x,y,z: {line!r}")
        rows.setdefault(index, []).append(values)
    if not rows:
        raise ValueError(f"{path}: no demonstration samples found")
    indices = sorted(rows)
    if indices != list(range(len(indices))):
        raise ValueError(f"{path}: demonstration indices must be 0..{len(indices) - 1}, got {indices}")
    paths, times, orientations = [], [], []
    for index in indices:
        data = np.asarray(rows[index])
        paths.append(data[:, 1:4])
        times.append(None if np.any(np.isnan(data[:, 0])) else data[:, 0])
        recorded = ~np.isnan(data[:, 4:8]).any(axis=1) if data.shape[1] > 4 else np.zeros(len(data), dtype=bool)
        if recorded.any() and not recorded.all():
            raise ValueError(f"{path}: demonstration {index} has orientations on some of its rows only")
        orientations.append(data[:, 4:8] if recorded.all() else None)
    try:
        return Demonstrations(paths=paths, times=times, frame=frame, X_WB=X_WB, orientations=orientations)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
