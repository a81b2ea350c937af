"""The station: a scenario's robot cell as one Drake Diagram, planner and whole-arm check inside.

Like manipulation's ``MakeHardwareStation(scenario)``, :func:`MakeStation` builds the whole
simulated cell from a typed :class:`~fml_drake.systems.scenario.schema.Scenario`, as a flat list of
``_Apply…`` steps::

    goal ──▶ FmlPlanner ──X_WE_desired──▶ DifferentialIK ──desired_state──▶ plant (joint PD)
               ▲  │plan                     │joint_positions                  │  ▲
               │  ▼                         ▼                                 │  │ gravity
          check_status ◀── WholeArmCheck ◀──┘                     robot_state ┘  compensation

Exported ports: input ``goal`` (3, W, m); outputs ``robot_state`` (the arm's positions then
velocities), ``X_WE`` (the tool pose, ``RigidTransform``), ``X_WE_desired``,
``joint_positions_commanded``, ``desired_state``, ``plan`` (the current
:class:`~fml_drake.systems.planner.system.Motion`), ``plan_history``
(:class:`~fml_drake.systems.planner.system.PlannerReport`), ``check_status`` and ``check_history``
(:class:`~fml_drake.systems.check.whole_arm.CheckStatus`); per scenario camera
``<camera>_color_image``, ``<camera>_depth_image``, ``<camera>_label_image`` and
``<camera>_X_WD`` (RgbdSensors rendering with VTK on EGL, headless; they render only when a port
is evaluated), and, when the station perceives its late obstacles, ``perceived_occupancy`` (a
:class:`~fml_drake.systems.perception.occupancy.PerceivedMap`, updated at the cameras' rate).

A :class:`Workcell` is what a scenario gives once, before anything is taught: the plants, the
collision checkers of the scene as it is at each stage of the motion (``late_*`` obstacles
appearing), the occupancy grids the learner needs. Teaching, learning and the station all take
it, so a scenario is parsed and its scene built once per run.

Late obstacles, perceived (``perception.late_obstacles: perceived``, the shipped scenes): each
``late_*`` model is a free body of the simulated plant, gravity off, parked 10 m below the table
(out of every camera's range and the arm's reach) until its appearance time, when
:func:`~fml_drake.systems.runs.pipeline.simulate` sets it where the scenario welds it
(:meth:`Station.place_late_obstacles`). The station adds a
:class:`~fml_drake.systems.perception.occupancy.PerceivedOccupancy` on its cameras (the arm's and
the known scene's labels ignored); its ``occupancy`` feeds the planner's map (Eq. 7) and the
check's world (:class:`~fml_drake.systems.check.perceived.PerceivedWorld`): neither is told of a
late obstacle, they know what the cameras saw. Announced (for comparison): the bodies are welded
in place from the start and what changes at their appearance time is what the station is told:
the check's scene stage and the planner's map. Either way the runs score every executed step
against the full true scene, late obstacles included, before and after they appear.
"""

from __future__ import annotations

import dataclasses
import weakref
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import ModelDirectives
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from fml_drake.grid import Grid
from fml_drake.obstacles import occupancy
from fml_drake.planners import replanning_options
from fml_drake.systems.check.perceived import PerceivedWorld
from fml_drake.systems.check.whole_arm import CheckStage, WholeArmCheck
from fml_drake.systems.perception.cameras import add_cameras
from fml_drake.systems.perception.occupancy import OccupancyParams, add_perceived_occupancy, scene_labels
from fml_drake.systems.values import present
from fml_drake.systems.station.control import DifferentialIK, add_first_order_hold
from fml_drake.systems.station.lifetime import release_diagram
from fml_drake.systems.station.moving import MovingTimeline
from fml_drake.systems.planner.system import FmlPlanner, ReplanPolicy
from fml_drake.systems.scenario.schema import Scenario, late_model_names, load_scenario
from fml_drake.systems.scenario.scene import (
    Scene,
    add_scene,
    build_scene,
    make_collision_checker,
    make_controller_plant,
    obstacle_shapes,
    scene_directives,
    workspace_grid,
)

