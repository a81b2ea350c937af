"""Deprecated: the joint PD, gravity feed-forward and clearance of 0.1.0 moved (since 0.2.0).

``GravityFeedForward``, ``PD_STIFFNESS`` and ``PD_DAMPING`` live in
:mod:`fml_drake.systems.station.control`, ``min_clearance`` in :mod:`fml_drake.systems.check.whole_arm` and
``ExecutionResult`` in :mod:`fml_drake.systems.runs.pipeline`; the station executes checked motions
(:func:`fml_drake.systems.runs.pipeline.plan_checked_motion`). Importing a name from here still
works and warns (``DeprecationWarning``); this module goes in 0.4.0.
"""

from fml_drake._deprecation import moved_names

__getattr__ = moved_names(
    __name__,
    {
        "GravityFeedForward": "fml_drake.systems.station.control",
        "PD_STIFFNESS": "fml_drake.systems.station.control",
        "PD_DAMPING": "fml_drake.systems.station.control",
        "min_clearance": "fml_drake.systems.check.whole_arm",
        "ExecutionResult": "fml_drake.systems.runs.pipeline",
    },
    since="0.2.0",
    removed_in="0.4.0",
    gone={"execute_joint_path": "the station executes a checked motion: use "
                                "fml_drake.systems.runs.pipeline.plan_checked_motion(workcell, learner)"},
)
