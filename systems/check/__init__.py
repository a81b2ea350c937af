"""Check: the whole-arm collision check of a planned motion.

:mod:`~fml_drake.systems.check.whole_arm` — functions (``check_joint_path``,
``min_clearance``, ...) and the ``WholeArmCheck`` system between the planner and the arm's
release; its names are exported here.
"""

from fml_drake.systems.check.whole_arm import (CheckCode, CheckResult, CheckStatus, CheckStage, GoalRepair,
    Rollout, WholeArmCheck, check_joint_path, colliding_region, describe_collision, distance_to_polyline,
    min_clearance, repair_goal_orientation)

__all__ = ['CheckCode', 'CheckResult', 'CheckStatus', 'CheckStage', 'GoalRepair', 'Rollout', 'WholeArmCheck',
    'check_joint_path', 'colliding_region', 'describe_collision', 'distance_to_polyline', 'min_clearance',
    'repair_goal_orientation']