__all__ = ["LatePlacement", "MakeStation", "Station", "ToolPose", "Workcell", "make_workcell", "set_pd_gains",
           "PLANT_TIME_STEP"]

PLANT_TIME_STEP = 0.001  # s, the simulated arm's discrete step
# s a station with moving obstacles holds the arm without a safe plan before it ends blocked
MOVING_BLOCKED_WAIT = 20.0


@dataclass
class Workcell:
    """A scenario's scene, built once: plants, checkers per stage, occupancy grids.

    Attributes:
        scenario: the typed scenario.
        grid: the planner's grid (the paper's 1.5 m cube at ``scenario.workspace.resolution``).
        diagram, scene: a continuous plant with every model (forward kinematics, shapes).
        controller: the arm alone, welded where the scene has it (inverse kinematics).
        appearances: ``late_*`` model name -> seconds after the motion starts when it appears.
        taught: the check stage of the scene as taught (no ``late_*`` model).
        stages: the check stages of the motion, in time order, the first at 0 s.
        taught_occupancy: bool ``grid.shape``, obstacles present while teaching.
        late_occupancy: ``late_*`` name -> bool ``grid.shape`` of its cells.
        placements: a :class:`LatePlacement` per ``late_*`` model: where its body goes, when.
        timelines: a :class:`~fml_drake.systems.station.moving.MovingTimeline` per moving
            obstacle (``task.moving_obstacles``); the check stages leave those models out (they
            are nowhere for long), and the runs score them at their true pose at each step.
    """

    scenario: Scenario
    grid: Grid
    diagram: object
    scene: Scene
    controller: Scene
    appearances: dict
    taught: CheckStage
    stages: tuple
    taught_occupancy: np.ndarray
    late_occupancy: dict
    placements: tuple = ()
    timelines: tuple = ()

    @property
    def moving_models(self) -> tuple:
        """Names of the moving obstacles' models."""
        return tuple(timeline.model for timeline in self.timelines)

    @property
    def perceives(self) -> bool:
        """Whether the station learns of the late obstacles from its cameras (else it is told)."""
        return bool(self.late_occupancy) and self.scenario.perception.perceives

    @property
    def known(self) -> CheckStage:
        """The scene as the station knows it before its motion starts: as taught when it perceives
        its late obstacles (a late obstacle at 0 s is seen by the cameras, not known), else the
        first stage (the late obstacles at 0 s included)."""
        return self.taught if self.perceives else self.stages[0]

    def perceived_world(self) -> PerceivedWorld:
        """A :class:`~fml_drake.systems.check.perceived.PerceivedWorld` on a checker of the scene as
        taught (made on first use, then emptied for each station that asks)."""
        if getattr(self, "_perceived_world", None) is None:
            checker, scene = make_collision_checker(scene_directives(self.scenario, ()), robot=self.scenario.robot)
            self._perceived_world = PerceivedWorld(checker, self.grid, scene)
        else:
            self._perceived_world.checker_for(None)
        return self._perceived_world

    @property
    def full_checker(self):
        """The checker of the scene with every model, late ones included."""
        return self.stages[-1].checker

    def stage_at(self, t: float) -> CheckStage:
        return [stage for stage in self.stages if stage.start <= t + 1e-9][-1]

    def obstacle_schedule(self) -> tuple:
        """``(appears_at, name, mask)`` of every late obstacle, for the planner's map when they are
        announced (none when the station perceives them)."""
        if self.perceives:
            return ()
        return tuple((self.appearances[name], name, mask) for name, mask in self.late_occupancy.items())

    @property
    def all_obstacles(self) -> np.ndarray:
        masks = [self.taught_occupancy] + list(self.late_occupancy.values())
        return np.logical_or.reduce(masks)


