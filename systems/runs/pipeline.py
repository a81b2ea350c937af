"""The checked-motion pipeline: the stages the loop and the experiments are short lists of.

::

    workcell = make_workcell(scenario)              # scene, checkers, occupancy, once (station.py)
    taught = teach_task(workcell)                   # simulated kinesthetic teaching (teaching.py)
    learner = learn(workcell, taught.demonstrations)
    run = plan_checked_motion(workcell, learner)    # reach check, then one station simulation:
                                                    # plan -> check -> execute, replanning online
    learned = auto_learn(run)                       # the executed plan, if the learner's κ rule took it

Everything a run decided is in its :class:`MotionRun` (dataclasses, a :class:`MotionStatus`
for how it ended; failures the user caused, such as a goal out of the workspace or out of reach,
are exceptions, raised before anything slow runs).
"""

from __future__ import annotations

import copy
import itertools
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import Rgba
from pydrake.math import RotationMatrix
from pydrake.perception import PointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from fml_drake import FastMarchingLearner
from fml_drake.config import FmlConfig
from fml_drake.style import rgb01
from fml_drake.waves import distance_from
from fml_drake.systems.check.goal_search import search_goal_configurations, starts_toward
from fml_drake.systems.check.whole_arm import CheckCode, describe_collision
from fml_drake.systems.runs.measures import ExecutionResult, measure_execution, rollout_errors
from fml_drake.systems.station.kinematics import check_reach, solve_tool_position_ik, tool_position_configurations
from fml_drake.systems.planner.system import MotionKind, MotionStatus, PlannerPhase, ReplanPolicy
from fml_drake.systems.station.diagram import MakeStation

__all__ = [
    "AutoLearning",
    "ExecutionResult",
    "GoalSchedule",
    "MotionRun",
    "auto_learn",
    "check_goal",
    "eq7_margin_of",
    "learn",
    "learner_config",
    "obstacle_aoi_for",
    "plan_checked_motion",
    "run_checked_motion",
    "simulate",
    "simulation_diagram",
    "start_configurations",
]

# s of simulated time after which a run that has not ended is reported as timed out
TIME_LIMIT = 120.0
# statuses another start configuration of the arm may resolve
_RETRY_FROM_ANOTHER_START = (MotionStatus.GOAL_CONFIGURATION_COLLIDES, MotionStatus.IK_STRAYS,
                             MotionStatus.COLLISION_UNRESOLVED)


# -- learn ---------------------------------------------------------------------------------------
def obstacle_aoi_for(obstacles, sat: float, eq7_margin: str = "core") -> float | None:
    """The learner's ``obstacle_aoi`` (cells) for an Eq. 7 margin.

    ``"core"``: None, the learner's default (Eq. 7 acts within ``aoi`` cells). ``"paper"``: the
    paper's F_o,sat is the FM² map saturated at ``sat`` as a fraction of the grid's largest
    obstacle distance d_max, so Eq. 7 acts within ``sat² d_max`` (about 5.6 cm at 1 cm, sat
    0.25) and F there falls below sat.
    """
    if eq7_margin == "core" or not np.any(obstacles):
        return None
    if eq7_margin != "paper":
        raise ValueError(f"eq7_margin must be 'core' or 'paper', got {eq7_margin!r}")
    return float(sat ** 2 * distance_from(obstacles).max())


def eq7_margin_of(workcell, eq7_margin: str | None = None) -> str:
    """The Eq. 7 margin a run uses: ``eq7_margin`` if given (e.g. from the command line), else
    the scenario's ``workspace.eq7_margin``."""
    return workcell.scenario.workspace.eq7_margin if eq7_margin is None else eq7_margin


def learner_config(workcell, eq7_margin: str | None = None) -> FmlConfig:
    """The learner's configuration on the workcell: the scenario's learner block, with the
    ``obstacle_aoi`` the Eq. 7 margin (:func:`eq7_margin_of`) works out from the scene's
    obstacles when it is ``"paper"`` (``"core"`` keeps the block's)."""
    config = workcell.scenario.learner
    obstacle_aoi = obstacle_aoi_for(workcell.all_obstacles, config.sat, eq7_margin_of(workcell, eq7_margin))
    return config if obstacle_aoi is None else config.replace(obstacle_aoi=obstacle_aoi)


