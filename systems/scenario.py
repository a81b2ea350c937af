"""Scenarios: one typed YAML file holds the scene *and* the task, loaded with ``yaml_load_typed``.

A scenario file (``fml_drake/models/scenarios/<name>.scenario.yaml``, or any file of your own)
has four top-level keys, each a dataclass below::

    directives:        # Drake model directives: table, UR3, boxes (pydrake ModelDirective)
    task:              # what is taught and asked: demonstrations, start, goal, late obstacles
    learner:           # FML parameters: grid resolution, sat, aoi, kappa threshold, Eq. 7 margin, anisotropy
    motion:            # tool speed and acceleration of the planned motions

Everything is in the world frame W, which is also the planner's grid frame (see
:mod:`fml_drake.models`), in metres and seconds. Model instances whose names start with
``late_`` are obstacles absent while teaching; ``task.late_obstacles`` says when each appears,
in seconds after the motion starts (0: before the first plan; a later time: while the arm
moves). A ``late_`` model the task does not list appears at 0.

Loading validates what the schema cannot (shapes, names, enum-like strings) and names the file
in every error, so a typo fails at load time, not half-way through a simulation.
"""

import dataclasses as dc
import typing

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective

__all__ = [
    "DemonstrationTask",
    "GoalChange",
    "LateObstacle",
    "LearnerConfig",
    "MotionConfig",
    "Scenario",
    "Task",
    "TEACH_FROM",
    "TOOL_ORIENTATIONS",
    "EQ7_MARGINS",
    "LATE_PREFIX",
    "ROBOT_NAME",
    "load_scenario",
    "late_model_names",
]

ROBOT_NAME = "ur3"
LATE_PREFIX = "late_"
# Where each taught move starts: the arm's home pose (the hand path begins at the tool), or the
# move's first via-point (the arm placed there by inverse kinematics, as in the paper's runs).
TEACH_FROM = ("home", "first_via_point")
# How the planned motions turn the tool: "held", the orientation the tool has when a motion
# starts (turned only where the goal needs a tilted tool); "learned", the orientations the
# demonstrations recorded near the path (fml_drake.orientation), blended to the goal's.
TOOL_ORIENTATIONS = ("held", "learned")
# How far Eq. 7 slows F round the obstacles: "core", the learner's default (obstacle_aoi = aoi
# cells); "paper", the paper's FM² saturation (obstacle_aoi = sat² · the grid's largest obstacle
# distance), see fml_drake.systems.pipeline.obstacle_aoi_for.
EQ7_MARGINS = ("core", "paper")


@dc.dataclass
class DemonstrationTask:
    """One taught move.

    Args:
        via_points: (n >= 1, 3) hand positions in W, m, in order.
        via_rpy_deg: None (the hand holds the tool's orientation), or (n, 3) the tool's
            orientation R_WE at each via-point as roll, pitch, yaw in degrees (Drake's
            ``RollPitchYaw``: R = Rz(yaw) Ry(pitch) Rx(roll)); the hand turns the tool from one
            to the next as it pulls. The home pose's tool, pointing down, is [180, 0, 90].
        speed: the hand's cruising speed, m/s.
        tremor: amplitude of the hand's seeded tremor, m.
        seed: tremor seed (None: the move's index in the task).
    """

    via_points: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    via_rpy_deg: typing.Optional[np.ndarray] = None
    speed: float = 0.12
    tremor: float = 0.0
    seed: typing.Optional[int] = None

    def via_orientations(self) -> list | None:
        """The via-points' tool orientations (RotationMatrix each), or None."""
        from pydrake.math import RollPitchYaw, RotationMatrix

        if self.via_rpy_deg is None:
            return None
        return [RotationMatrix(RollPitchYaw(np.radians(rpy))) for rpy in np.asarray(self.via_rpy_deg, dtype=float)]


@dc.dataclass
class LateObstacle:
    """When a ``late_*`` model instance appears.

    Args:
        model: the model instance's name (starts with ``late_``).
        appears_at: seconds after the motion starts; 0 means before the first plan.
    """

    model: str = ""
    appears_at: float = 0.0


