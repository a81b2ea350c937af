"""The Drake layer of fml_drake: a robot arm that is taught, plans with FML, is checked and moves.

Sub-packages, in the order a run goes through them (import what you need; nothing heavy is
imported here):

1. :mod:`~fml_drake.systems.scenario` — what the run is about: the typed scenario file (the arm,
   the scene's model directives, the learner's parameters, the task) and the plants, collision
   checkers and grids built from it.
2. :mod:`~fml_drake.systems.teaching` — record: simulated kinesthetic teaching and the
   demonstration files.
3. :mod:`~fml_drake.systems.planner` — plan: ``FmlPlanner``, the timed ``Motion`` it outputs,
   safe stops, the ``ReplanPolicy``.
4. :mod:`~fml_drake.systems.check` — check: the whole-arm collision check, as functions and as
   the ``WholeArmCheck`` system.
5. :mod:`~fml_drake.systems.station` — execute: the workcell and the station Diagram (plant,
   joint PD and gravity compensation, planner, differential IK, check), its control and
   kinematics.
6. :mod:`~fml_drake.systems.runs` — the runs that string the stages together: ``fml-drake
   loop``, the paper's experiments, the pour.
7. :mod:`~fml_drake.systems.playback` — meshcat and rerun recordings, figures, the live viewer.

:mod:`~fml_drake.systems.values` holds the values the systems pass on their ports.

Frames: W world = the planner's grid frame, B the arm's base, E the tool tip (as in Drake's
``X_AE_desired``; T is the arrival time). Poses are ``RigidTransform`` s. SI units throughout.
"""

from fml_drake._deprecation import install_moved_modules

# 0.2.0's flat modules, grouped into the sub-packages above in 0.3.0 (removed in 0.4.0); the
# modules that became packages of the same name (scenario, teaching, planner, check, station,
# playback) keep their public names
install_moved_modules({f"fml_drake.systems.{old}": f"fml_drake.systems.{new}" for old, new in {
    "scene": "scenario.scene",
    "demonstrations": "teaching.demonstrations",
    "control": "station.control",
    "kinematics": "station.kinematics",
    "pipeline": "runs.pipeline",
    "loop": "runs.loop",
    "experiments": "runs.experiments",
    "pour": "runs.pour",
    "tables": "runs.tables",
    "figures": "playback.figures",
    "screenshot": "playback.screenshot",
    "viewer": "playback.viewer",
}.items()}, since="0.3.0", removed_in="0.4.0")
