"""Scenarios: one typed YAML file holds the scene *and* the task, loaded with ``yaml_load_typed``.

A scenario file (``fml_drake/models/scenarios/<name>.scenario.yaml``, or any file of your own)
has these top-level keys, each a dataclass below::

    robot:             # the arm: a shipped description (models/robots/) or a file, where it stands
    directives:        # Drake model directives: the table, boxes (pydrake ModelDirective)
    task:              # what is taught and asked: demonstrations, start, goal, late obstacles
    learner:           # the learner's parameters: the fields of fml_drake.FmlConfig, its defaults
    workspace:         # how the Drake layer sets the learner on the scene: grid resolution, Eq. 7 margin
    motion:            # tool speed and acceleration of the planned motions
    cameras:           # RGB-D cameras in the cell (Drake CameraConfig each; the shipped scenes have two)
    perception:        # how the station learns of late obstacles: perceived by the cameras, or announced

Everything is in the world frame W, which is also the planner's grid frame (see
:mod:`fml_drake.models`), in metres and seconds. Model instances whose names start with
``late_`` are obstacles absent while teaching; ``task.late_obstacles`` says when each appears,
in seconds after the motion starts (0: before the first plan; a later time: while the arm
moves). A ``late_`` model the task does not list appears at 0.

Loading validates what the schema cannot (shapes, names, enum-like strings, the learner's
ranges: :class:`~fml_drake.FmlConfig` checks its own) and names the file and the field in every
error, so a typo fails at load time, not half-way through a simulation.
"""

import dataclasses as dc
import typing

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective
from pydrake.systems.sensors import CameraConfig

from fml_drake._deprecation import warn_deprecated
from fml_drake.config import FmlConfig
from fml_drake.models import robot_path, scenario_path
from fml_drake.systems.perception.cameras import check_camera_config

__all__ = [
    "DemonstrationTask",
    "GoalChange",
    "LateObstacle",
    "MovingObstacle",
    "MotionConfig",
    "Scenario",
    "Task",
    "WorkspaceConfig",
    "PerceptionConfig",
    "LATE_OBSTACLE_MODES",
    "TEACH_FROM",
    "TOOL_ORIENTATIONS",
    "EQ7_MARGINS",
    "LATE_PREFIX",
    "Robot",
    "load_robot",
    "robot_field_aliases",
    "load_scenario",
    "dump_scenario",
    "late_model_names",
]

LATE_PREFIX = "late_"
# How the station learns of a late obstacle: from its cameras (the obstacle is a body of the
# simulated plant moved into place at its time), or told by the scenario at its time (the model
# handed to the planner and the check; for comparison).
LATE_OBSTACLE_MODES = ("perceived", "announced")
# the arm description a scenario without a robot block uses (models/robots/default.robot.yaml)
DEFAULT_ROBOT = "default"
# Where each taught move starts: the arm's home pose (the hand path begins at the tool), or the
# move's first via-point (the arm placed there by inverse kinematics, as in the paper's runs).
TEACH_FROM = ("home", "first_via_point")
# How the planned motions turn the tool: "held", the orientation the tool has when a motion
# starts (turned only where the goal needs a tilted tool); "learned", the orientations the
# demonstrations recorded near the path (fml_drake.orientation), blended to the goal's.
TOOL_ORIENTATIONS = ("held", "learned")
# How far Eq. 7 slows F round the obstacles: "core", the learner's default (obstacle_aoi = aoi
# cells); "paper", the paper's FM² saturation (obstacle_aoi = sat² · the grid's largest obstacle
# distance), see fml_drake.systems.runs.pipeline.obstacle_aoi_for.
EQ7_MARGINS = ("core", "paper")
# 0.2.0's learner block held these two settings of the Drake layer; 0.3.0 moved them to workspace:
_MOVED_TO_WORKSPACE = ("resolution", "eq7_margin")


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
        if self.via_rpy_deg is None:
            return None
        return [RotationMatrix(RollPitchYaw(np.radians(rpy))) for rpy in np.asarray(self.via_rpy_deg, dtype=float)]


