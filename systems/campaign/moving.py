"""Seeded moving-obstacle scenes, and FML's perceiving station run on each.

Scene ``index`` of seed ``seed`` is a function of ``(seed, index)`` and the base scenario alone
(``numpy.random.default_rng([seed, index, 26])``). From the base (default: the shipped
``box_slides_across``, a perceiving station with two RGB-D cameras) a scene keeps the table,
the cameras, the taught moves and the goal, and adds one moving body, ``late_mover``:

- **Shape and size**: a box (edges 4-14 cm, 10-30 cm tall when standing) or a cylinder
  (radius 2-5 cm, length 10-35 cm), either *standing* on the table (sliding 2 mm above its
  top, pushed across it) or *held* in the air at the height of the taught moves (gravity off),
  a held cylinder lying horizontal, as a person's forearm reaching in. Bodies are turned 0 or
  90 degrees about z: the whole-arm check holds the perceived cells as boxes, and a body turned
  at another angle is a staircase of hundreds of them, which Drake's collision checker adds at
  a cost that grows about as the cube of their number (docs/moving_obstacles.md, Limits).
- **Path**: straight through a point near a taught move (between 20 % and 75 % of its
  via-point polyline, within :data:`PLACEMENT_SPREAD`), from 12-30 cm before it to 12-35 cm
  past it along a random horizontal direction; in :data:`TURN_PROBABILITY` of the scenes the
  path turns once (30-90 degrees) after the crossing. All of it inside the workspace.
- **Speed** 3-15 cm/s, uniform. **Timing**: the body reaches the crossing point at 0.6-1.4
  times (uniform) the tool's nominal time there (the move's arc length to it over the
  scenario's ``max_tool_speed``, times :data:`NOMINAL_SLOWDOWN` for the ramps and the slower
  map), so the two meet about when the arm passes; it appears no earlier than
  :data:`FIRST_APPEARANCE` (0.3 s; its path before the crossing is shortened to fit, to at
  least 4 cm).
- **Rare sweeps into an arm at rest**: every position of the body along its path (each
  :data:`SWEEP_STEP`) keeps :data:`SWEEP_CLEARANCE` from the arm at the goal's configuration,
  where the arm ends at rest, and where the body appears it keeps :data:`APPEAR_CLEARANCE` from
  the arm at home (the arm has barely left home at the earliest appearance, 0.3 s, and the
  perceived cells are the body grown by the dilation and rounded to cells); a scene that does
  not is drawn again. (The arm may still
  stop on the body's way, which the station does when the body blocks its path: such steps are
  counted apart, ``colliding_steps_arm_at_rest``.)

The body is perceived (the cameras see it move; the map forgets where it was), the station
replans at map changes, holds the arm when no safe plan exists and scores every 1 ms step
against the body's logged true pose (:mod:`~fml_drake.systems.check.moving`). A scene is
written as ``moving_<index>.scenario.yaml`` with its body's SDF file beside it, so
``fml-drake loop --scenario FILE`` replays it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import pathlib
import pickle
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective

from fml_drake.systems.campaign.evaluate import _taught as taught_once
from fml_drake.systems.campaign.scenes import (PLACEMENT_SPREAD, SceneObstacle, _is_late, _move_polylines,
                                               _point_along, _table_top, base_workcell, goal_configuration)
from fml_drake.systems.check.moving import MovingBodiesTruth
from fml_drake.systems.check.whole_arm import CheckCode
from fml_drake.systems.planner.system import MotionKind
from fml_drake.systems.runs.pipeline import plan_checked_motion
from fml_drake.systems.scenario.schema import MovingObstacle, Scenario, dump_scenario, load_scenario
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.station.kinematics import GoalOutOfReach

__all__ = ["MOVING_BASE", "MOVING_COLUMNS", "MovingJob", "MovingOutcome", "MovingSceneSpec", "make_moving_scene",
           "moving_row", "run_moving_job", "run_moving_scene", "write_moving_scene"]

MOVING_BASE = "box_slides_across"
MOVER = "late_mover"
SPEED = (0.03, 0.15)  # m/s
FIRST_APPEARANCE = 0.3  # s after the motion starts: the earliest a body appears (the first plan is made before)
MEETING = (0.6, 1.4)  # the body reaches the crossing at this times the tool's nominal time there
NOMINAL_SLOWDOWN = 1.4  # the tool's nominal time along a move: its arc length / max tool speed, times this
YAWS = (0.0, math.pi / 2)  # rad, a body's turn about z
MIN_BEFORE = 0.04  # m, the least path before the crossing
BEFORE = (0.12, 0.30)  # m of path before the crossing point
AFTER = (0.12, 0.35)  # m after it
TURN_PROBABILITY = 0.3
TURN = (30.0, 90.0)  # degrees, either way
POST_HEIGHT = (0.10, 0.30)  # m, a standing box's height
SLIDE_GAP = 0.002  # m, a standing body's bottom above the table top
HELD_GAP = 0.02  # m, a held body's bottom at least this above the table top
SWEEP_STEP = 0.02  # m between the positions tested against the arm at home and at the goal
SWEEP_CLEARANCE = 0.02  # m
APPEAR_CLEARANCE = 0.04  # m from the arm at home where the body appears (dilation, cells, the arm's first 0.3 s)
CROSSING = (0.2, 0.75)  # fraction of a taught move's via-point polyline where the path crosses it
MAX_ATTEMPTS = 150


@dataclass(frozen=True)
class MovingSceneSpec:
    """A generated moving-obstacle scene.

    Attributes:
        seed, index: the campaign seed and the scene's number. base: the base scenario.
        body: the moving body (:class:`~fml_drake.systems.campaign.scenes.SceneObstacle`; its
            ``centre`` is where it appears).
        rpy: (3,) rad, its orientation (kept along the path).
        standing: True: it slides on the table; False: it is held in the air.
        waypoints: ((3,), ...) m, W: where its centre runs to, in order.
        speed: m/s. appears_at: s after the motion starts.
        crossing: (3,) m, the point near a taught move its path runs through.
        attempts: draws it took (diagnostics).
    """

    seed: int
    index: int
    base: str
    body: SceneObstacle
    rpy: tuple
    standing: bool
    waypoints: tuple
    speed: float
    appears_at: float
    crossing: tuple
    attempts: int = 1

    @property
    def name(self) -> str:
        return f"moving_{self.index:04d}"

    @property
    def path(self) -> np.ndarray:
        """(n + 1, 3) m: where the body appears, then its waypoints."""
        return np.vstack([np.asarray(self.body.centre, dtype=float)[None], np.asarray(self.waypoints, dtype=float)])

    @property
    def path_length(self) -> float:
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())

    @property
    def turns(self) -> int:
        return len(self.waypoints) - 1

    def describe(self) -> str:
        kind = "standing" if self.standing else "held"
        size = ("{:.0f} x {:.0f} x {:.0f} cm".format(*(100 * np.asarray(self.body.size))) if self.body.shape == "box"
                else f"radius {100 * self.body.size[0]:.0f} cm, length {100 * self.body.size[2]:.0f} cm")
        return (f"a {kind} {self.body.shape} ({size}) appearing at {self.appears_at:.2f} s, moving at "
                f"{100 * self.speed:.1f} cm/s over {100 * self.path_length:.0f} cm"
                + (f" with {self.turns} turn" if self.turns else ""))

    def scenario(self, body_file) -> Scenario:
        """The scene as a Scenario; ``body_file``: the body's SDF file."""
        scenario = load_scenario(self.base)
        directives = [d for d in scenario.directives if not _is_late(d)]
        url = pathlib.Path(body_file).resolve().as_uri()
        directives.append(ModelDirective(add_model=AddModel(name=MOVER, file=url)))
        rotation = Rotation(RollPitchYaw(*self.rpy))
        directives.append(ModelDirective(add_weld=AddWeld(
            parent="world", child=f"{MOVER}::body",
            X_PC=Transform(translation=list(self.body.centre), rotation=rotation))))
        task = dataclasses.replace(
            scenario.task, late_obstacles=[], goal_changes=[],
            moving_obstacles=[MovingObstacle(model=MOVER, appears_at=self.appears_at,
                                             waypoints=np.asarray(self.waypoints, dtype=float), speed=self.speed)])
        # a held body does not stand on the table: its seen cells are not filled down to it
        support = scenario.perception.support_height if self.standing else None
        perception = dataclasses.replace(scenario.perception, late_obstacles="perceived", support_height=support)
        return dataclasses.replace(scenario, directives=directives, task=task, name=self.name, perception=perception)