def learn(workcell, demonstrations, *, eq7_margin: str | None = None):
    """A FastMarchingLearner on the workcell's grid (configured by :func:`learner_config`), with
    the obstacles present while teaching (``late_*`` ones enter the planner's map when they
    appear), learned from ``demonstrations`` (and their tool orientations, when the task's motions
    reproduce them: ``task.orientation``)."""
    learner = FastMarchingLearner(workcell.grid, learner_config(workcell, eq7_margin), obstacles=workcell.taught_occupancy)
    demos_W = demonstrations.in_world()
    for i, demo in enumerate(demos_W):
        workcell.grid.check_inside(demo, f"demonstration {i}")
    return learner.learn(demos_W, times=demonstrations.times, orientations=taught_orientations(workcell, demonstrations))


def taught_orientations(workcell, demonstrations) -> list | None:
    """The demonstrations' tool orientations in W when the task learns them (``task.orientation:
    learned``), else None: a task that holds the tool learns positions only, as the paper does.

    Raises:
        ValueError: the task learns orientations and the demonstrations carry none.
    """
    if workcell.scenario.task.orientation != "learned":
        return None
    if not demonstrations.carry_orientations:
        raise ValueError("the task reproduces the demonstrations' tool orientations (task.orientation: learned), "
                         "but the demonstrations carry none (a file without qw,qx,qy,qz columns?)")
    return demonstrations.orientations_in_world()


# -- where the arm starts, where it goes ------------------------------------------------------------
def check_goal(workcell, goal) -> np.ndarray:
    """The goal as (3,) floats inside the workspace grid.

    Raises:
        ValueError: not three finite numbers, or outside the workspace.
    """
    goal = np.asarray(goal, dtype=float).reshape(-1)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal must be three finite numbers x y z (metres, W frame), got {goal.tolist()}")
    grid = workcell.grid
    if not grid.contains(goal)[0]:
        raise ValueError(f"goal {goal.tolist()} lies outside the workspace [{grid.lower.tolist()}, {grid.upper.tolist()}]")
    return goal


def start_configurations(workcell, goal, *, start=None, R_WE=None, branches: int = 5, seed: int = 0):
    """Joint configurations to start from (a generator).

    Without ``start`` (the task's tool start), the scenario's home configuration. With it,
    collision-free configurations putting the tool there (inverse kinematics, tool pointing down,
    or turned to ``R_WE`` if given, or the smallest tilt from it that reaches), first near the
    goal's own collision-free configuration, then near home: differential IK continues the
    start's arm branch, so a start on the goal's branch can end collision-free.
    """
    if start is None:
        yield workcell.scene.q_home.copy()
        return
    stage = workcell.known
    diagram, scene = stage.checker.model(), stage.scene
    guesses = []
    try:
        guesses.append(solve_tool_position_ik(diagram, scene, goal, seed=seed)[0])
    except ValueError:
        pass
    guesses.append(scene.q_home)
    yielded = []
    for guess in guesses:
        for q, _ in itertools.islice(tool_position_configurations(diagram, scene, start, R_WE=R_WE, q_guess=guess,
                                                                  seed=seed), branches):
            if all(np.max(np.abs(np.angle(np.exp(1j * (q - other))))) > 0.3 for other in yielded):
                yielded.append(q)
                yield q


# -- the station simulation ---------------------------------------------------------------------------
class GoalSchedule(LeafSystem):
    """
    .. pydrake_system::

        name: GoalSchedule
        output_ports:
        - goal

    The goal (3, W, m): ``goal`` until the first change, then each ``(at, goal)`` change's.

    Args:
        goal: (3,) the first goal. changes: ``(at (s), goal (3,))`` pairs.
    """

    def __init__(self, goal, changes=()):
        super().__init__()
        self._goals = [np.asarray(goal, dtype=float)] + [np.asarray(g, dtype=float) for _, g in sorted(changes)]
        self._times = [-np.inf] + [float(at) for at, _ in sorted(changes)]
        self.DeclareVectorOutputPort("goal", BasicVector(3), self._calc, prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output):
        index = max(i for i, at in enumerate(self._times) if at <= context.get_time())
        output.SetFromVector(self._goals[index])


