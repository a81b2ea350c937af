"""The Drake layer of fml_drake: a UR3 that is taught, plans with FML, is checked and moves.

Modules (import what you need; nothing heavy is imported here):

- :mod:`~fml_drake.systems.scene` — scenario file (model directives) -> MultibodyPlant +
  SceneGraph, controller plant, whole-arm collision checker, occupancy grid of the obstacles.
- :mod:`~fml_drake.systems.teaching` — simulated kinesthetic teaching: ``HandPath``,
  ``VirtualHand`` (spring-damper hand), ``ToolPositionRecorder``, ``teach``.
- :mod:`~fml_drake.systems.demonstrations` — the demonstration file format (save/load).
- :mod:`~fml_drake.systems.planner` — ``FmlPlanner`` (goal in, waypoints and desired tool
  pose out), ``plan_joint_path`` (planner -> differential IK -> joint path).
- :mod:`~fml_drake.systems.check` — whole-arm check of joint paths, the colliding region,
  the goal orientation repair.
- :mod:`~fml_drake.systems.execution` — PD + gravity feed-forward tracking in the Simulator,
  tracking error and clearance.
- :mod:`~fml_drake.systems.playback` — meshcat HTML and rerun ``.rrd`` files.
- :mod:`~fml_drake.systems.loop` — ``fml-drake loop``: all of the above in order.

Frames: W world = the planner's grid frame, B the UR3 base, T the tool tip (see
:mod:`fml_drake.models`). SI units throughout.
"""