def make_workcell(scenario, *, resolution: float | None = None) -> Workcell:
    """Build a scenario's :class:`Workcell` (about a second: a few plants and checkers).

    Args:
        scenario: a Scenario, a shipped name or a scenario file.
        resolution: grid cell size, m (default: the scenario's ``workspace.resolution``).
    """
    scenario = load_scenario(scenario)
    diagram, scene = build_scene(scene_directives(scenario), robot=scenario.robot)
    _, controller = make_controller_plant(scene)
    grid = workspace_grid(scenario.workspace.resolution if resolution is None else resolution)
    late = late_model_names(scenario)
    listed = {obstacle.model: float(obstacle.appears_at)
              for obstacle in list(scenario.task.late_obstacles) + list(scenario.task.moving_obstacles)}
    appearances = {name: listed.get(name, 0.0) for name in late}
    moving = {obstacle.model for obstacle in scenario.task.moving_obstacles}
    checkers = {}

    def stage(start, models):
        if models not in checkers:
            checkers[models] = make_collision_checker(scene_directives(scenario, models), robot=scenario.robot)
        checker, checker_scene = checkers[models]
        return CheckStage(start=start, checker=checker, late_models=models, scene=checker_scene)

    starts = [0.0] + sorted({t for t in appearances.values() if t > 0})
    stages = tuple(stage(start, tuple(n for n in late if appearances[n] <= start and n not in moving))
                   for start in starts)
    non_late = [name for name in scene.obstacle_models if name not in late]
    placements = tuple(_placement(diagram, scene, scenario, name, appearances[name]) for name in late)
    by_model = {placement.model: placement for placement in placements}
    timelines = tuple(MovingTimeline.of(obstacle, by_model[obstacle.model].body, by_model[obstacle.model].X_WB)
                      for obstacle in scenario.task.moving_obstacles)
    return Workcell(
        scenario=scenario, grid=grid, diagram=diagram, scene=scene, controller=controller,
        appearances=appearances, taught=stage(0.0, ()), stages=stages,
        taught_occupancy=occupancy(grid, obstacle_shapes(diagram, scene, models=non_late)),
        late_occupancy={name: occupancy(grid, obstacle_shapes(diagram, scene, models=[name])) for name in late},
        placements=placements, timelines=timelines,
    )


@dataclass(frozen=True)
class LatePlacement:
    """Where a ``late_*`` model's body goes in the simulated plant, and when.

    Attributes:
        model: the model instance's name. appears_at: s after the motion starts.
        body: the name of its body the scenario welds (a free body in a perceiving station).
        X_WB: the body's pose once placed (where the weld puts it).
    """

    model: str
    appears_at: float
    body: str
    X_WB: RigidTransform


def _placement(diagram, scene: Scene, scenario: Scenario, name: str, appears_at: float) -> LatePlacement:
    welds = [d.add_weld for d in scenario.directives
             if d.add_weld is not None and d.add_weld.child.split("::")[0] == name]
    if len(welds) != 1:
        raise ValueError(f"the late obstacle {name!r} must be welded by exactly one directive, found {len(welds)}")
    plant = scene.plant
    body = plant.GetFrameByName(welds[0].child.split("::", 1)[1], plant.GetModelInstanceByName(name)).body()
    context = plant.GetMyContextFromRoot(diagram.CreateDefaultContext())
    return LatePlacement(model=name, appears_at=appears_at, body=body.name(),
                         X_WB=plant.EvalBodyPoseInWorld(context, body))


