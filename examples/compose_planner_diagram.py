"""Compose ``FmlPlanner`` into a Drake diagram of your own, without the station.

The pattern, each piece a Drake system wired by hand:

    goal source --goal_position--> FmlPlanner <--robot_state-- plant
    FmlPlanner --X_WE_desired--> differential IK --joint accelerations--> commanded state [q, v]
    commanded state --> plant's desired state (joint PD inside the plant's step)
    plant's state --> gravity feed-forward --> plant's actuation

The planner reads the arm's state, plans from where the tool is to the goal with the learned
experience and streams the tool pose along the plan; differential IK turns it into joints, the
plant's PD follows them and the gravity feed-forward holds the arm up (without it the tool sags
8-20 mm). The whole-arm check of the station is left out here: plans are released at once.

The demonstrations come from ``examples/data/recorded_demonstrations.csv`` (the project's
recording format); the learner uses a 3 cm grid so the example runs in seconds.

    python examples/compose_planner_diagram.py [--goal X Y Z] [--settle S]
"""

from __future__ import annotations

import argparse
import os
import pathlib

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np

DATA = pathlib.Path(__file__).resolve().parent / "data" / "recorded_demonstrations.csv"


def build(goal_W, demonstrations_file=DATA, resolution: float = 0.03):
    """The diagram, its plant's Scene, the planner and the goal (see the module docstring);
    ``goal_W`` None: the default task's goal, behind the box, where no demonstration ends."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from fml_drake.systems.station.control import DifferentialIK, GravityFeedForward, add_first_order_hold
    from fml_drake.systems.teaching.demonstrations import load_demonstrations
    from fml_drake.systems.runs.pipeline import learn
    from fml_drake.systems.planner import FmlPlanner
    from fml_drake.systems.scenario.scene import add_scene, make_controller_plant, scene_directives
    from fml_drake.systems.station import make_workcell, set_pd_gains

    # the scene and the learner: the default scenario's table and box, the recorded demonstrations
    workcell = make_workcell("default", resolution=resolution)
    demonstrations = load_demonstrations(demonstrations_file)
    learner = learn(workcell, demonstrations)
    goal_W = workcell.scenario.task.goal if goal_W is None else np.asarray(goal_W, dtype=float)

    builder = DiagramBuilder()
    plant_time_step = 0.001
    scene = add_scene(builder, scene_directives(workcell.scenario), robot=workcell.scenario.robot,
                      time_step=plant_time_step)
    set_pd_gains(scene)  # the joint PD gains of the scenario's arm description
    q_start = scene.q_home
    controller_plant, controller = make_controller_plant(scene, q_default=q_start)

    goal = builder.AddSystem(ConstantVectorSource(np.asarray(goal_W, dtype=float)))
    motion = workcell.scenario.motion  # the scenario's tool speed (m/s, where F = 1) and acceleration
    planner = builder.AddSystem(FmlPlanner(learner=learner, initial_pose=scene.X_WE(q_start),
                                           max_speed=motion.max_tool_speed, max_acceleration=motion.max_tool_acceleration,
                                           plant=scene.plant, robot=scene.robot, tool_frame=scene.tool_frame))
    dik = builder.AddSystem(DifferentialIK(plant=controller_plant, tool_frame=controller.tool_frame, q_start=q_start))
    commanded = add_first_order_hold(builder, dik, plant_time_step)
    gravity = builder.AddSystem(GravityFeedForward(plant=controller_plant, robot=controller.robot))

    builder.Connect(goal.get_output_port(), planner.GetInputPort("goal_position"))
    builder.Connect(scene.plant.get_state_output_port(scene.robot), planner.GetInputPort("robot_state"))
    builder.Connect(planner.GetOutputPort("X_WE_desired"), dik.GetInputPort("X_AE_desired"))
    builder.Connect(commanded.get_output_port(), scene.plant.get_desired_state_input_port(scene.robot))
    builder.Connect(scene.plant.get_state_output_port(scene.robot), gravity.GetInputPort("robot_state"))
    builder.Connect(gravity.GetOutputPort("actuation"), scene.plant.get_actuation_input_port(scene.robot))
    return builder.Build(), scene, planner, goal_W


def main(argv=None) -> int:
    from pydrake.systems.analysis import Simulator

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--goal", nargs=3, type=float, default=None, metavar=("X", "Y", "Z"),
                        help="tool goal in W, metres (default: the default task's goal)")
    parser.add_argument("--settle", type=float, default=0.5, help="simulated seconds after the motion's end")
    args = parser.parse_args(argv)

    from fml_drake.cli import quiet_drake

    quiet_drake()
    diagram, scene, planner, goal_W = build(args.goal)
    simulator = Simulator(diagram)
    simulator.Initialize()  # the planner plans at initialization, from the arm's state
    motion = planner.GetOutputPort("plan").Eval(planner.GetMyContextFromRoot(simulator.get_context()))
    end = motion.released_at + motion.duration + args.settle
    simulator.AdvanceTo(end)
    plant_context = scene.plant.GetMyContextFromRoot(simulator.get_context())
    tool = scene.X_WE(scene.plant.GetPositions(plant_context, scene.robot)).translation()
    error = float(np.linalg.norm(tool - goal_W))
    print(f"planned a {motion.plan.length:.3f} m path (kappa {motion.plan.kappa:.3f}, "
          f"{len(motion.waypoints)} waypoints, a {motion.duration:.2f} s motion)")
    print(f"at {end:.2f} s the tool is at {np.round(tool, 4).tolist()} m, {error * 1000:.2f} mm from the goal")
    return 0 if error < 0.005 else 1


if __name__ == "__main__":
    raise SystemExit(main())
