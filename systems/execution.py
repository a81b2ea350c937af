"""Deprecated: the joint PD, gravity feed-forward and clearance of 0.1.0 moved (since 0.2.0).

``GravityFeedForward``, ``PD_STIFFNESS`` and ``PD_DAMPING`` live in
:mod:`fml_drake.systems.control`, ``min_clearance`` in :mod:`fml_drake.systems.check` and
``ExecutionResult`` in :mod:`fml_drake.systems.pipeline`; the station executes checked motions
(:func:`fml_drake.systems.pipeline.plan_checked_motion`). Importing a name from here still
works and warns (``DeprecationWarning``); this module goes in 0.3.0.
"""

from fml_drake._deprecation import moved_names

__getattr__ = moved_names(
    __name__,
    {
        "GravityFeedForward": "fml_drake.systems.control",
        "PD_STIFFNESS": "fml_drake.systems.control",
        "PD_DAMPING": "fml_drake.systems.control",
        "min_clearance": "fml_drake.systems.check",
        "ExecutionResult": "fml_drake.systems.pipeline",
    },
    since="0.2.0",
    removed_in="0.3.0",
    gone={"execute_joint_path": "the station executes a checked motion: use "
                                "fml_drake.systems.pipeline.plan_checked_motion(workcell, learner)"},
)