class ToolPose(LeafSystem):
    """
    .. pydrake_system::

        name: ToolPose
        input_ports:
        - robot_state
        output_ports:
        - X_WE

    Forward kinematics: the tool pose in W (``RigidTransform``) from the robot's state.

    Args:
        plant: the finalized MultibodyPlant. robot: the robot's model instance. tool_frame: E.
    """

    def __init__(self, *, plant, robot, tool_frame):
        super().__init__()
        self._plant, self._robot, self._tool_frame = plant, robot, tool_frame
        self._plant_context = plant.CreateDefaultContext()
        size = plant.num_positions(robot) + plant.num_velocities(robot)
        self._state_port = self.DeclareVectorInputPort("robot_state", BasicVector(size))
        self.DeclareAbstractOutputPort("X_WE", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output):
        x = self._state_port.Eval(context)
        self._plant.SetPositions(self._plant_context, self._robot, x[: self._plant.num_positions(self._robot)])
        output.set_value(self._tool_frame.CalcPoseInWorld(self._plant_context))


@dataclass
class Station:
    """A built station: the diagram and handles on its parts.

    Attributes:
        diagram: the Diagram (ports listed in the module docstring).
        workcell: the scenario's workcell.
        scene: handles on the station's own (discrete) plant.
        planner, check, dik: the FmlPlanner, WholeArmCheck and DifferentialIK systems.
        controller_plant: the arm-only plant differential IK and gravity compensation use.
        q_start: (nq,) the arm's configuration in the default context.
        visualizer: the MeshcatVisualizer (None without meshcat).
        cameras: the scenario's cameras, one :class:`~fml_drake.systems.perception.cameras.CameraRig`
            each (its ``RgbdSensor`` renders only when one of its ports is evaluated).
        perception: the :class:`~fml_drake.systems.perception.occupancy.PerceivedOccupancy` when the
            station perceives its late obstacles, else None.
        meshcat: the Meshcat the visualizer draws in (None without meshcat).

    When the Station is garbage-collected its diagram is released
    (:func:`~fml_drake.systems.station.lifetime.release_diagram`; pydrake would otherwise keep it
    and all it holds alive), or the diagram it was built into (:meth:`built_into`): keep the
    Station while its diagram, systems or contexts are in use.
    """

    diagram: object
    workcell: Workcell
    scene: Scene
    planner: FmlPlanner
    check: WholeArmCheck
    dik: DifferentialIK
    controller_plant: object
    q_start: np.ndarray
    visualizer: object = None
    cameras: tuple = ()
    perception: object = None
    meshcat: object = None

    def __post_init__(self):
        self._released_with_me = [self.diagram]  # what the finalizer releases (it must not refer to self)
        weakref.finalize(self, _release_all, self._released_with_me).atexit = False

    def built_into(self, root) -> None:
        """Say that ``root``, a Diagram built with this station's diagram in it, owns the diagram:
        ``root`` (the station's diagram with it) is released when the Station is collected."""
        self._released_with_me[:] = [root]

    @property
    def perceives(self) -> bool:
        return self.perception is not None

    @property
    def obstacle_event_times(self) -> tuple:
        """Times after 0 s at which :func:`~fml_drake.systems.runs.pipeline.simulate` stops to call
        :meth:`place_late_obstacles`: each appearance, and each moving obstacle's segment ends."""
        if not self.perceives:
            return ()
        times = {p.appears_at for p in self.workcell.placements}
        for timeline in self.workcell.timelines:
            times.update(timeline.event_times)
        return tuple(sorted(t for t in times if t > 0))

    def place_late_obstacles(self, root_context, after: float, until: float) -> None:
        """Move the parked late obstacles that appear in (``after``, ``until``] s into place (a
        perceiving station; :func:`~fml_drake.systems.runs.pipeline.simulate` calls it at each
        of :attr:`obstacle_event_times`, between two ``AdvanceTo``). A moving obstacle whose
        segment starts or ends in that interval is set at its timeline's pose at ``until`` with
        the velocity of the segment that starts there (zero once it has stopped)."""
        if not self.perceives:
            return
        plant = self.scene.plant
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        moving = {timeline.model: timeline for timeline in self.workcell.timelines}
        for placement in self.workcell.placements:
            body = plant.GetBodyByName(placement.body, plant.GetModelInstanceByName(placement.model))
            timeline = moving.get(placement.model)
            if timeline is not None:
                if any(after < t <= until + 1e-12 for t in timeline.event_times):
                    set_moving_body(plant, plant_context, body, timeline, until)
            elif 0 < placement.appears_at and after < placement.appears_at <= until + 1e-12:
                plant.SetFreeBodyPose(plant_context, body, placement.X_WB)
                plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity.Zero())

    def perceived(self, root_context):
        """The station's :class:`~fml_drake.systems.perception.occupancy.PerceivedMap` in a root
        context (None when it does not perceive, or before the first frame)."""
        if not self.perceives:
            return None
        return present(self.perception.GetOutputPort("occupancy").Eval(
            self.perception.GetMyContextFromRoot(root_context)))

    def report(self, root_context):
        """The planner's :class:`~fml_drake.systems.planner.system.PlannerReport` in a root context."""
        return self.planner.GetOutputPort("plan_history").Eval(self.planner.GetMyContextFromRoot(root_context))

    def check_history(self, root_context) -> tuple:
        return self.check.GetOutputPort("check_history").Eval(self.check.GetMyContextFromRoot(root_context))