@dc.dataclass
class Robot:
    """The arm: one place for everything that is the arm (a scenario's ``robot:`` block).

    A shipped description (``models/robots/<name>.robot.yaml``) or a file gives every field;
    a scenario's block names one in ``description`` and sets what differs (where the arm
    stands, its home). Fields left out (None, or an empty list or mapping) come from the description.

    Args:
        description: the shipped name or file of the description that fills the fields left out.
        model: the arm's model file (a ``package://`` URL or a path).
        name: its model instance name.
        base_frame: the frame welded to ``parent`` (B).
        parent: the frame the base is welded to (default ``world``).
        X_PB: the base's pose in ``parent``.
        tool_frame: the frame the planner moves (E), a frame of the model; with a non-zero
            ``tool_offset`` (m, in that frame) E is a frame added that far from it.
        home: joint name -> position (rad): the default configuration.
        pd_stiffness, pd_damping: joint PD gains of the station, one per actuator (N m/rad, N m s/rad).
        teaching_damping: joint damping of the compliant arm while it is taught, one per joint (N m s/rad).
        max_joint_velocity, max_joint_acceleration: limits of differential IK, one per joint
            (rad/s, rad/s^2); left out: the model's velocity limits, no acceleration limit.
        posture_gain: for an arm with more than six joints, how hard differential IK pulls the
            spare joints towards ``home`` (1/s; None: 0).
    """

    description: str = ""
    model: typing.Optional[str] = None
    name: typing.Optional[str] = None
    base_frame: typing.Optional[str] = None
    parent: typing.Optional[str] = None
    X_PB: typing.Optional[Transform] = None
    tool_frame: typing.Optional[str] = None
    # plain Lists and Dicts (empty: not set): Drake 1.51's yaml_load_typed cannot make an
    # Optional[List] or Optional[Dict]
    tool_offset: typing.List[float] = dc.field(default_factory=list)
    home: typing.Dict[str, float] = dc.field(default_factory=dict)
    pd_stiffness: typing.List[float] = dc.field(default_factory=list)
    pd_damping: typing.List[float] = dc.field(default_factory=list)
    teaching_damping: typing.List[float] = dc.field(default_factory=list)
    max_joint_velocity: typing.List[float] = dc.field(default_factory=list)
    max_joint_acceleration: typing.List[float] = dc.field(default_factory=list)
    posture_gain: typing.Optional[float] = None

    REQUIRED = ("model", "name", "base_frame", "tool_frame", "home", "pd_stiffness", "pd_damping", "teaching_damping")

    def directives(self) -> list:
        """The model directives that add this arm and weld its base."""
        add = ModelDirective(add_model=AddModel(name=self.name, file=self.model,
                                                default_joint_positions={k: [float(v)] for k, v in self.home.items()}))
        weld = ModelDirective(add_weld=AddWeld(parent=self.parent, child=f"{self.name}::{self.base_frame}",
                                               X_PC=self.X_PB))
        return [add, weld]

    @property
    def tool_offset_m(self) -> np.ndarray:
        return np.zeros(3) if _unset(self.tool_offset) else np.asarray(self.tool_offset, dtype=float)

    @property
    def has_tool_offset(self) -> bool:
        """Whether the tool E is a frame added at ``tool_offset`` from ``tool_frame``."""
        return bool(np.any(self.tool_offset_m != 0.0))


def load_robot(name_or_file) -> Robot:
    """A complete arm description: a shipped name (``"default"``) or a file, with what it names in
    its own ``description`` filled in."""
    path = robot_path(name_or_file)
    return _completed(_typed(Robot, path), str(path), depth=1)


def _completed(robot: Robot, source: str, depth: int) -> Robot:
    if robot.description:
        if depth > 3:
            raise ValueError(f"{source}: robot descriptions name each other in a loop ({robot.description!r})")
        base = _completed(_typed(Robot, robot_path(robot.description)), str(robot_path(robot.description)), depth + 1)
        robot = dc.replace(base, **{f.name: getattr(robot, f.name) for f in dc.fields(Robot)
                                    if f.name != "description" and not _unset(getattr(robot, f.name))})
    if robot.parent is None:
        robot.parent = "world"
    if robot.X_PB is None:
        robot.X_PB = Transform()
    missing = [name for name in Robot.REQUIRED if _unset(getattr(robot, name))]
    if missing and depth == 1:
        raise ValueError(f"{source}: the robot description has no {', '.join(missing)}")
    return robot


def robot_field_aliases(module: str, names: dict):
    """A module ``__getattr__`` for 0.1.0's arm constants that now are fields of the arm's
    description (old name -> field): they warn and give the shipped default arm's values."""
    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        field = names[name]
        warn_deprecated(f"{module}.{name}", f"the robot description's {field} "
                        f"(fml_drake.systems.scenario.schema.load_robot('default').{field})", since="0.2.0", removed_in="0.4.0")
        return tuple(getattr(load_robot(DEFAULT_ROBOT), field))

    return __getattr__


def _unset(value) -> bool:
    return value is None or (isinstance(value, (dict, list)) and not value)