@dc.dataclass
class GoalChange:
    """A new goal given while the arm moves.

    Args:
        at: seconds after the motion starts.
        goal: (3,) the new tool goal in W, m.
    """

    at: float = 0.0
    goal: np.ndarray = dc.field(default_factory=lambda: np.zeros(3))


@dc.dataclass
class Task:
    """What is taught and what is asked.

    Args:
        demonstrations: the taught moves.
        teach_from: ``"home"`` or ``"first_via_point"`` (see ``TEACH_FROM``).
        teaching_time_step: plant step of the teaching simulation, s.
        orientation: ``"held"`` or ``"learned"`` (see ``TOOL_ORIENTATIONS``).
        start: (3,) tool start in W, m; None starts at the scenario's home configuration.
        goal: (3,) tool goal in W, m.
        goal_changes: later goals, in time order.
        late_obstacles: appearance times of the ``late_*`` models.
    """

    demonstrations: typing.List[DemonstrationTask] = dc.field(default_factory=list)
    teach_from: str = "home"
    teaching_time_step: float = 0.002
    orientation: str = "held"
    start: typing.Optional[np.ndarray] = None
    goal: np.ndarray = dc.field(default_factory=lambda: np.full(3, np.nan))
    goal_changes: typing.List[GoalChange] = dc.field(default_factory=list)
    late_obstacles: typing.List[LateObstacle] = dc.field(default_factory=list)


@dc.dataclass
class LearnerConfig:
    """FML parameters (the paper's 3-D values by default).

    Args:
        resolution: grid cell size, m (the grid is the paper's 1.5 m cube).
        sat: speed of cells without experience.
        aoi: tube radius round each path, cells.
        kappa_threshold: a checked plan with κ below it is auto-learned.
        eq7_margin: ``"core"`` or ``"paper"`` (see ``EQ7_MARGINS``).
        anisotropy: direction-aware FML's along/across speed ratio ``a`` (1: the paper's
            isotropic FML). The default, 4, reproduces the experiments' taught moves at 9.0 mm
            DTW per point against isotropic FML's 20.1 and keeps every experiment's κ on the
            paper's side of 0.6; a = 25 reproduces no closer (13.1 mm) and after auto-learning
            experiment 3's same query stays below the threshold (docs/fast_planning.md).
    """

    resolution: float = 0.01
    sat: float = 0.25
    aoi: float = 5.0
    kappa_threshold: float = 0.6
    eq7_margin: str = "core"
    anisotropy: float = 4.0


@dc.dataclass
class MotionConfig:
    """How fast planned motions run.

    Args:
        max_tool_speed: tool speed where F = 1, m/s.
        max_tool_acceleration: tool acceleration from and to rest, m/s^2.
        settle_time: seconds simulated after the goal is reached.
    """

    max_tool_speed: float = 0.12
    max_tool_acceleration: float = 0.25
    settle_time: float = 0.5


@dc.dataclass
class Scenario:
    """A scene and its task, as one typed YAML file describes them (see the module docstring).

    Args:
        directives: Drake model directives; one model instance must be named ``ur3``.
        task: what is taught and asked.
        learner: FML parameters.
        motion: speed of the planned motions.
        name: the scenario's name (set by :func:`load_scenario` from the file name).
    """

    directives: typing.List[ModelDirective] = dc.field(default_factory=list)
    task: Task = dc.field(default_factory=Task)
    learner: LearnerConfig = dc.field(default_factory=LearnerConfig)
    motion: MotionConfig = dc.field(default_factory=MotionConfig)
    name: str = ""


def load_scenario(name_or_file) -> Scenario:
    """Load and validate a scenario by shipped name (``"default"``) or file path.

    Raises:
        FileNotFoundError: neither a shipped name nor an existing file (the shipped names are listed).
        ValueError: the file does not fit the schema or its values are invalid; the message
            names the file.
    """
    from fml_drake.models import scenario_path

    if isinstance(name_or_file, Scenario):
        return name_or_file
    path = scenario_path(name_or_file)
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except RuntimeError as error:  # unknown keys, wrong types: Drake's message names the key
        raise ValueError(f"{path}: {error}") from None
    except yaml.YAMLError as error:  # not YAML at all: the parser's message says where
        raise ValueError(f"{path} is not valid YAML: {' '.join(str(error).split())}") from None
    if not scenario.name:
        scenario.name = path.name.split(".")[0]
    _validate(scenario, str(path))
    return scenario


