"""Check: the whole-arm collision check of a planned motion.

:mod:`~fml_drake.systems.check.whole_arm` — functions (``check_joint_path``,
``min_clearance``, ...) and the ``WholeArmCheck`` system between the planner and the arm's
release; its names are exported here.
:mod:`~fml_drake.systems.check.perceived` — the check's world when obstacles are perceived: the
seen cells as boxes in a collision checker (``PerceivedWorld``, ``voxel_boxes``).
"""

from fml_drake.systems.check.perceived import PERCEIVED_GROUP, PerceivedWorld, voxel_boxes
from fml_drake.systems.check.whole_arm import (CheckCode, CheckResult, CheckStatus, CheckStage, CheckWorld,
    GoalRepair, Rollout, WholeArmCheck, check_joint_path, colliding_region, describe_collision,
    distance_to_polyline, min_clearance, repair_goal_orientation, roll_out)

__all__ = ['PERCEIVED_GROUP', 'PerceivedWorld', 'voxel_boxes', 'CheckCode', 'CheckResult', 'CheckStatus',
    'CheckStage', 'CheckWorld', 'GoalRepair', 'Rollout', 'WholeArmCheck',
    'check_joint_path', 'colliding_region', 'describe_collision', 'distance_to_polyline', 'min_clearance',
    'repair_goal_orientation', 'roll_out']
