"""The Drake layer of fml_drake: a robot arm that is taught, plans with FML, is checked and moves.

Modules, in the order a run goes through them (import what you need; nothing heavy is
imported here):

- :mod:`~fml_drake.systems.scenario` — the typed scenario file (``yaml_load_typed``): model
  directives and the task (via-points, start, goal, when ``late_*`` obstacles appear).
- :mod:`~fml_drake.systems.scene` — plants, collision checkers and obstacle shapes from
  model directives.
- :mod:`~fml_drake.systems.station` — ``make_workcell(scenario)`` (the scene, the checkers of
  each stage of the motion, the occupancy grids, built once) and ``MakeStation`` (one Diagram:
  plant, joint PD + gravity compensation, ``FmlPlanner``, differential IK, ``WholeArmCheck``).
- :mod:`~fml_drake.systems.teaching` — simulated kinesthetic teaching: ``HandPath``,
  ``VirtualHand`` (spring-damper hand), ``ToolPoseRecorder``, ``teach``, ``teach_task``;
  :mod:`~fml_drake.systems.demonstrations` — the demonstration file format.
- :mod:`~fml_drake.systems.pipeline` — the stages the loop and the experiments share: learn,
  check the goal, start configurations, plan/check/execute in the station, measure,
  auto-learn; one result type (``MotionRun``) and one status enum.
- :mod:`~fml_drake.systems.planner` — ``FmlPlanner``, the timed ``Motion`` it outputs, safe
  stops, the ``ReplanPolicy``; :mod:`~fml_drake.systems.check` — the whole-arm check
  (functions and the ``WholeArmCheck`` system); :mod:`~fml_drake.systems.control` —
  ``DifferentialIK``, ``GravityFeedForward``, PD gains; :mod:`~fml_drake.systems.kinematics` —
  inverse kinematics for a tool position and the reach check.
- :mod:`~fml_drake.systems.playback` — meshcat HTML and rerun ``.rrd`` files;
  :mod:`~fml_drake.systems.figures` — the experiments' figure.
- :mod:`~fml_drake.systems.loop` (``fml-drake loop``) and
  :mod:`~fml_drake.systems.experiments` (``fml-drake experiment``): short lists of the stages.

Frames: W world = the planner's grid frame, B the arm's base, E the tool tip (as in Drake's
``X_AE_desired``; T is the arrival time). Poses are ``RigidTransform`` s. SI units throughout.
"""