def _rotation(rpy) -> np.ndarray:
    return RollPitchYaw(*rpy).ToRotationMatrix().matrix()


def _half_extent(body: SceneObstacle, rpy) -> np.ndarray:
    """(3,) half edges of the turned body's axis-aligned bounding box in W, m."""
    return np.abs(_rotation(rpy)) @ body.half_extent


def _draw(rng, polylines, table_top: float, tool_speed: float):
    """One candidate: (body, rpy, standing, waypoints, speed, appears_at, crossing)."""
    shape = "box" if rng.random() < 0.5 else "cylinder"
    standing = bool(rng.random() < 0.5)
    # axis-aligned (turned 0 or 90 degrees about z): the check's boxes of its perceived cells stay few
    yaw = float(rng.choice(YAWS))
    if shape == "box":  # a standing box is a post, 10-30 cm tall
        size = tuple(float(v) for v in np.round(rng.uniform(0.04, 0.14, 3), 4))
        if standing:
            size = size[:2] + (float(np.round(rng.uniform(*POST_HEIGHT), 4)),)
        rpy = (0.0, 0.0, yaw)
    else:
        radius, length = float(np.round(rng.uniform(0.02, 0.05), 4)), float(np.round(rng.uniform(0.10, 0.35), 4))
        size = (radius, radius, length)
        rpy = (0.0, 0.0, yaw) if standing else (0.0, math.pi / 2, yaw)  # held: lying, as a forearm
    rpy = tuple(float(np.round(a, 4)) for a in rpy)
    move = polylines[int(rng.integers(len(polylines)))]
    fraction = float(rng.uniform(*CROSSING))
    crossing = _point_along(move, fraction) + rng.uniform(-1, 1, 3) * PLACEMENT_SPREAD
    arc = float(np.linalg.norm(np.diff(move, axis=0), axis=1).sum())
    body = SceneObstacle(MOVER, shape, size, (0.0, 0.0, 0.0))
    half = _half_extent(body, rpy)
    if standing:
        crossing[2] = table_top + SLIDE_GAP + half[2]
    else:
        crossing[2] = max(crossing[2], table_top + HELD_GAP + half[2])
    heading = float(rng.uniform(-math.pi, math.pi))
    direction = np.array([math.cos(heading), math.sin(heading), 0.0])
    speed = float(np.round(rng.uniform(*SPEED), 4))
    # the body reaches the crossing about when the tool would (it appears at least FIRST_APPEARANCE in)
    meets = float(rng.uniform(*MEETING)) * fraction * arc / tool_speed * NOMINAL_SLOWDOWN
    before = min(float(rng.uniform(*BEFORE)), max((meets - FIRST_APPEARANCE) * speed, MIN_BEFORE))
    appears = float(np.round(max(meets - before / speed, FIRST_APPEARANCE), 3))
    start = crossing - before * direction
    points = [crossing + float(rng.uniform(*AFTER)) * direction]
    if rng.random() < TURN_PROBABILITY:
        turn = math.radians(float(rng.uniform(*TURN))) * (1 if rng.random() < 0.5 else -1)
        heading += turn
        points.append(points[0] + float(rng.uniform(*AFTER)) * np.array([math.cos(heading), math.sin(heading), 0.0]))
    body = dataclasses.replace(body, centre=tuple(float(v) for v in np.round(start, 4)))
    waypoints = tuple(tuple(float(v) for v in np.round(p, 4)) for p in points)
    return body, rpy, standing, waypoints, speed, appears, tuple(float(v) for v in np.round(crossing, 4))