@dataclass
class MotionRun:
    """One checked motion: everything the station decided and what the arm did.

    Attributes:
        status: how it ended. text: why, in a sentence.
        q_start: (nq,) where the arm started. goal: (3,) the final goal.
        report: the planner's PlannerReport (every motion made, every replan), None if the
            station never ran (the start collided).
        checks: every CheckStatus of the whole-arm check, in order.
        execution: the executed motion's measures (None if the station never ran).
        station: the Station simulated (None if it never ran).
        rollout_error: rad, largest difference between the joints the check predicted for the
            last released plan and the joints differential IK produced.
        commanded_deviation: rad, largest distance of the commanded joint positions (the joint
            PD's target at every plant step) from the check's joint path of that plan.
        start_configurations_tried: how many start configurations were simulated.
        plan_seconds: motion id -> wall time of its FML plan (diagnostics).
        failed_plan_seconds: the wall time of each plan that failed (no path, or the planner's
            solver gave up), in order.
        wall_time: seconds per stage.
        perceived: the station's last
            :class:`~fml_drake.systems.perception.occupancy.PerceivedMap` (its ``changes``: what
            the cameras saw, when), None when the station did not perceive.
        goal_search: the :class:`~fml_drake.systems.check.goal_search.GoalSearch` made when a goal
            configuration collided (None if none did).
        steered_to: the search's
            :class:`~fml_drake.systems.check.goal_search.GoalConfiguration` the run's start was
            chosen toward (None when the run started from a generic start).
    """

    status: MotionStatus
    text: str
    q_start: np.ndarray
    goal: np.ndarray
    report: object = None
    checks: tuple = ()
    execution: ExecutionResult | None = None
    station: object = None
    rollout_error: float = float("nan")
    commanded_deviation: float = float("nan")
    start_configurations_tried: int = 1
    plan_seconds: dict = field(default_factory=dict)
    failed_plan_seconds: list = field(default_factory=list)
    wall_time: dict = field(default_factory=dict)
    perceived: object = None
    goal_search: object = None
    steered_to: object = None

    @property
    def reached(self) -> bool:
        return self.status is MotionStatus.REACHED

    @property
    def plans(self) -> list:
        """Every PLAN motion made (released or rejected)."""
        return [] if self.report is None else [m for m in self.report.plans if m.kind is MotionKind.PLAN]

    @property
    def final_plan(self):
        """The last released PLAN motion (the one that reached the goal), or None."""
        released = [m for m in self.plans if m.released_at is not None]
        return released[-1] if released else None

    @property
    def replans(self) -> tuple:
        return () if self.report is None else self.report.replans

    def verdict(self, motion_id: int):
        """The check's first verdict on a motion (None if it got none)."""
        return next((c for c in self.checks if c.plan_id == motion_id), None)


def simulation_diagram(station, goal, goal_changes=()):
    """The station driven by a :class:`GoalSchedule`, with loggers on ``robot_state``,
    ``desired_state`` (every 1 ms plant step) and ``joint_positions_commanded``.

    The Diagram owns the station's diagram and is released with the Station
    (:meth:`~fml_drake.systems.station.diagram.Station.built_into`): keep the station while
    the Diagram, a Simulator of it or its contexts are in use.

    Returns:
        ``(diagram, logs)``: the Diagram and its VectorLogSink systems by port name.
    """
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    source = builder.AddSystem(GoalSchedule(goal, goal_changes))
    source.set_name("goal_schedule")
    builder.Connect(source.GetOutputPort("goal"), station.diagram.GetInputPort("goal"))
    logs = {}
    nq = station.scene.plant.num_positions(station.scene.robot)
    nx = nq + station.scene.plant.num_velocities(station.scene.robot)
    for name, size, period in (("robot_state", nx, 0.001), ("desired_state", nx, 0.001),
                               ("joint_positions_commanded", nq, station.dik.time_step)):
        logs[name] = builder.AddSystem(VectorLogSink(size, period))
        logs[name].set_name(f"{name}_log")
        builder.Connect(station.diagram.GetOutputPort(name), logs[name].get_input_port())
    for timeline in station.workcell.timelines if station.perceives else ():
        name = f"{timeline.model}_state"  # a moving obstacle's true pose, scored at every step
        logs[name] = builder.AddSystem(VectorLogSink(13, 0.001))
        logs[name].set_name(f"{name}_log")
        builder.Connect(station.diagram.GetOutputPort(name), logs[name].get_input_port())
    diagram = builder.Build()
    station.built_into(diagram)  # released with the station
    return diagram, logs