def _typed(schema, path):
    try:
        return yaml_load_typed(schema=schema, filename=str(path))
    except RuntimeError as error:  # unknown keys, wrong types: Drake's message names the key
        raise ValueError(f"{path}: {error}") from None
    except ValueError as error:  # a number that is not one ('fast'): Python's message names the value
        raise ValueError(f"{path}: {error}") from None
    except yaml.YAMLError as error:  # not YAML at all: the parser's message says where
        raise ValueError(f"{path} is not valid YAML: {' '.join(str(error).split())}") from None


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
class MovingObstacle:
    """A ``late_*`` model that appears and then moves along a path at a constant speed.

    The body appears at ``appears_at`` where the directives weld it, then travels in straight
    lines through each waypoint in turn at ``speed`` and stops at the last one; its orientation
    stays the weld's. The station moves it as a free body of the simulated plant (gravity off),
    so the physics and the cameras see it move.

    Args:
        model: the model instance's name (starts with ``late_``).
        appears_at: seconds after the motion starts when it appears (0: before the first plan).
        waypoints: (n >= 1, 3) positions of the welded body's origin in W, m, in order.
        speed: m/s along the path.
    """

    model: str = ""
    appears_at: float = 0.0
    waypoints: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 3)))
    speed: float = 0.05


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
        moving_obstacles: ``late_*`` models that appear, then move (:class:`MovingObstacle`).
    """

    demonstrations: typing.List[DemonstrationTask] = dc.field(default_factory=list)
    teach_from: str = "home"
    teaching_time_step: float = 0.002
    orientation: str = "held"
    start: typing.Optional[np.ndarray] = None
    goal: np.ndarray = dc.field(default_factory=lambda: np.full(3, np.nan))
    goal_changes: typing.List[GoalChange] = dc.field(default_factory=list)
    late_obstacles: typing.List[LateObstacle] = dc.field(default_factory=list)
    moving_obstacles: typing.List[MovingObstacle] = dc.field(default_factory=list)


@dc.dataclass
class WorkspaceConfig:
    """How the Drake layer sets the learner on the scene: the settings of a run that are not the
    learner's parameters (those are the ``learner:`` block, an :class:`~fml_drake.FmlConfig`).

    Args:
        resolution: cell size of the planner's grid, m (the grid is the paper's 1.5 m cube).
        eq7_margin: how far Eq. 7 slows F round the scene's obstacles (see ``EQ7_MARGINS``):
            ``"core"``, the learner's own ``obstacle_aoi`` (None: ``aoi`` cells); ``"paper"``, the
            paper's FM² saturation, an ``obstacle_aoi`` each run works out from the scene's
            obstacles (then the learner block leaves ``obstacle_aoi`` out).
    """

    resolution: float = 0.01
    eq7_margin: str = "core"


@dc.dataclass
class PerceptionConfig:
    """How the station learns of the ``late_*`` obstacles (see :mod:`fml_drake.systems.perception`).

    Args:
        late_obstacles: ``"perceived"`` (the cameras see them once they are moved into place:
            the planner and the check know only what was seen) or ``"announced"`` (the scenario
            hands their models to the planner and the check at their time); see
            ``LATE_OBSTACLE_MODES``. Perceiving needs ``cameras``.
        dilation: m, perceived cells grow by this radius (sensor noise, quantisation).
        announced_dilation: m, announced obstacles enter the planner's map grown by this radius
            (the arm's width about the tool: the planned tool path then keeps the links near the
            tool clear of them). A plan the grown map leaves no path for is made on the map with
            the obstacles as they are; the whole-arm check always uses the true geometry. 0: as
            they are.
        support_height: m (z in W), the surface objects stand on (the table top): a perceived
            cell fills its column down to it (a camera sees an object's top and sides, not
            its inside). None fills nothing.
    """

    late_obstacles: str = "perceived"
    dilation: float = 0.01
    announced_dilation: float = 0.0
    support_height: typing.Optional[float] = None

    @property
    def perceives(self) -> bool:
        return self.late_obstacles == "perceived"


def _yaml_schema_of(config_class, name: str):
    """A plain dataclass with ``config_class``'s fields, types and defaults: what
    ``yaml_load_typed`` reads a block of that class into (:class:`~fml_drake.FmlConfig` is frozen
    and its annotations are strings, which the loader cannot fill)."""
    hints = typing.get_type_hints(config_class)
    return dc.make_dataclass(name, [(f.name, hints[f.name], dc.field(default=f.default))
                                    for f in dc.fields(config_class)])


_LearnerBlock = _yaml_schema_of(FmlConfig, "LearnerBlock")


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
        robot: the arm (a :class:`Robot` block; none: the shipped ``default`` description). Its
            directives come first in ``directives`` once loaded, unless the file's directives
            already add a model of the arm's name (then they place it).
        directives: Drake model directives of the rest of the scene.
        task: what is taught and asked.
        learner: the learner's parameters, an :class:`~fml_drake.FmlConfig` (the file's block
            has its fields and its defaults).
        workspace: the grid's resolution and the Eq. 7 margin (:class:`WorkspaceConfig`).
        motion: speed of the planned motions.
        cameras: the cell's RGB-D cameras, Drake ``CameraConfig`` s (``name``, ``X_PB``, image
            size, ``focal``, depth range ``z_near``/``z_far``, ``fps``), as manipulation's
            scenarios have them; the station renders them headless
            (:mod:`fml_drake.systems.perception`).
        perception: how the station learns of the late obstacles (:class:`PerceptionConfig`).
        name: the scenario's name (set by :func:`load_scenario` from the file name).
    """

    robot: Robot = dc.field(default_factory=Robot)
    directives: typing.List[ModelDirective] = dc.field(default_factory=list)
    task: Task = dc.field(default_factory=Task)
    learner: FmlConfig = dc.field(default_factory=FmlConfig)
    workspace: WorkspaceConfig = dc.field(default_factory=WorkspaceConfig)
    motion: MotionConfig = dc.field(default_factory=MotionConfig)
    cameras: typing.List[CameraConfig] = dc.field(default_factory=list)
    perception: PerceptionConfig = dc.field(default_factory=PerceptionConfig)
    name: str = ""