def _release_all(diagrams) -> None:
    for diagram in diagrams:
        release_diagram(diagram)


def set_moving_body(plant, plant_context, body, timeline: MovingTimeline, t: float) -> None:
    """Put a moving obstacle's free body where its timeline has it at ``t``, with the constant
    spatial velocity of the segment starting there (the plant then carries it along)."""
    plant.SetFreeBodyPose(plant_context, body, timeline.pose_at(t))
    plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity(np.zeros(3), timeline.velocity_at(t)))


def MakeStation(workcell, *, learner, q_start=None, R_WE_goal=None, policy: ReplanPolicy | None = None, meshcat=None,
                time_step: float = PLANT_TIME_STEP, on_plan=None) -> Station:
    """Build the station's Diagram for a scenario (see the module docstring for its ports).

    Args:
        workcell: a :class:`Workcell`, or a Scenario / shipped name / file to build one from.
        learner: the FastMarchingLearner the planner plans with (never modified).
        q_start: (nq,) the arm's configuration in the default context (default: home).
        R_WE_goal: tool orientation at the goal (RotationMatrix; None holds the start's, or with the
            task's learned orientations ends at the demonstrations' final one).
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy` (default constants).
        meshcat: a Meshcat to draw in (None: no visualizer).
        time_step: the plant's step, s.
        on_plan: passed to the FmlPlanner (wall time of each plan, for diagnostics).
    """
    workcell = workcell if isinstance(workcell, Workcell) else make_workcell(workcell)
    policy = ReplanPolicy() if policy is None else policy
    if workcell.timelines and workcell.perceives and not policy.blocked_wait > 0:
        # a moving obstacle may block the way for a while: hold the arm and wait for it to clear
        policy = dataclasses.replace(policy, blocked_wait=MOVING_BLOCKED_WAIT)
    q_start = workcell.scene.q_home.copy() if q_start is None else np.asarray(q_start, dtype=float).copy()
    builder = DiagramBuilder()
    scene = _ApplyPlant(builder, workcell, q_start, time_step)
    cameras = tuple(add_cameras(builder, scene.plant, scene.scene_graph, workcell.scenario.cameras))
    perception = _ApplyPerception(builder, workcell, scene, cameras)
    controller_plant, controller = make_controller_plant(scene, q_default=q_start)
    _ApplyGravityCompensation(builder, scene, controller_plant)
    dik, commanded = _ApplyDifferentialIK(builder, scene, controller_plant, controller, q_start, time_step)
    planner = _ApplyPlanner(builder, workcell, scene, learner, q_start, R_WE_goal, policy, dik, on_plan, perception)
    check = _ApplyWholeArmCheck(builder, workcell, planner, dik, policy, perception)
    tool = _ApplyToolPose(builder, scene)
    visualizer = _ApplyVisualizer(builder, scene, meshcat)
    _ExportPorts(builder, workcell, scene, planner, check, dik, commanded, tool)
    _ExportCameraPorts(builder, cameras)
    if perception is not None:
        builder.ExportOutput(perception.GetOutputPort("occupancy"), "perceived_occupancy")
    diagram = builder.Build()
    diagram.set_name("station")
    return Station(diagram=diagram, workcell=workcell, scene=scene, planner=planner, check=check, dik=dik,
                   controller_plant=controller_plant, q_start=q_start, visualizer=visualizer, cameras=cameras,
                   perception=perception, meshcat=meshcat)


