"""Moving obstacles: where a ``late_*`` body is at each time, and how the plant is made to move it.

A scenario's ``task.moving_obstacles`` entry (:class:`~fml_drake.systems.scenario.schema.MovingObstacle`)
makes a timeline: the body appears at ``appears_at`` where the directives weld it, then runs in
straight lines through its waypoints at a constant speed and stops at the last one, its
orientation the weld's. :class:`MovingTimeline` is that timeline as data (pure numpy: a pose and
a velocity for every time). The station moves the body physically: at each segment's start
:func:`~fml_drake.systems.runs.pipeline.simulate` stops the simulation, and
:meth:`~fml_drake.systems.station.diagram.Station.place_late_obstacles` sets the body's pose and a
constant spatial velocity (the body is free, gravity off, so the plant carries it along the
segment); at the segment's end the pose is set again, so integration and contact errors do not
add up from one segment to the next.

Units: m, s, W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

__all__ = ["MovingTimeline"]


@dataclass(frozen=True)
class MovingTimeline:
    """The path of one moving body in time.

    Attributes:
        model: the model instance's name. body: the name of its welded body.
        appears_at: s, when it appears at ``points[0]``.
        points: (n + 1, 3) the body's positions at the segment ends, m, W (the first: where it appears).
        times: (n + 1,) s, when it is at each of them.
        X_WB0: its pose when it appears (the weld's); the rotation is kept throughout.
    """

    model: str
    body: str
    appears_at: float
    points: np.ndarray
    times: np.ndarray
    X_WB0: RigidTransform

    @classmethod
    def of(cls, obstacle, body: str, X_WB0: RigidTransform) -> "MovingTimeline":
        """The timeline of a :class:`~fml_drake.systems.scenario.schema.MovingObstacle` whose body
        ``body`` the directives weld at ``X_WB0``."""
        start = np.asarray(X_WB0.translation(), dtype=float)
        points = np.vstack([start, np.asarray(obstacle.waypoints, dtype=float).reshape(-1, 3)])
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        times = float(obstacle.appears_at) + np.concatenate([[0.0], np.cumsum(lengths)]) / float(obstacle.speed)
        return cls(model=obstacle.model, body=body, appears_at=float(obstacle.appears_at), points=points, times=times,
                   X_WB0=RigidTransform(X_WB0))

    @property
    def ends_at(self) -> float:
        """s, when the body comes to rest at its last waypoint."""
        return float(self.times[-1])

    @property
    def event_times(self) -> tuple:
        """The times the simulation stops at for this body: its appearance and every segment end."""
        return tuple(sorted({float(t) for t in self.times}))

    def segment_at(self, t: float) -> int | None:
        """The index of the segment the body runs along from ``t`` on (None before it appears
        or once it has stopped)."""
        if t < self.appears_at - 1e-12 or t >= self.ends_at - 1e-12:
            return None
        return int(np.searchsorted(self.times, t + 1e-12, side="right") - 1)

    def position_at(self, t) -> np.ndarray:
        """(3,) or (k, 3): the body's position at time(s) ``t`` (NaN before it appears)."""
        t = np.asarray(t, dtype=float)
        out = np.stack([np.interp(t, self.times, self.points[:, j]) for j in range(3)], axis=-1)
        out[t < self.appears_at - 1e-12] = np.nan
        return out

    def velocity_at(self, t: float) -> np.ndarray:
        """(3,) m/s: the body's velocity from ``t`` on (zero outside its segments)."""
        k = self.segment_at(t)
        if k is None or self.times[k + 1] <= self.times[k]:
            return np.zeros(3)
        return (self.points[k + 1] - self.points[k]) / (self.times[k + 1] - self.times[k])

    def pose_at(self, t: float) -> RigidTransform | None:
        """X_WB at time ``t`` (None before it appears)."""
        if t < self.appears_at - 1e-12:
            return None
        return RigidTransform(self.X_WB0.rotation(), self.position_at(float(t)))