def late_model_names(scenario: Scenario) -> list[str]:
    """Names of the ``late_*`` model instances the directives add, in file order."""
    return [d.add_model.name for d in scenario.directives
            if d.add_model is not None and d.add_model.name.startswith(LATE_PREFIX)]


def _point(value, what: str, source: str) -> np.ndarray:
    point = np.asarray(value, dtype=float).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f"{source}: {what} must be three finite numbers [x, y, z] (m, W), got {np.asarray(value).tolist()}")
    return point


def _validate(scenario: Scenario, source: str) -> None:
    task = scenario.task
    if not task.demonstrations:
        raise ValueError(f"{source}: task.demonstrations must list at least one demonstration")
    for i, demo in enumerate(task.demonstrations):
        via = np.asarray(demo.via_points, dtype=float)
        if via.ndim != 2 or via.shape[1] != 3 or len(via) < 1 or not np.all(np.isfinite(via)):
            raise ValueError(f"{source}: demonstration {i} needs via_points as a list of [x, y, z]")
        demo.via_points = via
        if demo.via_rpy_deg is not None:
            rpy = np.asarray(demo.via_rpy_deg, dtype=float)
            if rpy.shape != via.shape or not np.all(np.isfinite(rpy)):
                raise ValueError(f"{source}: demonstration {i} needs via_rpy_deg as one [roll, pitch, yaw] (degrees) "
                                 f"per via-point ({len(via)}), got {rpy.tolist()}")
            demo.via_rpy_deg = rpy
        if not (np.isfinite(demo.speed) and demo.speed > 0) or not demo.tremor >= 0:
            raise ValueError(f"{source}: demonstration {i} needs speed > 0 and tremor >= 0")
    if task.teach_from not in TEACH_FROM:
        raise ValueError(f"{source}: task.teach_from must be one of {TEACH_FROM}, got {task.teach_from!r}")
    if task.orientation not in TOOL_ORIENTATIONS:
        raise ValueError(f"{source}: task.orientation must be one of {TOOL_ORIENTATIONS}, got {task.orientation!r}")
    if not task.teaching_time_step > 0:
        raise ValueError(f"{source}: task.teaching_time_step must be positive")
    task.goal = _point(task.goal, "task.goal", source)
    if task.start is not None:
        task.start = _point(task.start, "task.start", source)
    for change in task.goal_changes:
        change.goal = _point(change.goal, "a goal change's goal", source)
        if not change.at > 0:
            raise ValueError(f"{source}: a goal change needs a time at > 0 s, got {change.at}")
    late = late_model_names(scenario)
    for obstacle in task.late_obstacles:
        if obstacle.model not in late:
            raise ValueError(f"{source}: task.late_obstacles names {obstacle.model!r}, but the directives add no such "
                             f"'{LATE_PREFIX}' model (they add {late})")
        if not (np.isfinite(obstacle.appears_at) and obstacle.appears_at >= 0):
            raise ValueError(f"{source}: {obstacle.model} must appear at a time >= 0 s, got {obstacle.appears_at}")
    anisotropy = scenario.learner.anisotropy
    if not (np.isfinite(anisotropy) and anisotropy >= 1.0):
        raise ValueError(f"{source}: learner.anisotropy must be a number >= 1 (1: isotropic FML), got {anisotropy}")
    if scenario.learner.eq7_margin not in EQ7_MARGINS:
        raise ValueError(f"{source}: learner.eq7_margin must be one of {EQ7_MARGINS}, got {scenario.learner.eq7_margin!r}")
    motion = scenario.motion
    if not (motion.max_tool_speed > 0 and motion.max_tool_acceleration > 0 and motion.settle_time >= 0):
        raise ValueError(f"{source}: motion needs max_tool_speed > 0, max_tool_acceleration > 0, settle_time >= 0")
