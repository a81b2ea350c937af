"""The methods a campaign compares, each a planner the station plans with.

The station's planner system (:class:`~fml_drake.systems.planner.system.FmlPlanner`) asks its
learner for ``plan(start, goal)`` (a :class:`~fml_drake.learning.PlanResult` whose ``path`` is
the tool path, W, m), copies it and calls ``add_obstacles(mask)`` when obstacles appear or the
whole-arm check rejects a plan (the colliding region), and times the path with ``max_speed * F``
read from ``velocity_map`` on ``grid``. Every method here is an object with that interface, so
every method's tool path goes through the same station: the same differential IK, the same
whole-arm check, the same simulated arm and the same replanning rule (a rejected plan or an
obstacle across the rest of the motion makes the station stop the arm and ask again from where
it stands, with what is known then). No line of the station changes.

- ``fml``: the project's FastMarchingLearner itself (replans on its map with the obstacles added, Eq. 7).
- ``dmp`` / ``dmp_tuned``: a 3-D discrete DMP (``movement_primitives.dmp.DMP``) imitating every
  demonstration (mean weights), conditioned on the current start and the goal, with one
  ``CouplingTermObstacleAvoidance3D`` per obstacle centre (the centres of the connected
  components of the cells the station has added: obstacles that appeared, colliding regions);
  ``dmp`` with the library's defaults (gamma 1000, beta 20/pi), ``dmp_tuned`` with
  :data:`DMP_TUNED`. A replan conditions it again from where the arm stopped.
- ``trajopt``: Drake's ``KinematicTrajectoryOptimization`` in joint space (B-spline, joint
  position and velocity limits, ``MinimumDistanceLowerBoundConstraint`` against the scene as
  known at the time at :data:`TRAJOPT_SAMPLES` points, the tool at the goal, the tool's
  orientation within :data:`TRAJOPT_ORIENTATION_TOLERANCE` of the held one, a cost keeping the
  joints near the inverse kinematics of the nearest demonstration retargeted to the start and
  goal, initial guess from it), solved with SNOPT as Drake ships it (IPOPT if SNOPT is not
  available); its joint path's tool positions are the tool path. A replan solves again from the
  arm's current tool position.
- ``promp``: a ProMP (``movement_primitives.promp.ProMP``) of the demonstrations conditioned on
  the start and the goal (no obstacle term; its weight covariance regularised by
  :data:`PROMP_PRIOR_VARIANCE`), conditioned again from where the arm stopped on a replan: a reference.
- ``straight``: the straight line from the start to the goal: a reference.

Every peer's tool path is resampled every :data:`PATH_SPACING` and runs from the start to the
goal exactly: a path that stops short of the goal (a DMP whose coupling terms pull its end away)
is joined to it by a straight segment, which the whole-arm check sees like the rest.

Units: metres and seconds in W. A method that cannot make a path raises
:class:`~fml_drake.paths.NoPathError` with the reason; the station reports ``no_plan`` with it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.math import BsplineBasis, RotationMatrix
from pydrake.multibody.inverse_kinematics import (MinimumDistanceLowerBoundConstraint, OrientationConstraint,
                                                  PositionConstraint)
from pydrake.planning import KinematicTrajectoryOptimization
from pydrake.solvers import IpoptSolver, SnoptSolver
from pydrake.trajectories import BsplineTrajectory

from fml_drake.learning import PlanResult
from fml_drake.metrics import path_length, resample_by_arc_length
from fml_drake.paths import NoPathError
from fml_drake.systems.station.kinematics import solve_tool_pose

__all__ = ["DMP_DEFAULT", "DMP_TUNED", "METHODS", "DmpPlanner", "PathPlanner", "PrompPlanner", "StraightLinePlanner",
           "TrajectoryOptimizationPlanner", "make_planner", "retargeted"]

PATH_SPACING = 0.005  # m between the tool path's points of every peer
DMP_DEFAULT = {"gamma": 1000.0, "beta": 20.0 / np.pi}  # movement_primitives' defaults
DMP_TUNED = {"gamma": 1000.0, "beta": 3.0}  # chosen by benchmarks/campaign_dmp_sweep.py (docs/campaign.md)
TRAJOPT_SAMPLES = 25  # normalised times at which the distance and orientation constraints hold
TRAJOPT_CONTROL_POINTS = 12
TRAJOPT_MIN_DISTANCE = 0.01  # m, least signed distance between the arm and the scene
TRAJOPT_ORIENTATION_TOLERANCE = 0.1  # rad
TRAJOPT_REFERENCE_WEIGHT = 1.0
# m^2, added to the ProMP's weight covariance: learned from a handful of demonstrations it has
# almost no spread, and conditioning on a start and goal off the demonstrations' ends could not move it there
PROMP_PRIOR_VARIANCE = 1e-4

METHODS = ("fml", "dmp", "dmp_tuned", "trajopt", "promp", "straight")


def retargeted(demonstration: np.ndarray, start, goal) -> np.ndarray:
    """A demonstration (n, 3) moved so it runs from ``start`` to ``goal``: each point shifted by
    the start's offset blended, by arc length, into the goal's."""
    demonstration = np.asarray(demonstration, dtype=float)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(demonstration, axis=0), axis=1))])
    u = (arc / arc[-1])[:, None] if arc[-1] > 0 else np.linspace(0, 1, len(demonstration))[:, None]
    return demonstration + (1 - u) * (np.asarray(start) - demonstration[0]) + u * (np.asarray(goal) - demonstration[-1])


def nearest_demonstration(demonstrations_W, goal) -> np.ndarray:
    """The demonstration whose last point lies nearest ``goal``."""
    return min(demonstrations_W, key=lambda d: float(np.linalg.norm(d[-1] - np.asarray(goal))))


class PathPlanner:
    """What the station's planner needs of its learner, for a method other than FML.

    Attributes:
        grid: the workspace grid. velocity_map: one cell of 1 (clamped everywhere): the
            station times the path at its top tool speed, accelerating from and to rest.
        added: bool ``grid.shape`` cells the station added (obstacles that appeared,
            colliding regions), or None.

    A copy (the station copies its learner before adding obstacles) shares everything but
    ``added``. Subclasses make :meth:`tool_path`.
    """

    name = "path"

    def __init__(self, workcell, demonstrations_W):
        self.workcell, self.grid = workcell, workcell.grid
        self.demonstrations_W = [np.asarray(d, dtype=float) for d in demonstrations_W]
        self.velocity_map = np.ones((1, 1, 1))
        self.added = None

    def __deepcopy__(self, memo):
        twin = copy.copy(self)
        twin.added = None if self.added is None else self.added.copy()
        return twin

    def add_obstacles(self, mask) -> None:
        mask = self.grid.check_shape(np.asarray(mask, dtype=bool), "obstacle mask")
        self.added = mask.copy() if self.added is None else self.added | mask

    def obstacle_centres(self) -> np.ndarray:
        """(k, 3) centres (W, m) of the connected components of the added cells."""
        from scipy import ndimage  # lazy: only the DMP's coupling terms need it

        if self.added is None or not self.added.any():
            return np.zeros((0, 3))
        labels, count = ndimage.label(self.added)
        centres = ndimage.center_of_mass(self.added, labels, range(1, count + 1))
        return self.grid.to_world(np.asarray(centres, dtype=float))

    def tool_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def plan(self, start, goal=None, auto_learn=None) -> PlanResult:
        """The method's tool path from ``start`` to ``goal`` (W, m), its ends exactly those."""
        if goal is None:
            raise ValueError(f"{self.name} needs a goal")
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        path = np.asarray(self.tool_path(start, goal), dtype=float)
        if not np.all(np.isfinite(path)):
            raise NoPathError(f"{self.name} produced a path with non-finite points")
        path = np.vstack([start, path, goal])
        path = resample_by_arc_length(path, PATH_SPACING)
        path[0], path[-1] = start, goal
        if not np.all(self.grid.contains(path)):
            raise NoPathError(f"{self.name}'s path leaves the workspace")
        return PlanResult(path=path, kappa=float("nan"), auto_learned=False, start=start, goal=goal,
                          arrival_time=float("nan"), length=path_length(path))


