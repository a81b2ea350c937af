"""The station and its control: the arm that executes, and how it is driven.

- :mod:`~fml_drake.systems.station.diagram` — ``make_workcell(scenario)`` (the scene, the
  checkers of each stage of the motion, the occupancy grids, built once) and ``MakeStation``
  (one Diagram: plant, joint PD + gravity compensation, ``FmlPlanner``, differential IK,
  ``WholeArmCheck``); its names are exported here.
- :mod:`~fml_drake.systems.station.control` — ``DifferentialIK``, ``GravityFeedForward``,
  ``add_first_order_hold``.
- :mod:`~fml_drake.systems.station.kinematics` — inverse kinematics for a tool position and
  the reach check.
- :mod:`~fml_drake.systems.station.lifetime` — ``release_diagram``: a Station's diagrams freed
  with it (pydrake keeps a Diagram with Python systems alive for good).
"""

from fml_drake.systems.station.diagram import (LatePlacement, MakeStation, Station, ToolPose, Workcell,
    make_workcell, set_pd_gains, PLANT_TIME_STEP)

__all__ = ['LatePlacement', 'MakeStation', 'Station', 'ToolPose', 'Workcell', 'make_workcell', 'set_pd_gains',
    'PLANT_TIME_STEP']
