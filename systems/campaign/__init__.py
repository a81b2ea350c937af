"""Head-to-head campaigns: FML and the planners a Drake user would use instead, on seeded random scenes.

- :mod:`~fml_drake.systems.campaign.scenes` — the scene generator: scene ``i`` of seed ``s`` is
  a scenario file (random obstacles across the demonstrations, a random reachable goal, in
  every second scene an obstacle that appears mid-motion), replayable with
  ``fml-drake loop --scenario FILE``.
- :mod:`~fml_drake.systems.campaign.methods` — the methods: FML, DMP with obstacle coupling
  terms, Drake's ``KinematicTrajectoryOptimization``, ProMP and a straight line, each a
  planner the station plans with in the FML planner's place.
- :mod:`~fml_drake.systems.campaign.evaluate` — one scene, every method through the same
  station (differential IK, whole-arm check, simulation, replanning rule), and its measures.
- :mod:`~fml_drake.systems.campaign.report` — the CSV, the markdown table, the figures.
- :mod:`~fml_drake.systems.campaign.command` — ``fml-drake campaign`` on Dask.
- :mod:`~fml_drake.systems.campaign.moving` — moving-obstacle scenes (one body crossing the
  taught moves) and FML's perceiving station run on one; :mod:`~fml_drake.systems.campaign.moving_report`
  — their campaign on Dask (``fml-drake campaign --moving``) and its files.

Nothing is imported here: import the module you need.
"""