def make_moving_scene(seed: int, index: int, base: str = MOVING_BASE) -> MovingSceneSpec:
    """Scene ``index`` of ``seed`` (see the module docstring): a function of (seed, index, base) alone.

    Raises:
        ValueError: a negative seed or index, a base without cameras or with no goal in reach,
            or no valid scene within :data:`MAX_ATTEMPTS` draws.
    """
    seed, index = int(seed), int(index)
    if seed < 0 or index < 0:
        raise ValueError(f"the seed and the scene index must be >= 0, got seed {seed}, index {index}")
    workcell = base_workcell(str(base))
    if not workcell.scenario.cameras:
        raise ValueError(f"the base scenario {base!r} has no cameras: a moving-obstacle scene is perceived")
    try:
        q_goal = goal_configuration(workcell, workcell.scenario.task.goal)
    except GoalOutOfReach as error:
        raise ValueError(f"the base scenario {base!r}'s goal is out of the arm's reach: {error}") from error
    rng = np.random.default_rng([seed, index, 26])
    polylines = _move_polylines(workcell)
    table_top, grid = _table_top(workcell), workcell.grid
    tool_speed = float(workcell.scenario.motion.max_tool_speed)
    for attempt in range(1, MAX_ATTEMPTS + 1):
        body, rpy, standing, waypoints, speed, appears, crossing = _draw(rng, polylines, table_top, tool_speed)
        spec = MovingSceneSpec(seed=seed, index=index, base=str(base), body=body, rpy=rpy, standing=standing,
                               waypoints=waypoints, speed=speed, appears_at=appears, crossing=crossing,
                               attempts=attempt)
        half = _half_extent(body, rpy)
        corners = np.concatenate([spec.path - half, spec.path + half])
        if not grid.contains(corners).all():
            continue
        if _clear_of_arm(workcell, spec, q_goal, workcell.scene.q_home):
            return spec
    raise ValueError(f"no valid moving scene {index} for seed {seed} in {MAX_ATTEMPTS} draws (base {base!r})")


