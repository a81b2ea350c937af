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
is evaluated, and nothing in the station reads them yet: late obstacles are still announced by
the scenario).

A :class:`Workcell` is what a scenario gives once, before anything is taught: the plants, the
collision checkers of the scene as it is at each stage of the motion (``late_*`` obstacles
appearing), the occupancy grids the learner needs. Teaching, learning and the station all take
it, so a scenario is parsed and its scene built once per run.

Late obstacles: their bodies are in the simulated plant from the start (a welded body cannot
be added to a running simulation); what changes at their appearance time is what the station
knows: the check's scene and the planner's map. The tests check every executed step against the
full scene, late obstacles included, so the arm touched none of them, before or after.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from fml_drake.grid import Grid
from fml_drake.obstacles import occupancy
from fml_drake.systems.check.whole_arm import CheckStage, WholeArmCheck
from fml_drake.systems.perception.cameras import add_cameras
from fml_drake.systems.station.control import DifferentialIK, add_first_order_hold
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

__all__ = ["MakeStation", "Station", "ToolPose", "Workcell", "make_workcell", "set_pd_gains", "PLANT_TIME_STEP"]

PLANT_TIME_STEP = 0.001  # s, the simulated arm's discrete step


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

    @property
    def full_checker(self):
        """The checker of the scene with every model, late ones included."""
        return self.stages[-1].checker

    def stage_at(self, t: float) -> CheckStage:
        return [stage for stage in self.stages if stage.start <= t + 1e-9][-1]

    def obstacle_schedule(self) -> tuple:
        """``(appears_at, name, mask)`` of every late obstacle, for the planner's map."""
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
    listed = {obstacle.model: float(obstacle.appears_at) for obstacle in scenario.task.late_obstacles}
    appearances = {name: listed.get(name, 0.0) for name in late}
    checkers = {}

    def stage(start, models):
        if models not in checkers:
            checkers[models] = make_collision_checker(scene_directives(scenario, models), robot=scenario.robot)
        checker, checker_scene = checkers[models]
        return CheckStage(start=start, checker=checker, late_models=models, scene=checker_scene)

    starts = [0.0] + sorted({t for t in appearances.values() if t > 0})
    stages = tuple(stage(start, tuple(n for n in late if appearances[n] <= start)) for start in starts)
    non_late = [name for name in scene.obstacle_models if name not in late]
    return Workcell(
        scenario=scenario, grid=grid, diagram=diagram, scene=scene, controller=controller,
        appearances=appearances, taught=stage(0.0, ()), stages=stages,
        taught_occupancy=occupancy(grid, obstacle_shapes(diagram, scene, models=non_late)),
        late_occupancy={name: occupancy(grid, obstacle_shapes(diagram, scene, models=[name])) for name in late},
    )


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

    def report(self, root_context):
        """The planner's :class:`~fml_drake.systems.planner.system.PlannerReport` in a root context."""
        return self.planner.GetOutputPort("plan_history").Eval(self.planner.GetMyContextFromRoot(root_context))

    def check_history(self, root_context) -> tuple:
        return self.check.GetOutputPort("check_history").Eval(self.check.GetMyContextFromRoot(root_context))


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
    q_start = workcell.scene.q_home.copy() if q_start is None else np.asarray(q_start, dtype=float).copy()
    builder = DiagramBuilder()
    scene = _ApplyPlant(builder, workcell, q_start, time_step)
    cameras = tuple(add_cameras(builder, scene.plant, scene.scene_graph, workcell.scenario.cameras))
    controller_plant, controller = make_controller_plant(scene, q_default=q_start)
    _ApplyGravityCompensation(builder, scene, controller_plant)
    dik, commanded = _ApplyDifferentialIK(builder, scene, controller_plant, controller, q_start, time_step)
    planner = _ApplyPlanner(builder, workcell, scene, learner, q_start, R_WE_goal, policy, dik, on_plan)
    check = _ApplyWholeArmCheck(builder, workcell, planner, dik, policy)
    tool = _ApplyToolPose(builder, scene)
    visualizer = _ApplyVisualizer(builder, scene, meshcat)
    _ExportPorts(builder, scene, planner, check, dik, commanded, tool)
    _ExportCameraPorts(builder, cameras)
    diagram = builder.Build()
    diagram.set_name("station")
    return Station(diagram=diagram, workcell=workcell, scene=scene, planner=planner, check=check, dik=dik,
                   controller_plant=controller_plant, q_start=q_start, visualizer=visualizer, cameras=cameras)


def _ApplyPlant(builder, workcell: Workcell, q_start, time_step) -> Scene:
    scene = add_scene(builder, scene_directives(workcell.scenario), robot=workcell.scenario.robot, time_step=time_step)
    scene.plant.SetDefaultPositions(scene.robot, q_start)
    set_pd_gains(scene)
    return scene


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


def _ApplyPlanner(builder, workcell: Workcell, scene: Scene, learner, q_start, R_WE_goal, policy, dik,
                  on_plan) -> FmlPlanner:
    motion = workcell.scenario.motion
    planner = builder.AddSystem(FmlPlanner(
        learner=learner, initial_pose=scene.X_WE(q_start), R_WE_goal=R_WE_goal, max_speed=motion.max_tool_speed,
        max_acceleration=motion.max_tool_acceleration, policy=policy, obstacle_schedule=workcell.obstacle_schedule(),
        plant=scene.plant, robot=scene.robot, tool_frame=scene.tool_frame, on_plan=on_plan,
        orientation=workcell.scenario.task.orientation))
    planner.set_name("fml_planner")
    builder.Connect(scene.plant.get_state_output_port(scene.robot), planner.GetInputPort("robot_state"))
    builder.Connect(planner.GetOutputPort("X_WE_desired"), dik.GetInputPort("X_AE_desired"))
    return planner


def _ApplyWholeArmCheck(builder, workcell: Workcell, planner: FmlPlanner, dik: DifferentialIK, policy) -> WholeArmCheck:
    check = builder.AddSystem(WholeArmCheck(stages=workcell.stages, dik=dik, policy=policy))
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


def _ExportPorts(builder, scene: Scene, planner, check, dik, commanded, tool) -> None:
    builder.ExportInput(planner.GetInputPort("goal_position"), "goal")
    builder.ExportOutput(scene.plant.get_state_output_port(scene.robot), "robot_state")
    builder.ExportOutput(tool.GetOutputPort("X_WE"), "X_WE")
    builder.ExportOutput(planner.GetOutputPort("X_WE_desired"), "X_WE_desired")
    builder.ExportOutput(dik.GetOutputPort("joint_positions"), "joint_positions_commanded")
    builder.ExportOutput(commanded.get_output_port(), "desired_state")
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
