"""Before a goal is refused: every arm configuration that puts the tool there, searched for a free one.

A 6-joint arm reaching a tool *pose* has a handful of configurations (for a UR arm up to eight:
shoulder left or right, elbow up or down, wrist flipped or not); differential IK keeps the one it
starts on, so when the configuration a motion arrives in collides, another one may still be free.
:func:`search_goal_configurations` looks for them with Drake's ``InverseKinematics`` on the
whole-arm checker's plant (so the same search serves the UR3s, the UR5 and the Panda of
``systems/scenario``, where no closed form does): for the orientation held at the goal first, then
for orientations tilted from it about horizontal axes (up to 1 rad, smallest tilt first), it solves
from several deterministic initial guesses (the configurations given, home, and seeded random
ones) and keeps the distinct configurations (joints compared modulo 2 pi) whose arm clears the
scene by ``margin``; a configuration that does not is solved again from there with
``AddMinimumDistanceLowerBoundConstraint(margin)``, which pushes the arm off the obstacle while the
tool stays on the goal. It stops at the smallest tilt where one is found.

The result, a :class:`GoalSearch`, lists the free configurations and says what was searched (the
orientations, the guesses, the configurations found and the nearest clearance among the colliding
ones), the sentence a refusal gives.

Units: metres and radians; configurations are (nq,) arrays of the checker plant's arm positions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from fml_drake.systems.check.whole_arm import min_clearance
from fml_drake.systems.station.control import DifferentialIK
from fml_drake.systems.station.kinematics import solve_tool_pose
from fml_drake.systems.values import Immutable, frozen_array

__all__ = ["GOAL_SEARCH_TILTS", "GoalConfiguration", "GoalSearch", "branch_distance", "search_goal_configurations",
           "starts_toward"]

GOAL_SEARCH_TILTS = (0.0, 0.25, 0.5, 0.75, 1.0)
"""rad: the tilts of the tool from the held orientation the search tries, in order."""


def branch_distance(q, other) -> float:
    """Largest joint difference (rad) of two configurations, angles compared modulo 2 pi: two
    configurations more than 0.3 rad apart are counted as different configurations (branches)."""
    return float(np.max(np.abs(np.angle(np.exp(1j * (np.asarray(q, dtype=float) - np.asarray(other, dtype=float)))))))


@dataclass(frozen=True)
class GoalConfiguration(Immutable):
    """A free arm configuration with the tool at the goal.

    Attributes:
        q: (nq,) joint positions. R_WE: the tool's orientation there (RotationMatrix).
        tilt: rad between R_WE and the orientation held. clearance: m, smallest arm-environment
            signed distance there.
    """

    q: np.ndarray
    R_WE: RotationMatrix
    tilt: float
    clearance: float

    def __post_init__(self):
        object.__setattr__(self, "q", frozen_array(self.q))


@dataclass(frozen=True)
class GoalSearch(Immutable):
    """What :func:`search_goal_configurations` found and searched.

    Attributes:
        free: the free configurations, smallest tilt first, then largest clearance first.
        orientations: tool orientations tried. largest_tilt: rad, the largest of their tilts.
        guesses: initial guesses per orientation. solves: inverse kinematics programs solved.
        configurations: distinct configurations found with the tool at the goal (free or not).
        nearest_clearance: m, the largest clearance among the colliding ones (negative: the arm
            penetrates the scene by that much; None if none was found).
        margin: m, the clearance a configuration needs to count as free. seconds: wall time.
    """

    free: tuple
    orientations: int
    largest_tilt: float
    guesses: int
    solves: int
    configurations: int
    nearest_clearance: float | None
    margin: float
    seconds: float

    @property
    def found(self) -> bool:
        return bool(self.free)

    def describe(self) -> str:
        """The search in a sentence (what a refusal says)."""
        searched = (f"searched {self.orientations} tool orientation(s) at the goal (tilts up to "
                    f"{self.largest_tilt:.2f} rad) from {self.guesses} initial guesses each ({self.solves} inverse "
                    "kinematics solves)")
        if self.found:
            best = self.free[0]
            return (f"{searched}: {len(self.free)} free arm configuration(s), the first with the tool tilted "
                    f"{best.tilt:.2f} rad and {best.clearance * 1000:.1f} mm clearance")
        nearest = ("" if self.nearest_clearance is None else
                   f"; the nearest clearance found is {self.nearest_clearance * 1000:.1f} mm")
        return (f"{searched}: {self.configurations} arm configuration(s) reach it, none clears the scene by "
                f"{self.margin * 1000:.0f} mm{nearest}")


def _orientations(R_WE, tilts, directions: int):
    """(tilt, R) for the held orientation and those tilted about horizontal world axes."""
    R0 = RotationMatrix(R_WE)
    for tilt in tilts:
        if tilt == 0:
            yield 0.0, R0
            continue
        for k in range(directions):
            phi = 2 * np.pi * k / directions
            yield float(tilt), RotationMatrix(AngleAxis(tilt, np.array([np.cos(phi), np.sin(phi), 0.0]))) @ R0


def search_goal_configurations(checker, scene, goal, R_WE, *, q_guesses=(), random_guesses: int = 6, seed: int = 0,
                               tilts=GOAL_SEARCH_TILTS, directions: int = 8, margin: float = 0.005,
                               max_free: int = 4, position_tolerance: float = 1e-4) -> GoalSearch:
    """Free arm configurations with the tool at ``goal`` (module docstring), best first.

    Args:
        checker: the whole-arm SceneGraphCollisionChecker of the scene.
        scene: the checker plant's :class:`~fml_drake.systems.scenario.scene.Scene` (its arm, tool
            frame, home, and the SceneGraph the distance constraint asks).
        goal: (3,) tool position in W, m. R_WE: the tool orientation held there (RotationMatrix).
        q_guesses: (nq,) configurations to start from first (e.g. the one that collides).
        random_guesses: more initial guesses, home plus uniform offsets of up to pi (seeded by ``seed``).
        tilts: rad, the tilt levels tried in order (0: the held orientation). directions: horizontal
            tilt axes per nonzero level.
        margin: m, the arm-environment clearance a free configuration needs.
        max_free: stop once this many are found at one tilt level.

    Raises:
        ValueError: the goal is not three finite numbers, or ``margin`` is negative.
    """
    started = time.perf_counter()
    goal = np.asarray(goal, dtype=float).reshape(-1)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal must be three finite numbers (m, W), got {goal.tolist()}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0 (m), got {margin}")
    plant = scene.plant
    root_context = checker.model().CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    rng = np.random.default_rng(seed)
    home = np.asarray(scene.q_home, dtype=float)
    guesses = [np.asarray(q, dtype=float) for q in q_guesses] + [home]
    guesses += [home + rng.uniform(-np.pi, np.pi, len(home)) for _ in range(random_guesses)]
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    guesses = [np.clip(q, lower, upper) for q in guesses]

    def solve(R, guess, avoid):
        return solve_tool_pose(plant, scene.tool_frame, goal, R, 1e-4, guess, guess, position_tolerance,
                               plant_context=plant_context, min_distance=margin if avoid else None)

    def clearance_of(q):
        value = min_clearance(checker, [q], influence_distance=max(0.2, 2 * margin))
        # the distance constraint holds to the solver's tolerance: 1 mm less is accepted
        return value, bool(checker.CheckConfigCollisionFree(q)) and value >= margin - 1e-3

    free, configurations, nearest, solves, orientations, largest, level = [], 0, None, 0, 0, 0.0, None
    for tilt, R in _orientations(R_WE, tilts, directions):
        if level is not None and tilt > level:
            break  # the smallest tilt that has a free configuration
        orientations += 1
        largest = max(largest, tilt)
        seen = []  # this orientation's configurations (another orientation's are other configurations)
        for guess in guesses:
            q = solve(R, guess, avoid=False)
            solves += 1
            if q is None or any(branch_distance(q, other) <= 0.3 for other in seen):
                continue
            seen.append(q)
            configurations += 1
            clearance, ok = clearance_of(q)
            if not ok:
                pushed = solve(R, q, avoid=True)
                solves += 1
                if pushed is not None:
                    pushed_clearance, ok = clearance_of(pushed)
                    if ok:
                        q, clearance = pushed, pushed_clearance
                    else:
                        clearance = max(clearance, pushed_clearance)
            if ok:
                if all(branch_distance(q, g.q) > 0.3 for g in free):
                    free.append(GoalConfiguration(q=q, R_WE=R, tilt=tilt, clearance=float(clearance)))
                    level = tilt
            else:
                nearest = clearance if nearest is None else max(nearest, clearance)
            if len(free) >= max_free:
                break
        if len(free) >= max_free:
            break
    free.sort(key=lambda g: (g.tilt, -g.clearance))
    return GoalSearch(free=tuple(free), orientations=orientations, largest_tilt=largest, guesses=len(guesses),
                      solves=solves, configurations=configurations,
                      nearest_clearance=None if nearest is None else float(nearest),
                      margin=float(margin), seconds=time.perf_counter() - started)


def starts_toward(workcell, start, goal_configurations, *, R_WE=None, exclude=()):
    """Start configurations on the branches of ``goal_configurations`` (a generator of
    ``(q_start, GoalConfiguration)``).

    Differential IK keeps the arm on the branch it starts on, so a motion from a start on a free
    goal configuration's branch arrives in that configuration. Such a start is found the same
    way: differential IK (the station's, on the arm-only plant) run *backwards* from the goal
    configuration along the straight line to ``start`` (1 mm steps, the tool turned from the goal
    configuration's orientation to the start's, then held there until it settles), so the start
    is on the goal configuration's branch by continuity. A start that does not reach ``start``
    (within 1 mm), collides, or lies within 0.3 rad of one yielded before or of ``exclude`` is
    left out.

    Args:
        workcell: the run's workcell (its controller plant, the scene as it is at the start).
        start: (3,) tool position in W, m. R_WE: the tool orientation wanted there (default: the
            home pose's, tool pointing down).
    """
    controller, checker = workcell.controller, workcell.known.checker
    robot = workcell.scene.description
    start = np.asarray(start, dtype=float)
    R_start = controller.X_WE(controller.q_home).rotation() if R_WE is None else RotationMatrix(R_WE)
    yielded = [np.asarray(q, dtype=float) for q in exclude]
    for goal_configuration in goal_configurations:
        dik = DifferentialIK(plant=controller.plant, tool_frame=controller.tool_frame, q_start=goal_configuration.q,
                             q_nominal=controller.q_home, posture_gain=robot.posture_gain or 0.0,
                             velocity_limits=robot.max_joint_velocity or None)
        goal = dik.tool_position(goal_configuration.q)
        steps = max(int(np.ceil(np.linalg.norm(start - goal) / 0.001)), 1)
        rotation = (goal_configuration.R_WE.inverse() @ R_start).ToAngleAxis()
        q = np.asarray(goal_configuration.q, dtype=float)
        for k in range(1, steps + 200):
            u = min(k / steps, 1.0)
            turn = RotationMatrix(AngleAxis(u * rotation.angle(), rotation.axis()))
            q = dik.step(q, RigidTransform(goal_configuration.R_WE @ turn, goal + u * (start - goal)))
        if np.linalg.norm(dik.tool_position(q) - start) > 1e-3 or not checker.CheckConfigCollisionFree(q):
            continue
        if all(branch_distance(q, other) > 0.3 for other in yielded):
            yielded.append(q)
            yield q, goal_configuration