# A scenario as its file holds it: Scenario's fields, the learner block read into _LearnerBlock
_ScenarioFile = dc.make_dataclass("ScenarioFile", [
    (f.name, _LearnerBlock if f.name == "learner" else f.type,
     dc.field(default_factory=_LearnerBlock if f.name == "learner" else f.default_factory)
     if f.default is dc.MISSING else dc.field(default=f.default))
    for f in dc.fields(Scenario)])


def load_scenario(name_or_file) -> Scenario:
    """Load and validate a scenario by shipped name (``"default"``) or file path.

    Raises:
        FileNotFoundError: neither a shipped name nor an existing file (the shipped names are listed).
        ValueError: the file does not fit the schema or its values are invalid; the message
            names the file.
    """
    if isinstance(name_or_file, Scenario):
        return _with_arm(name_or_file, f"scenario {name_or_file.name!r}")
    path = scenario_path(name_or_file)
    try:
        written = _typed(_ScenarioFile, path)
    except ValueError as error:
        if any(f"'{key}'" in str(error) for key in _MOVED_TO_WORKSPACE):
            raise ValueError(f"{error} (since 0.3.0 the learner block holds FmlConfig's fields; resolution and "
                             f"eq7_margin belong to the workspace block)") from None
        raise
    fields = {f.name: getattr(written, f.name) for f in dc.fields(Scenario)}
    scenario = Scenario(**{**fields, "learner": _learner_config(dc.asdict(written.learner), str(path))})
    if not scenario.name:
        scenario.name = path.name.split(".")[0]
    _with_arm(scenario, str(path))
    _validate(scenario, str(path))
    return scenario