# where a perceiving station parks its late obstacles' bodies until they appear: far below the
# table, beyond every camera's depth range and the arm's reach, one body every 2 m
PARKED_AT = np.array([0.5, 1.0, -10.0])


def _ApplyPlant(builder, workcell: Workcell, q_start, time_step) -> Scene:
    directives, park = scene_directives(workcell.scenario), None
    if workcell.perceives:
        late = {placement.model for placement in workcell.placements}
        directives = ModelDirectives(directives=[
            d for d in directives.directives if d.add_weld is None or d.add_weld.child.split("::")[0] not in late])

        def park(plant, robot):
            for i, placement in enumerate(workcell.placements):
                instance = plant.GetModelInstanceByName(placement.model)
                plant.set_gravity_enabled(instance, False)
                X = placement.X_WB if placement.appears_at <= 0 else RigidTransform(PARKED_AT + [2.0 * i, 0, 0])
                plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName(placement.body, instance), X)

    scene = add_scene(builder, directives, robot=workcell.scenario.robot, time_step=time_step, before_finalize=park)
    scene.plant.SetDefaultPositions(scene.robot, q_start)
    set_pd_gains(scene)
    return scene


def _ApplyPerception(builder, workcell: Workcell, scene: Scene, cameras):
    """The cameras' occupancy on the learner's grid, when the station perceives its late obstacles
    (None otherwise): every model's labels ignored but the late obstacles'."""
    if not workcell.perceives:
        return None
    plant = scene.plant
    late = {placement.model for placement in workcell.placements}
    known = [plant.GetModelInstanceName(ModelInstanceIndex(i)) for i in range(plant.num_model_instances())]
    ignore = scene_labels(plant, scene.scene_graph, [name for name in known if name not in late])
    config = workcell.scenario.perception
    params = OccupancyParams(dilation=config.dilation, support_height=config.support_height)
    # with moving obstacles, cells seen free again are forgotten (else a moving body leaves a trail)
    system, _ = add_perceived_occupancy(builder, cameras, grid=workcell.grid, ignore_labels=ignore, params=params,
                                        forget=bool(workcell.timelines))
    return system


def set_pd_gains(scene: Scene) -> None:
    """The joint PD gains of the arm's description on the plant's actuators (after ``Finalize()``:
    only then do the actuators exist)."""
    robot = scene.description
    actuators = scene.plant.GetJointActuatorIndices(scene.robot)
    if not len(robot.pd_stiffness) == len(robot.pd_damping) == len(actuators):
        raise ValueError(f"the robot {robot.name!r} has {len(actuators)} actuators but {len(robot.pd_stiffness)} "
                         f"pd_stiffness and {len(robot.pd_damping)} pd_damping values")
    for actuator_index, kp, kd in zip(actuators, robot.pd_stiffness, robot.pd_damping):
        scene.plant.get_joint_actuator(actuator_index).set_controller_gains(PdControllerGains(p=kp, d=kd))


