"""The executed joint trajectory of a run, as a plain CSV file anyone can replay.

Every run (``fml-drake loop``, ``fml-drake experiment``, the pour) writes, for each motion the
simulator executed, the arm's joint positions and velocities at every step of the plant (1 ms),
as the station logged them (``robot_state``)::

    # fml_drake joint trajectory, format 1
    # robot: ur3, model package://fml_drake_models/ur3.urdf
    # plant time step: 0.001 s; positions in rad (m for a prismatic joint), velocities in rad/s (m/s)
    t,q_shoulder_pan_joint,...,q_wrist_3_joint,v_shoulder_pan_joint,...,v_wrist_3_joint
    0,0,-1.5707963,...

One row per plant step, ``t`` in s from the start of the simulation; the ``q_`` and ``v_``
columns follow the plant's position and velocity order of the arm (the names are the plant's,
``MultibodyPlant.GetPositionNames`` without the model prefix or a suffix). Numbers are written with 17
significant digits, so :func:`read_trajectory` gives back the logged values bit for bit.

CSV rather than npz: a spreadsheet, MATLAB, a ROS node or another collision checker reads it with
no numpy; the cost is size (about 0.3 MB per second of motion for six joints), which is small
beside a run's playback files.
"""

from __future__ import annotations

import io
import pathlib
from dataclasses import dataclass

import numpy as np

__all__ = ["FORMAT_LINE", "JointTrajectory", "read_trajectory", "trajectory_of", "write_trajectory"]

FORMAT_LINE = "# fml_drake joint trajectory, format 1"


@dataclass
class JointTrajectory:
    """The arm's executed joints.

    Attributes:
        times: (K,) s, the plant's steps.
        q: (K, nq) joint positions. v: (K, nv) joint velocities.
        position_names, velocity_names: the plant's names of each column (no model prefix).
        robot: the arm's model instance name. model: the file it was added from.
        time_step: s, the plant's step.
    """

    times: np.ndarray
    q: np.ndarray
    v: np.ndarray
    position_names: tuple
    velocity_names: tuple
    robot: str = ""
    model: str = ""
    time_step: float = 0.001


def trajectory_of(scene, execution) -> JointTrajectory:
    """The :class:`JointTrajectory` of an executed motion (an
    :class:`~fml_drake.systems.runs.measures.ExecutionResult`) simulated on ``scene``'s plant (the
    station's :class:`~fml_drake.systems.scenario.scene.Scene`, a discrete plant: its step is the file's)."""
    plant = scene.plant
    names = dict(add_model_instance_prefix=False, always_add_suffix=False)
    if execution.v is None:
        raise ValueError("the execution carries no joint velocities (ExecutionResult.v is None)")
    return JointTrajectory(
        times=np.asarray(execution.times, dtype=float), q=np.asarray(execution.q, dtype=float),
        v=np.asarray(execution.v, dtype=float),
        position_names=tuple(plant.GetPositionNames(scene.robot, **names)),
        velocity_names=tuple(plant.GetVelocityNames(scene.robot, **names)),
        robot=plant.GetModelInstanceName(scene.robot),
        model="" if scene.description is None else scene.description.model, time_step=float(plant.time_step()))


def write_trajectory(path, trajectory: JointTrajectory) -> pathlib.Path:
    """Write ``trajectory`` to ``path`` (the module's format; its folder made if need be)."""
    K, nq, nv = len(trajectory.times), len(trajectory.position_names), len(trajectory.velocity_names)
    if trajectory.q.shape != (K, nq) or trajectory.v.shape != (K, nv):
        raise ValueError(f"a trajectory of {K} times needs q ({K}, {nq}) and v ({K}, {nv}), got {trajectory.q.shape} "
                         f"and {trajectory.v.shape}")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["t"] + [f"q_{n}" for n in trajectory.position_names] + [f"v_{n}" for n in trajectory.velocity_names]
    buffer = io.StringIO()
    buffer.write(f"{FORMAT_LINE}\n# robot: {trajectory.robot}, model {trajectory.model}\n"
                 f"# plant time step: {trajectory.time_step:.17g} s; positions in rad (m for a prismatic joint), "
                 "velocities in rad/s (m/s)\n")
    np.savetxt(buffer, np.column_stack([trajectory.times, trajectory.q, trajectory.v]), delimiter=",", fmt="%.17g",
               header=",".join(header), comments="")
    path.write_text(buffer.getvalue(), encoding="utf-8")
    return path


def read_trajectory(path) -> JointTrajectory:
    """Read a file :func:`write_trajectory` wrote.

    Raises:
        ValueError: not such a file (the first line is not :data:`FORMAT_LINE`), or its columns
            do not match its header (the file is named).
    """
    path = pathlib.Path(path)
    with open(path, encoding="utf-8") as handle:
        lines = [handle.readline() for _ in range(4)]
    if lines[0].strip() != FORMAT_LINE:
        raise ValueError(f"{path} is not a joint trajectory of fml_drake (its first line is not {FORMAT_LINE!r})")
    robot, _, model = lines[1].removeprefix("# robot: ").strip().partition(", model ")
    time_step = float(lines[2].removeprefix("# plant time step: ").split(" s;")[0])
    columns = lines[3].strip().split(",")
    if columns[0] != "t":
        raise ValueError(f"{path}: the header row must start with 't', got {columns[0]!r}")
    position_names = tuple(c[2:] for c in columns[1:] if c.startswith("q_"))
    velocity_names = tuple(c[2:] for c in columns[1:] if c.startswith("v_"))
    if len(position_names) + len(velocity_names) != len(columns) - 1:
        raise ValueError(f"{path}: every column after 't' must be named q_<joint> or v_<joint>, got {columns[1:]}")
    data = np.loadtxt(path, delimiter=",", skiprows=4, ndmin=2)
    if data.shape[1] != len(columns):
        raise ValueError(f"{path}: {data.shape[1]} numbers a row but {len(columns)} columns in the header")
    nq = len(position_names)
    return JointTrajectory(times=data[:, 0], q=data[:, 1:1 + nq], v=data[:, 1 + nq:], position_names=position_names,
                           velocity_names=velocity_names, robot=robot, model=model, time_step=time_step)
