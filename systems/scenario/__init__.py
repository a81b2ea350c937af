"""The scenario: the typed file a run is described by, and the plants built from it.

- :mod:`~fml_drake.systems.scenario.schema` — the typed scenario file (``yaml_load_typed``): the
  arm (``robot:``, a description in ``models/robots``), model directives, the learner's
  parameters and the task (via-points, start, goal, when ``late_*`` obstacles appear); its
  names are exported here.
- :mod:`~fml_drake.systems.scenario.scene` — plants, collision checkers, obstacle shapes and
  the planner's grid from model directives.
"""

from fml_drake.systems.scenario.schema import (DemonstrationTask, GoalChange, LateObstacle, MovingObstacle, MotionConfig,
    Scenario, Task, WorkspaceConfig, PerceptionConfig, LATE_OBSTACLE_MODES, TEACH_FROM, TOOL_ORIENTATIONS, EQ7_MARGINS, LATE_PREFIX, Robot, load_robot,
    robot_field_aliases, load_scenario, dump_scenario, late_model_names)

__all__ = ['DemonstrationTask', 'GoalChange', 'LateObstacle', 'MovingObstacle', 'MotionConfig', 'Scenario', 'Task',
    'WorkspaceConfig', 'PerceptionConfig', 'LATE_OBSTACLE_MODES', 'TEACH_FROM', 'TOOL_ORIENTATIONS', 'EQ7_MARGINS', 'LATE_PREFIX', 'Robot', 'load_robot',
    'robot_field_aliases', 'load_scenario', 'dump_scenario', 'late_model_names']