def _learner_config(block: dict, source: str) -> FmlConfig:
    """The learner block as an :class:`~fml_drake.FmlConfig` for the scenario's 3-D grid; its
    errors name the file and the field."""
    try:
        return FmlConfig(**block).check_for(3)
    except (TypeError, ValueError) as error:
        field = str(error).split(" ", 1)[0]
        raise ValueError(f"{source}: learner{'.' if field in block else ': '}{error}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as the text of a scenario file (:func:`load_scenario` reads it back; Drake's
    ``yaml_dump_typed`` cannot write a Scenario itself, its learner being a frozen FmlConfig)."""
    fields = {f.name: getattr(scenario, f.name) for f in dc.fields(Scenario)}
    return yaml_dump_typed(_ScenarioFile(**{**fields, "learner": _LearnerBlock(**scenario.learner.to_dict())}))


def _with_arm(scenario: Scenario, source: str) -> Scenario:
    """Complete the scenario's robot block (once) and put the arm's directives first unless the
    directives add it already."""
    robot = scenario.robot
    if not robot.description and all(_unset(getattr(robot, f.name)) for f in dc.fields(Robot) if f.name != "description"):
        robot.description = DEFAULT_ROBOT
    scenario.robot = _completed(robot, source, depth=1)
    scenario.robot.description = ""
    if not any(d.add_model is not None and d.add_model.name == scenario.robot.name for d in scenario.directives):
        scenario.directives = scenario.robot.directives() + list(scenario.directives)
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
    _validate_moving(scenario, source)
    _validate_workspace(scenario, source)
    _validate_cameras(scenario, source)
    _validate_perception(scenario, source)
    motion = scenario.motion
    if not (motion.max_tool_speed > 0 and motion.max_tool_acceleration > 0 and motion.settle_time >= 0):
        raise ValueError(f"{source}: motion needs max_tool_speed > 0, max_tool_acceleration > 0, settle_time >= 0")


def _validate_moving(scenario: Scenario, source: str) -> None:
    task, late = scenario.task, late_model_names(scenario)
    listed = {obstacle.model for obstacle in task.late_obstacles}
    named = [obstacle.model for obstacle in task.moving_obstacles]
    for i, obstacle in enumerate(task.moving_obstacles):
        where = f"{source}: task.moving_obstacles[{i}]"
        if obstacle.model not in late:
            raise ValueError(f"{where}.model names {obstacle.model!r}, but the directives add no such "
                             f"'{LATE_PREFIX}' model (they add {late})")
        if obstacle.model in listed or named.count(obstacle.model) > 1:
            raise ValueError(f"{where}.model: {obstacle.model!r} is listed more than once in task.late_obstacles "
                             "and task.moving_obstacles")
        if not (np.isfinite(obstacle.appears_at) and obstacle.appears_at >= 0):
            raise ValueError(f"{where}.appears_at must be a time >= 0 s, got {obstacle.appears_at}")
        waypoints = np.asarray(obstacle.waypoints, dtype=float)
        if waypoints.ndim != 2 or waypoints.shape[1] != 3 or len(waypoints) < 1 or not np.all(np.isfinite(waypoints)):
            raise ValueError(f"{where}.waypoints must be a list of at least one [x, y, z] (m, W), "
                             f"got {np.asarray(obstacle.waypoints).tolist()}")
        obstacle.waypoints = waypoints
        if not (np.isfinite(obstacle.speed) and obstacle.speed > 0):
            raise ValueError(f"{where}.speed must be a finite speed > 0 m/s, got {obstacle.speed}")
    if task.moving_obstacles and not scenario.perception.perceives:
        raise ValueError(f"{source}: task.moving_obstacles need perception.late_obstacles: perceived (an announced "
                         "obstacle is welded in place)")


def _validate_cameras(scenario: Scenario, source: str) -> None:
    names = [camera.name for camera in scenario.cameras]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"{source}: cameras: names must be distinct, repeated: {repeated}")
    for camera in scenario.cameras:
        try:
            check_camera_config(camera)
        except ValueError as error:
            raise ValueError(f"{source}: cameras: {error}") from None


def _validate_perception(scenario: Scenario, source: str) -> None:
    perception = scenario.perception
    if perception.late_obstacles not in LATE_OBSTACLE_MODES:
        raise ValueError(f"{source}: perception.late_obstacles must be one of {LATE_OBSTACLE_MODES}, "
                         f"got {perception.late_obstacles!r}")
    if not (np.isfinite(perception.dilation) and perception.dilation >= 0):
        raise ValueError(f"{source}: perception.dilation must be a finite number >= 0 (m), got {perception.dilation}")
    if not (np.isfinite(perception.announced_dilation) and perception.announced_dilation >= 0):
        raise ValueError(f"{source}: perception.announced_dilation must be a finite number >= 0 (m), "
                         f"got {perception.announced_dilation}")
    if perception.support_height is not None and not np.isfinite(perception.support_height):
        raise ValueError(f"{source}: perception.support_height must be a finite height (m) or left out, "
                         f"got {perception.support_height}")
    late = late_model_names(scenario)
    if late and perception.perceives and not scenario.cameras:
        raise ValueError(f"{source}: the late obstacles {late} are to be perceived (perception.late_obstacles: "
                         "perceived, the default) but the scenario has no cameras: add a cameras: block, or set "
                         "perception.late_obstacles: announced")


def _validate_workspace(scenario: Scenario, source: str) -> None:
    workspace = scenario.workspace
    if not (np.isfinite(workspace.resolution) and workspace.resolution > 0):
        raise ValueError(f"{source}: workspace.resolution must be a cell size > 0 m, got {workspace.resolution}")
    if workspace.eq7_margin not in EQ7_MARGINS:
        raise ValueError(f"{source}: workspace.eq7_margin must be one of {EQ7_MARGINS}, got {workspace.eq7_margin!r}")
    if workspace.eq7_margin == "paper" and scenario.learner.obstacle_aoi is not None:
        raise ValueError(f"{source}: learner.obstacle_aoi and workspace.eq7_margin 'paper' both say how far Eq. 7 "
                         "slows F round obstacles; keep one")