class StraightLinePlanner(PathPlanner):
    """The straight line from the start to the goal."""

    name = "straight"

    def tool_path(self, start, goal):
        return np.linspace(start, goal, 50)


class _Couplings:
    """Several coupling terms acting together (their accelerations add)."""

    def __init__(self, terms):
        self.terms = list(terms)

    def coupling(self, y, yd):
        cd, cdd = np.zeros_like(y), np.zeros_like(y)
        for term in self.terms:
            d, dd = term.coupling(y, yd)
            cd, cdd = cd + d, cdd + dd
        return cd, cdd


class DmpPlanner(PathPlanner):
    """A 3-D DMP of the demonstrations with one obstacle coupling term per obstacle centre.

    Args:
        gamma, beta: of ``CouplingTermObstacleAvoidance3D``.
        demonstration_times: list of (n_i,) sample times (s) of the demonstrations.
        n_weights_per_dim: basis functions per dimension.
    """

    name = "dmp"

    def __init__(self, workcell, demonstrations_W, demonstration_times, *, gamma=DMP_DEFAULT["gamma"],
                 beta=DMP_DEFAULT["beta"], n_weights_per_dim: int = 50, name: str = "dmp"):
        from movement_primitives.dmp import DMP  # lazy: the bench extra

        super().__init__(workcell, demonstrations_W)
        self.name, self.gamma, self.beta = name, float(gamma), float(beta)
        weights, durations = [], []
        for positions, times in zip(self.demonstrations_W, demonstration_times):
            if times is None:  # unknown sample times: the demonstration's arc length at unit speed
                times = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))])
            times = np.asarray(times, dtype=float) - float(times[0])
            dmp = DMP(n_dims=3, execution_time=1.0, dt=1.0 / (len(times) - 1), n_weights_per_dim=n_weights_per_dim)
            dmp.imitate(times / times[-1], positions)
            weights.append(dmp.get_weights())
            durations.append(times[-1])
        self._weights, self._duration = np.mean(weights, axis=0), float(np.mean(durations))
        self._n_weights = int(n_weights_per_dim)

    def tool_path(self, start, goal):
        from movement_primitives.dmp import DMP, CouplingTermObstacleAvoidance3D  # lazy: the bench extra

        dmp = DMP(n_dims=3, execution_time=self._duration, dt=0.01, n_weights_per_dim=self._n_weights)
        dmp.set_weights(self._weights)
        dmp.configure(start_y=start, goal_y=goal)
        centres = self.obstacle_centres()
        coupling = None
        if len(centres):
            coupling = _Couplings(CouplingTermObstacleAvoidance3D(c, gamma=self.gamma, beta=self.beta) for c in centres)
        _, positions = dmp.open_loop(coupling_term=coupling)
        return np.asarray(positions)


