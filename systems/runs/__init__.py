"""The runs: the record-plan-check-execute loop, the paper's experiments and the pour, and the
stages they share.

- :mod:`~fml_drake.systems.runs.pipeline` — the stages: learn, check the goal, start
  configurations, plan/check/execute in the station, auto-learn; one result type
  (``MotionRun``) and one status enum.
- :mod:`~fml_drake.systems.runs.skeleton` — one run through the stages (scene, teach, learn,
  motions, measure, write), the skeleton the commands below fill in with data and a few hooks.
- :mod:`~fml_drake.systems.runs.measures` — what the runs measure: the executed motion, paths,
  demonstrations, poses.
- :mod:`~fml_drake.systems.runs.loop` (``fml-drake loop``),
  :mod:`~fml_drake.systems.runs.experiments` (``fml-drake experiment``) and
  :mod:`~fml_drake.systems.runs.pour` (``fml-drake experiment pour``).
- :mod:`~fml_drake.systems.runs.tables` — the plain-text tables they print.

Nothing is imported here: import the run you need.
"""