def _sweep(path: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline ``path`` at most ``step`` apart, its corners included."""
    points = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(math.ceil(np.linalg.norm(b - a) / step)), 1)
        points.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.asarray(points)


def _clear_of_arm(workcell, spec: MovingSceneSpec, q_goal, q_home=None) -> bool:
    """Every position of the body along its path keeps :data:`SWEEP_CLEARANCE` from the arm at
    ``q_goal``, and (given ``q_home``) the body where it appears keeps :data:`APPEAR_CLEARANCE` from
    the arm at home."""
    R = RollPitchYaw(*spec.rpy).ToRotationMatrix()
    with tempfile.TemporaryDirectory() as folder:
        truth = MovingBodiesTruth(spec.scenario(_write_body(spec, pathlib.Path(folder))), [MOVER],
                                  reach=2 * APPEAR_CLEARANCE)
    tests = [(q_goal, p, SWEEP_CLEARANCE) for p in _sweep(spec.path, SWEEP_STEP)]
    if q_home is not None:
        tests.insert(0, (q_home, spec.path[0], APPEAR_CLEARANCE))
    return all(truth.distances(q, {MOVER: RigidTransform(R, p)}) >= least for q, p, least in tests)


def _write_body(spec: MovingSceneSpec, folder: pathlib.Path) -> pathlib.Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{spec.name}_{MOVER}.sdf"
    path.write_text(spec.body.sdf(), encoding="utf-8")
    return path


def write_moving_scene(spec: MovingSceneSpec, out_dir) -> pathlib.Path:
    """Write the scene's scenario file (its body's SDF under ``obstacles/``) in ``out_dir``."""
    out_dir = pathlib.Path(out_dir)
    body = _write_body(spec, out_dir / "obstacles")
    path = out_dir / f"{spec.name}.scenario.yaml"
    header = (f"# Moving-obstacle scene {spec.index} of seed {spec.seed} (base scenario {spec.base!r}): "
              f"{spec.describe()}.\n# Replay: fml-drake loop --scenario {path.resolve()}\n")
    path.write_text(header + dump_scenario(spec.scenario(body)), encoding="utf-8")
    return path


# -- running a scene --------------------------------------------------------------------------------------
MOVING_COLUMNS = ("scene", "shape", "standing", "speed_m_s", "appears_at_s", "path_length_m", "turns", "status",
                  "reason", "reached", "collision_free", "colliding_steps_while_arm_moves",
                  "colliding_steps_arm_at_rest", "colliding_steps_static", "min_clearance_moving_mm",
                  "ended_at_rest", "stops", "replans", "plans", "rejected_plans", "plan_time_median_s",
                  "plan_time_max_s", "duration_s", "goal_error_mm", "wall_s")


@dataclass(frozen=True)
class MovingJob:
    """One moving-obstacle scene (picklable)."""

    seed: int
    index: int
    base: str = MOVING_BASE


@dataclass
class MovingOutcome:
    """A scene and its row of :data:`MOVING_COLUMNS`."""

    spec: MovingSceneSpec
    row: dict


def moving_row(spec: MovingSceneSpec, run, wall_s: float) -> dict:
    """The measures (:data:`MOVING_COLUMNS`) of FML's MotionRun on a moving scene."""
    execution = None if run is None else run.execution
    moving = None if execution is None else execution.moving
    while_moving = 0 if moving is None else moving.while_moving
    at_rest = 0 if moving is None else moving.while_stopped
    seconds = sorted(({} if run is None else run.plan_seconds).values())
    plans = [] if run is None else run.plans
    stops = 0 if run is None or run.report is None else sum(1 for m in run.report.released if m.kind is MotionKind.STOP)
    rejected = sum(1 for m in plans if (v := run.verdict(m.id)) is not None and v.code is not CheckCode.FREE)
    rest = math.nan
    if execution is not None and len(execution.v):
        rest = bool(np.abs(execution.v[-1]).max() < 1e-2)
    return {
        "scene": spec.index, "shape": spec.body.shape, "standing": spec.standing, "speed_m_s": spec.speed,
        "appears_at_s": spec.appears_at, "path_length_m": spec.path_length, "turns": spec.turns,
        "status": "error" if run is None else run.status.value, "reason": "" if run is None or run.reached else run.text,
        "reached": run is not None and run.reached,
        "collision_free": execution is not None and execution.collision_free,
        "colliding_steps_while_arm_moves": while_moving, "colliding_steps_arm_at_rest": at_rest,
        "colliding_steps_static": math.nan if execution is None else execution.colliding_steps - while_moving - at_rest,
        "min_clearance_moving_mm": math.nan if moving is None else float(moving.clearance.min(initial=np.inf)) * 1000,
        "ended_at_rest": rest, "stops": stops, "replans": 0 if run is None else len(run.replans), "plans": len(plans),
        "rejected_plans": rejected,
        "plan_time_median_s": float(np.median(seconds)) if seconds else math.nan,
        "plan_time_max_s": float(seconds[-1]) if seconds else math.nan,
        "duration_s": math.nan if execution is None else execution.duration,
        "goal_error_mm": math.nan if execution is None else execution.goal_error * 1000,
        "wall_s": wall_s,
    }