class PrompPlanner(PathPlanner):
    """A ProMP of the demonstrations conditioned on the start and the goal (no obstacle term)."""

    name = "promp"

    def __init__(self, workcell, demonstrations_W, *, n_weights_per_dim: int = 20, samples: int = 100):
        from movement_primitives.promp import ProMP  # lazy: the bench extra

        super().__init__(workcell, demonstrations_W)
        phases = np.linspace(0.0, 1.0, samples)
        # each demonstration resampled to the same number of points evenly in arc length
        positions = []
        for d in self.demonstrations_W:
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d, axis=0), axis=1))])
            positions.append(np.stack([np.interp(phases * arc[-1], arc, d[:, a]) for a in range(3)], axis=1))
        self._promp = ProMP(n_dims=3, n_weights_per_dim=n_weights_per_dim)
        self._promp.imitate(np.tile(phases, (len(positions), 1)), np.array(positions))
        self._promp.weight_cov = self._promp.weight_cov + PROMP_PRIOR_VARIANCE * np.eye(len(self._promp.weight_cov))
        self._phases = phases

    def tool_path(self, start, goal):
        tight = np.eye(3) * 1e-8
        conditioned = self._promp.condition_position(start, y_cov=tight, t=0.0, t_max=1.0)
        conditioned = conditioned.condition_position(goal, y_cov=tight, t=1.0, t_max=1.0)
        return conditioned.mean_trajectory(self._phases)


