"""Record: simulated kinesthetic teaching and the demonstration files it writes.

- :mod:`~fml_drake.systems.teaching.kinesthetic` — ``HandPath``, ``VirtualHand`` (a
  spring-damper hand guiding the back-drivable arm), ``ToolPoseRecorder``, ``teach``,
  ``teach_task``; its names are exported here.
- :mod:`~fml_drake.systems.teaching.demonstrations` — the demonstration file format.
"""

from fml_drake.systems.teaching.kinesthetic import (HandPath, VirtualHand, ToolPoseRecorder, Taught,
    TeachingResult, teach, teach_task, STUCK_END_GAP, TURNING_GRIP)
from fml_drake.systems.scenario.schema import robot_field_aliases

# 0.1.0's constant, now the arm description's field (deprecated; removed in 0.4.0)
__getattr__ = robot_field_aliases(__name__, {"TEACHING_JOINT_DAMPING": "teaching_damping"})

__all__ = ['HandPath', 'VirtualHand', 'ToolPoseRecorder', 'Taught', 'TeachingResult', 'teach', 'teach_task',
    'STUCK_END_GAP', 'TURNING_GRIP']