def _finished(station, root_context, settle_time: float, last_goal_change: float) -> bool:
    state = station.planner.state(station.planner.GetMyContextFromRoot(root_context))
    if state.phase is PlannerPhase.FAILED:
        return True
    t = root_context.get_time()
    return state.phase is PlannerPhase.ARRIVED and t >= max(state.arrived_at + settle_time, last_goal_change)


def simulate(diagram, station, *, goal_changes=(), settle_time: float = 0.5, time_limit: float = TIME_LIMIT,
             chunk: float = 0.05):
    """Simulate a :func:`simulation_diagram` from its default context until the station arrives (and
    settles) or fails; returns the final root context.

    The simulation advances ``chunk`` seconds at a time and stops at the first chunk's end where
    the planner has failed, or arrived at least ``settle_time`` earlier (and no goal change is
    still to come). A perceiving station's late obstacles are moved into place at their
    appearance times, and the moving ones set on each segment of their path at its start (the
    simulation stops there too, :meth:`Station.place_late_obstacles`).
    """
    simulator = Simulator(diagram)
    last_change = max([at for at, _ in goal_changes], default=0.0)
    if station.visualizer is not None:
        station.visualizer.StartRecording()
    # a moving obstacle that appears at 0 s starts moving at once
    station.place_late_obstacles(simulator.get_mutable_context(), -1.0, 0.0)
    simulator.Initialize()
    appearances = station.obstacle_event_times
    now = 0.0
    for step in range(1, int(np.ceil(time_limit / chunk)) + 1):
        end = step * chunk
        for at in [a for a in appearances if now < a <= end]:
            simulator.AdvanceTo(at)
            station.place_late_obstacles(simulator.get_mutable_context(), now, at)
            now = at
        simulator.AdvanceTo(end)
        now = end
        if _finished(station, simulator.get_context(), settle_time, last_change):
            break
    if station.visualizer is not None:
        station.visualizer.StopRecording()
        _hide_until_appearance(station)
        _show_perceived(station, simulator.get_context())
        station.visualizer.PublishRecording()
    return simulator.get_context()


def _show_perceived(station, root_context) -> None:
    """In the meshcat recording, the cells the cameras saw (pink points, one per cell centre),
    each from the time it was first seen (a forgetting map's: snapshots, each shown until the next)."""
    perceived = station.perceived(root_context)
    if perceived is None or not perceived.changes:
        return
    meshcat, grid = station.meshcat, station.workcell.grid
    recording = station.visualizer.get_mutable_recording()
    groups = perceived.changes if not perceived.forgotten else _remembered_snapshots(perceived, grid)
    for k, (seen_at, cells) in enumerate(groups):
        if len(cells) == 0:
            continue
        centres = grid.centres_of(cells)
        cloud = PointCloud(len(centres))
        cloud.mutable_xyzs()[:] = centres.T
        path = f"perceived/{k}"
        meshcat.SetObject(path, cloud, point_size=grid.resolution, rgba=Rgba(*rgb01("perceived"), 0.8))
        recording.SetProperty(0, path, "visible", False)
        recording.SetProperty(recording.frame(seen_at), path, "visible", True)
        if perceived.forgotten and k + 1 < len(groups):  # a snapshot shows until the next one
            recording.SetProperty(recording.frame(groups[k + 1][0]), path, "visible", False)


def _remembered_snapshots(perceived, grid, period: float = 0.2) -> list:
    """``(time, cells)``: the cells a forgetting map held, replayed from its additions and drops,
    at most one snapshot every ``period`` s (each shown until the next)."""
    events = sorted([(t, 0, c) for t, c in perceived.changes] + [(t, 1, c) for t, c in perceived.forgotten],
                    key=lambda e: (e[0], e[1]))
    seen = np.zeros(grid.shape, dtype=bool).reshape(-1)
    snapshots = []
    for i, (t, removal, cells) in enumerate(events):
        seen[cells] = not removal
        last = i + 1 == len(events)
        if last or (events[i + 1][0] > t and (not snapshots or t - snapshots[-1][0] >= period)):
            snapshots.append((t, np.flatnonzero(seen)))
    return snapshots