def run_moving_scene(job: MovingJob) -> MovingOutcome:
    """Make the job's scene and run FML's perceiving station on it (see the module docstring).

    A run that raises is recorded with status ``error`` and the exception as its reason.

    Raises:
        ValueError: no valid scene for (seed, index).
    """
    logging.getLogger("drake").setLevel(logging.WARNING)
    started = time.perf_counter()
    spec = make_moving_scene(job.seed, job.index, job.base)
    _, learner = taught_once(job.base)
    run, error = None, None
    with tempfile.TemporaryDirectory() as folder:
        try:
            workcell = make_workcell(load_scenario(spec.scenario(_write_body(spec, pathlib.Path(folder)))))
            run = plan_checked_motion(workcell, learner)
        except Exception as failure:  # recorded with the scene; the others run on
            error = " ".join(f"{type(failure).__name__}: {failure}".split())
    row = moving_row(spec, run, time.perf_counter() - started)
    if error is not None:
        row["status"], row["reason"] = "error", error
    return MovingOutcome(spec=spec, row=row)


def run_moving_job(job: MovingJob) -> MovingOutcome:
    """:func:`run_moving_scene` in a child process of its own: the function a moving campaign's
    workers run.

    A scene whose run ends the process (a crash in Drake's C++, say) then costs that scene
    alone, and whatever a run leaves in the C allocator's heap is given back with the child.
    (The child processes were first made because each perceiving run kept its whole simulation,
    about 0.4 GB; the Station now releases its diagrams, :mod:`fml_drake.systems.station.lifetime`.)
    Teaching and learning, once per process, are then made for each scene (about 5 s of its
    30-60).

    Raises:
        RuntimeError: the child failed; its last output is in the message.
    """
    with tempfile.TemporaryDirectory() as folder:
        out = pathlib.Path(folder) / "outcome.pickle"
        child = subprocess.run([sys.executable, "-c", _CHILD, str(job.seed), str(job.index), job.base, str(out)],
                               capture_output=True, text=True)
        if child.returncode != 0 or not out.exists():
            tail = " ".join((child.stderr or child.stdout).split()[-60:])
            raise RuntimeError(f"the run of moving scene {job.index} (seed {job.seed}) failed in its process "
                               f"(exit code {child.returncode}): {tail}")
        return pickle.loads(out.read_bytes())


# the child imports this module by its name, so the outcome it pickles is this module's classes
_CHILD = "import sys; from fml_drake.systems.campaign.moving import _main; sys.exit(_main(sys.argv[1:]))"


def _main(argv) -> int:
    """The child's work: scene INDEX of SEED on BASE, its outcome pickled to OUT (``argv``: the four)."""
    seed, index, base, out = argv
    outcome = run_moving_scene(MovingJob(int(seed), int(index), base))
    pathlib.Path(out).write_bytes(pickle.dumps(outcome))
    return 0
