"""Plan: the FML planner as a Drake system.

:mod:`~fml_drake.systems.planner.system` — ``FmlPlanner`` (goal and state in, the timed
``Motion`` and the tool's desired pose out), safe stops, the ``ReplanPolicy``; its names are
exported here.
"""

from fml_drake.systems.planner.system import (FmlPlanner, Immutable, Motion, MotionKind, MotionStatus,
    PlannerPhase, PlannerReport, PlannerState, Replan, ReplanPolicy, ReplanReason, grown_mask,
    learner_with_obstacles, planned_pose, path_times)

__all__ = ['FmlPlanner', 'Immutable', 'Motion', 'MotionKind', 'MotionStatus', 'PlannerPhase', 'PlannerReport',
    'PlannerState', 'Replan', 'ReplanPolicy', 'ReplanReason', 'grown_mask', 'learner_with_obstacles',
    'planned_pose', 'path_times']