@dataclass
class _Memory:
    """The joints of the last trajectory a TrajectoryOptimizationPlanner made (shared by its copies)."""

    q: np.ndarray | None = None
    tool: np.ndarray | None = None


class TrajectoryOptimizationPlanner(PathPlanner):
    """Drake's KinematicTrajectoryOptimization in joint space (see the module docstring).

    Args:
        solver: ``"snopt"`` or ``"ipopt"`` (None: SNOPT if this Drake has it, else IPOPT).
    """

    name = "trajopt"

    def __init__(self, workcell, demonstrations_W, *, solver: str | None = None):
        super().__init__(workcell, demonstrations_W)
        if solver is None:
            solver = "snopt" if SnoptSolver().available() else "ipopt"
        solvers = {"snopt": SnoptSolver, "ipopt": IpoptSolver}
        if solver not in solvers or not solvers[solver]().available():
            raise ValueError(f"solver must be an available one of {sorted(solvers)}, got {solver!r}")
        self.solver_name, self._solver = solver, solvers[solver]()
        self._memory = _Memory()
        controller = workcell.controller
        self._R_held = controller.X_WE(workcell.scene.q_home).rotation()

    # -- which scene: the stage whose late obstacles the station has added -------------------------
    def _stage(self):
        known = set()
        if self.added is not None:
            for name, mask in self.workcell.late_occupancy.items():
                if mask.any() and not np.any(mask & ~self.added):
                    known.add(name)
        # the first stage holds the obstacles there before the first plan: the station knows them from the start
        stages = [s for s in self.workcell.stages if set(s.late_models) <= known] or [self.workcell.stages[0]]
        return max(stages, key=lambda s: len(s.late_models))

    def _regions_added(self) -> bool:
        """Whether the station added cells that are no late obstacle's (a colliding region)."""
        if self.added is None:
            return False
        late = np.zeros(self.grid.shape, dtype=bool)
        for mask in self.workcell.late_occupancy.values():
            late |= mask
        return bool(np.any(self.added & ~late))

    # -- inverse kinematics on the arm alone ---------------------------------------------------------
    def _ik(self, p_W, guess):
        controller = self.workcell.controller
        return solve_tool_pose(controller.plant, controller.tool_frame, p_W, self._R_held, 1e-3, guess, guess, 1e-5)

    def _start_guess(self, start):
        memory = self._memory
        if memory.q is None:
            return self.workcell.scene.q_home
        return memory.q[int(np.argmin(np.linalg.norm(memory.tool - start, axis=1)))]

    def _reference(self, start, goal, q_start, count):
        """(count, nq) joints along the nearest demonstration retargeted to start and goal."""
        path = retargeted(nearest_demonstration(self.demonstrations_W, goal), start, goal)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        points = np.stack([np.interp(np.linspace(0, arc[-1], count), arc, path[:, a]) for a in range(3)], axis=1)
        q, joints = q_start, [q_start]
        for p in points[1:]:
            q = self._ik(p, q)
            if q is None:
                return None
            joints.append(q)
        return np.array(joints)

    def tool_path(self, start, goal):
        q_start = self._ik(start, self._start_guess(start))
        if q_start is None:
            raise NoPathError("trajectory optimisation: no joint configuration puts the tool at the start")
        reference = self._reference(start, goal, q_start, TRAJOPT_SAMPLES)
        if reference is None:
            q_goal = self._ik(goal, q_start)
            if q_goal is None:
                raise NoPathError("trajectory optimisation: no joint configuration puts the tool at the goal")
            reference = np.linspace(q_start, q_goal, TRAJOPT_SAMPLES)
        stage = self._stage()
        scene = stage.scene
        plant = scene.plant
        diagram_context = stage.checker.model().CreateDefaultContext()
        plant_context = plant.GetMyMutableContextFromRoot(diagram_context)
        nq = plant.num_positions()
        duration = max(path_length(retargeted(nearest_demonstration(self.demonstrations_W, goal), start, goal))
                       / self.workcell.scenario.motion.max_tool_speed, 1.0)
        trajopt = KinematicTrajectoryOptimization(nq, TRAJOPT_CONTROL_POINTS, spline_order=4, duration=duration)
        program = trajopt.get_mutable_prog()
        trajopt.AddDurationCost(0.1)
        trajopt.AddPathLengthCost(1.0)
        trajopt.AddPositionBounds(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())
        limits = np.asarray(scene.description.max_joint_velocity or plant.GetVelocityUpperLimits(), dtype=float)
        trajopt.AddVelocityBounds(-limits, limits)
        trajopt.AddDurationConstraint(0.5, 30.0)
        trajopt.AddPathPositionConstraint(q_start, q_start, 0.0)
        trajopt.AddPathVelocityConstraint(np.zeros(nq), np.zeros(nq), 0.0)
        trajopt.AddPathVelocityConstraint(np.zeros(nq), np.zeros(nq), 1.0)
        world, tool = plant.world_frame(), scene.tool_frame
        trajopt.AddPathPositionConstraint(
            PositionConstraint(plant, world, goal - 1e-4, goal + 1e-4, tool, np.zeros(3), plant_context), 1.0)
        bound = TRAJOPT_MIN_DISTANCE + (0.01 if self._regions_added() else 0.0)
        distance = MinimumDistanceLowerBoundConstraint(plant, bound, plant_context, None, 0.05)
        orientation = OrientationConstraint(plant, world, self._R_held, tool, RotationMatrix(),
                                            TRAJOPT_ORIENTATION_TOLERANCE, plant_context)
        basis = trajopt.basis()
        control = trajopt.control_points()
        for s, q_ref in zip(np.linspace(0.0, 1.0, TRAJOPT_SAMPLES), reference):
            trajopt.AddPathPositionConstraint(distance, s)
            trajopt.AddPathPositionConstraint(orientation, s)
            weights = np.array([basis.EvaluateBasisFunctionI(i, s) for i in range(TRAJOPT_CONTROL_POINTS)])
            error = control @ weights - q_ref
            program.AddQuadraticCost(TRAJOPT_REFERENCE_WEIGHT * error.dot(error), is_convex=True)
        knots = np.asarray(basis.knots()) * duration
        guess_points = [reference[int(round(i))][:, None]
                        for i in np.linspace(0, len(reference) - 1, TRAJOPT_CONTROL_POINTS)]
        trajopt.SetInitialGuess(BsplineTrajectory(BsplineBasis(basis.order(), knots), guess_points))
        result = self._solver.Solve(program)
        if not result.is_success():
            raise NoPathError(f"trajectory optimisation ({self.solver_name}) did not converge: "
                              f"{result.get_solution_result().name}")
        trajectory = trajopt.ReconstructTrajectory(result)
        times = np.linspace(trajectory.start_time(), trajectory.end_time(), 200)
        q = np.array([trajectory.value(t).ravel() for t in times])
        tool_W = self.workcell.controller.tool_positions(q)
        self._memory.q, self._memory.tool = q, tool_W
        return tool_W


def make_planner(method: str, workcell, learner, demonstrations):
    """The planner of ``method`` (one of :data:`METHODS`) for the station.

    Args:
        learner: the FastMarchingLearner of the demonstrations (``fml`` plans with it itself).
        demonstrations: the :class:`~fml_drake.systems.teaching.demonstrations.Demonstrations`.
    """
    demos_W = demonstrations.in_world()
    if method == "fml":
        return learner
    if method == "straight":
        return StraightLinePlanner(workcell, demos_W)
    if method in ("dmp", "dmp_tuned"):
        setting = DMP_DEFAULT if method == "dmp" else DMP_TUNED
        return DmpPlanner(workcell, demos_W, demonstrations.times, name=method, **setting)
    if method == "promp":
        return PrompPlanner(workcell, demos_W)
    if method == "trajopt":
        return TrajectoryOptimizationPlanner(workcell, demos_W)
    raise ValueError(f"unknown method {method!r}; the methods are {', '.join(METHODS)}")