def _hide_until_appearance(station) -> None:
    """In the meshcat recording, each late obstacle shows from its appearance time on (its body is
    in the simulated plant from the start, see :mod:`fml_drake.systems.station.diagram`)."""
    recording = station.visualizer.get_mutable_recording()
    for name, appears_at in station.workcell.appearances.items():
        if appears_at > 0:
            recording.SetProperty(0, f"visualizer/{name}", "visible", False)
            recording.SetProperty(recording.frame(appears_at), f"visualizer/{name}", "visible", True)


def run_checked_motion(workcell, learner, *, q_start, goal, R_WE_goal=None, policy: ReplanPolicy | None = None,
                       meshcat=None, goal_changes=()) -> MotionRun:
    """One station simulation from ``q_start`` to ``goal``: plan, check, execute, replan online."""
    started = time.perf_counter()
    q_start = np.asarray(q_start, dtype=float)
    checker = workcell.known.checker
    if not checker.CheckConfigCollisionFree(q_start):
        return MotionRun(status=MotionStatus.START_COLLIDES, q_start=q_start, goal=np.asarray(goal),
                         text=f"the start configuration collides ({describe_collision(checker, q_start)})")
    plan_seconds, failed_plan_seconds = {}, []

    def on_plan(motion, seconds):
        if motion is None:
            failed_plan_seconds.append(seconds)
        else:
            plan_seconds[motion.id] = seconds

    station = MakeStation(workcell, learner=learner, q_start=q_start, R_WE_goal=R_WE_goal, policy=policy, meshcat=meshcat,
                          on_plan=on_plan)
    settle = workcell.scenario.motion.settle_time
    diagram, logs = simulation_diagram(station, goal, goal_changes)
    context = simulate(diagram, station, goal_changes=goal_changes, settle_time=settle)
    simulated = time.perf_counter() - started
    report, checks = station.report(context), station.check_history(context)
    final_goal = np.asarray(goal_changes[-1][1] if goal_changes else goal, dtype=float)
    status, text = report.status or MotionStatus.TIMED_OUT, report.status_text or "the run did not end in time"
    started = time.perf_counter()
    execution = measure_execution(workcell, logs, context, report, final_goal, policy)
    rollout_error, deviation = rollout_errors(station, logs, context, execution)
    return MotionRun(status=status, text=text, q_start=q_start, goal=final_goal, report=report, checks=checks,
                     execution=execution, station=station, rollout_error=rollout_error, commanded_deviation=deviation,
                     plan_seconds=plan_seconds, failed_plan_seconds=failed_plan_seconds,
                     wall_time={"station": simulated, "measure": time.perf_counter() - started},
                     perceived=station.perceived(context))


def plan_checked_motion(workcell, learner, *, goal=None, start=None, policy: ReplanPolicy | None = None,
                        meshcat=None, seed: int = 0) -> MotionRun:
    """The task's motion, checked and executed: the reach check, then the station from each start
    configuration (:func:`start_configurations`) until one reaches the goal or a failure another
    start cannot resolve.

    ``goal`` and ``start`` (tool positions in W, m) default to the task's. With learned
    orientations (``task.orientation: learned``) the arm is placed at the start with the tool
    turned as the experience has it there, and the reach check asks for the demonstrations'
    final orientation at the goal.

    Raises:
        ValueError: the goal is outside the workspace.
        GoalOutOfReach: the arm cannot reach the goal (a ValueError too).
    """
    task = workcell.scenario.task
    policy = ReplanPolicy() if policy is None else policy
    goal = check_goal(workcell, task.goal if goal is None else goal)
    start = task.start if start is None else check_goal(workcell, start)
    changes = tuple((change.at, check_goal(workcell, change.goal)) for change in task.goal_changes)
    R_start, R_goal = _learned_end_orientations(workcell, learner, start)
    run, tried, reach_seconds, search, limit, steered_tried = None, 0, 0.0, None, policy.start_branches, 0
    starts = ((q, None) for q in start_configurations(workcell, goal, start=start, R_WE=R_start,
                                                       branches=policy.start_branches, seed=seed))
    while tried < limit:
        q_start, toward = next(starts, (None, None))
        if q_start is None:
            break
        started = time.perf_counter()
        reach = check_reach(workcell.controller, q_start, goal, R_WE=R_goal, seed=seed)
        reach_seconds += time.perf_counter() - started
        tried += 1
        # a start chosen on a free goal configuration's branch turns the tool to that configuration's orientation
        run = run_checked_motion(workcell, learner, q_start=q_start, goal=goal, policy=policy, meshcat=meshcat,
                                 R_WE_goal=reach.R_WE_goal if toward is None else toward.R_WE, goal_changes=changes)
        if toward is not None:
            steered_tried += 1
            run.steered_to = toward
        if run.status is MotionStatus.GOAL_CONFIGURATION_COLLIDES and search is None and not changes:
            search, steered = _search_goal_configurations(workcell, run, goal, start, R_start, seed)
            starts, limit = itertools.chain(steered, starts), limit + len(search.free)
        if run.status not in _RETRY_FROM_ANOTHER_START:
            break
    if run is None:
        raise ValueError(f"no collision-free configuration puts the tool at the start {np.asarray(start).tolist()} m")
    if search is not None and not run.reached:
        run.text += f"; before refusing, the goal's arm configurations were {search.describe()}"
        if search.found and start is None:
            run.text += ", but the arm starts at its home configuration, on another branch"
        elif search.found:
            run.text += (f", and the {steered_tried} start(s) chosen on their branches did not reach them "
                         f"collision-free (the last: {run.status.value})" if steered_tried else ", but differential IK run back from each to the start does not reach "
                         "it: the arm cannot follow those branches from the start")
    run.goal_search = search
    run.start_configurations_tried = tried
    run.wall_time["reach"] = reach_seconds
    return run