def _ApplyGravityCompensation(builder, scene: Scene, controller_plant) -> None:
    gravity = builder.AddSystem(InverseDynamics(controller_plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    gravity.set_name("gravity_compensation")
    builder.Connect(scene.plant.get_state_output_port(scene.robot), gravity.get_input_port_estimated_state())
    builder.Connect(gravity.get_output_port_generalized_force(), scene.plant.get_actuation_input_port(scene.robot))


def _ApplyDifferentialIK(builder, scene: Scene, controller_plant, controller: Scene, q_start, time_step):
    robot = scene.description
    dik = builder.AddSystem(DifferentialIK(
        plant=controller_plant, tool_frame=controller.tool_frame, q_start=q_start, q_nominal=scene.q_home,
        posture_gain=robot.posture_gain or 0.0, velocity_limits=robot.max_joint_velocity or None,
        acceleration_limits=robot.max_joint_acceleration or None))
    dik.set_name("differential_ik")
    commanded = add_first_order_hold(builder, dik, time_step)
    builder.Connect(commanded.get_output_port(), scene.plant.get_desired_state_input_port(scene.robot))
    return dik, commanded


def _is_fml(learner) -> bool:
    """Whether the station's planner is an FML learner, whose planning settings and map the
    station sets; the campaign's peers (DMP, trajectory optimisation, ProMP, the straight line)
    answer ``plan`` and ``add_obstacles`` only."""
    return hasattr(learner, "set_planning")


def corridor_learner(learner, *, moving: bool = False):
    """A copy of ``learner`` set as the station plans (``learner`` itself if it is set so
    already; the learner given is left as it is): each start by its corridor, the experience
    region off (``region_budget`` 0); among moving bodies (``moving``), where one goal's
    planner is repaired after each change, also :func:`fml_drake.planners.replanning_options`
    (coarse blocks of 3 cells at 150³, an exact budget of 50 k cells).

    A station's plans mostly come each on a map of its own (the scene's obstacles added, an
    obstacle that appeared, a colliding region, a moving body seen again), where a start's
    corridor costs less than the experience region's wave, which is marched once per goal and
    map. The finer blocks pay where the planner is repaired and the start is far from the goal
    (change -> plan 90 ms against 180 ms direction-aware, docs/replanning.md); on fresh maps
    and new goals they cost more than they save (ten campaign scenes: the runs' median plan
    time 0.67 s against 0.47 s, docs/campaign.md), so the static station keeps the default
    blocks. A planner with no such settings (the campaign's peers: DMP, trajectory optimisation,
    ProMP, the straight line) is returned as it is."""
    if not _is_fml(learner):
        return learner
    options = replanning_options(learner.grid.shape) if moving else {"region_budget": 0}
    config = learner.config
    if all(getattr(config, key) == value for key, value in options.items()):
        return learner
    return learner.derived(**options)


def _ApplyPlanner(builder, workcell: Workcell, scene: Scene, learner, q_start, R_WE_goal, policy, dik,
                  on_plan, perception) -> FmlPlanner:
    motion = workcell.scenario.motion
    moving = bool(workcell.timelines) and perception is not None
    learner = corridor_learner(learner, moving=moving)
    # the announced obstacles grow in an FML map; a planner with an obstacle model of its own
    # (the campaign's peers: DMP's coupling terms take the obstacles' centres) is told them as they are
    dilation = workcell.scenario.perception.announced_dilation if _is_fml(learner) else 0.0
    planner = builder.AddSystem(FmlPlanner(
        learner=learner, initial_pose=scene.X_WE(q_start), R_WE_goal=R_WE_goal, max_speed=motion.max_tool_speed,
        max_acceleration=motion.max_tool_acceleration, policy=policy, obstacle_schedule=workcell.obstacle_schedule(),
        plant=scene.plant, robot=scene.robot, tool_frame=scene.tool_frame, on_plan=on_plan,
        orientation=workcell.scenario.task.orientation, perceives=perception is not None, repairs=moving,
        obstacle_dilation=dilation))
    planner.set_name("fml_planner")
    builder.Connect(scene.plant.get_state_output_port(scene.robot), planner.GetInputPort("robot_state"))
    if perception is not None:
        builder.Connect(perception.GetOutputPort("occupancy"), planner.GetInputPort("perceived_occupancy"))
    builder.Connect(planner.GetOutputPort("X_WE_desired"), dik.GetInputPort("X_AE_desired"))
    return planner


def _ApplyWholeArmCheck(builder, workcell: Workcell, planner: FmlPlanner, dik: DifferentialIK, policy,
                        perception) -> WholeArmCheck:
    if perception is None:
        check = builder.AddSystem(WholeArmCheck(stages=workcell.stages, dik=dik, policy=policy))
    else:
        check = builder.AddSystem(WholeArmCheck(stages=(workcell.taught,), dik=dik, policy=policy,
                                                perceived=workcell.perceived_world()))
        builder.Connect(perception.GetOutputPort("occupancy"), check.GetInputPort("perceived_occupancy"))
    check.set_name("whole_arm_check")
    builder.Connect(planner.GetOutputPort("plan"), check.GetInputPort("plan"))
    builder.Connect(planner.GetOutputPort("X_WE_desired"), check.GetInputPort("X_WE_desired"))
    builder.Connect(dik.GetOutputPort("joint_positions"), check.GetInputPort("joint_positions_commanded"))
    builder.Connect(check.GetOutputPort("check_status"), planner.GetInputPort("check_status"))
    return check


def _ApplyToolPose(builder, scene: Scene) -> ToolPose:
    tool = builder.AddSystem(ToolPose(plant=scene.plant, robot=scene.robot, tool_frame=scene.tool_frame))
    tool.set_name("tool_pose")
    builder.Connect(scene.plant.get_state_output_port(scene.robot), tool.GetInputPort("robot_state"))
    return tool


def _ApplyVisualizer(builder, scene: Scene, meshcat):
    if meshcat is None:
        return None
    return MeshcatVisualizer.AddToBuilder(builder, scene.scene_graph, meshcat, MeshcatVisualizerParams())


def _ExportPorts(builder, workcell: Workcell, scene: Scene, planner, check, dik, commanded, tool) -> None:
    builder.ExportInput(planner.GetInputPort("goal_position"), "goal")
    builder.ExportOutput(scene.plant.get_state_output_port(scene.robot), "robot_state")
    builder.ExportOutput(tool.GetOutputPort("X_WE"), "X_WE")
    builder.ExportOutput(planner.GetOutputPort("X_WE_desired"), "X_WE_desired")
    builder.ExportOutput(dik.GetOutputPort("joint_positions"), "joint_positions_commanded")
    builder.ExportOutput(commanded.get_output_port(), "desired_state")
    for timeline in workcell.timelines if workcell.perceives else ():
        # the moving bodies' true state (quaternion, position, angular then linear velocity), scored per step
        instance = scene.plant.GetModelInstanceByName(timeline.model)
        builder.ExportOutput(scene.plant.get_state_output_port(instance), f"{timeline.model}_state")
    for name in ("plan", "plan_history"):
        builder.ExportOutput(planner.GetOutputPort(name), name)
    for name in ("check_status", "check_history"):
        builder.ExportOutput(check.GetOutputPort(name), name)


def _ExportCameraPorts(builder, cameras) -> None:
    """Each camera's images and pose as ``<camera>_color_image``, ``<camera>_depth_image``,
    ``<camera>_label_image`` and ``<camera>_X_WD``."""
    for rig in cameras:
        sensor = rig.sensor
        builder.ExportOutput(sensor.color_image_output_port(), f"{rig.name}_color_image")
        builder.ExportOutput(sensor.depth_image_32F_output_port(), f"{rig.name}_depth_image")
        builder.ExportOutput(sensor.label_image_output_port(), f"{rig.name}_label_image")
        builder.ExportOutput(sensor.body_pose_in_world_output_port(), f"{rig.name}_X_WD")