def _search_goal_configurations(workcell, run, goal, start, R_start, seed):
    """(GoalSearch, starts): the goal's other arm configurations (goal_search) after ``run`` ended
    with its goal configuration colliding, and start configurations on their branches (none when
    the arm starts at home: its start is not a choice)."""
    verdict = next((c for c in reversed(run.checks) if c.code is CheckCode.GOAL_CONFIGURATION_COLLIDES), None)
    if workcell.perceives:
        # what the station knew: the scene as taught and the cells its cameras had seen
        world = workcell.perceived_world()
        checker, scene = world.checker_for(run.perceived), world.scene
    else:
        stage = workcell.stages[0 if verdict is None else verdict.stage]
        checker, scene = stage.checker, stage.scene
    plans = run.plans
    R_held = plans[-1].end_orientation if plans else workcell.controller.X_WE(run.q_start).rotation()
    search = search_goal_configurations(checker, scene, goal, R_held, q_guesses=(run.q_start,), seed=seed)
    if start is None or not search.found:
        return search, iter(())
    return search, starts_toward(workcell, start, search.free, R_WE=R_start, exclude=(run.q_start,))


def _learned_end_orientations(workcell, learner, start):
    """(R_start, R_goal): with learned orientations, the experience's at ``start`` (None without a
    start) and the demonstrations' final one; (None, None) when the tool is held."""
    if workcell.scenario.task.orientation != "learned":
        return None, None
    R_start = None if start is None else RotationMatrix(Quaternion(learner.orientation_at(start)[0]))
    return R_start, RotationMatrix(Quaternion(learner.default_goal_orientation))


# -- auto-learning ---------------------------------------------------------------------------------------
@dataclass
class AutoLearning:
    """The executed plan and the map kept after it (paper section 3.3).

    Attributes:
        learner: the map the plan was made on (the learner plus the obstacles known then), with
            the plan's path in its experience if the learner's rule took it.
        plan: the executed plan's PlanResult (``kappa``; ``auto_learned``: the learner's rule,
            κ below its threshold, took the path).
    """

    learner: object
    plan: object


def auto_learn(run: MotionRun) -> AutoLearning | None:
    """The map after the run: the executed plan's path learned if the learner's rule takes it.

    The planner's plans are queries (see :class:`~fml_drake.systems.planner.system.FmlPlanner`):
    the plan the check released and the arm completed is offered to the learner's rule
    (:meth:`~fml_drake.learning.FastMarchingLearner.auto_learn`) here, on a copy of the map it
    was made on, with the orientations the arm was commanded along it (None when the tool was
    held). None if nothing reached the goal.
    """
    final = run.final_plan
    if not run.reached or final is None:
        return None
    # a copy: the planner's map is the learner itself while no obstacle was added, and it is not changed
    working = copy.deepcopy(run.station.planner.working_learner(final.created_at, run.report.regions[: final.regions]))
    return AutoLearning(learner=working, plan=working.auto_learn(final.plan, orientations=final.orientations))
