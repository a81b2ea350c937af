"""``fml-drake experiment N|all``: the paper's five 3-D UR3 experiments (section 4.2), in simulation.

Every experiment runs the same pipeline on its scenario (``fml_drake/models/scenarios``):

1. **Teach** its demonstrations by simulated kinesthetic teaching
   (:func:`fml_drake.systems.teaching.teach`): the virtual hand grips the tool at the first
   via-point (the arm placed there by inverse kinematics, tool pointing down as in the home
   pose) and pulls it through the via-points; ``late_*`` obstacles are absent. A move the
   arm gets stuck on is taught again from the posture its end needs.
2. **Learn** them with FML on the paper's grid and parameters: 150^3 cells at 1 cm,
   aoi 5 voxels, sat 0.25, κ threshold 0.6. Obstacles present while teaching are known to
   the learner; ``late_*`` obstacles are added afterwards with Eq. 7, whose reach round the
   obstacles follows the paper's FM² saturation by default (``EQ7_MARGINS``).
3. **Plan** from the paper's P0 to its Pf (FML, auto-learning deferred until the plan is
   checked) and turn the tool path into joints with differential IK.
4. **Check** the whole arm along the joint path; a colliding plan is never executed: the
   colliding tool positions become obstacles and the planner tries again, or the arm starts
   from another configuration (:func:`plan_checked_motion`).
5. **Auto-learn** (paper section 3.3): a checked path with κ < 0.6 is added to the
   experience, and the same query is planned again to show it is now known.
6. **Execute** on the simulated arm (PD + gravity feed-forward) and measure it.
7. **Write** ``experiment_N/``: ``figure.png`` (demonstrations, path, start point, and the
   3-D velocity map, like the paper's Figs. 23-29), ``playback.html`` (meshcat),
   ``playback.rrd`` (rerun), ``demonstrations.csv`` and ``results.json``.

Frames and units. The paper gives P0 and Pf in cm in the frame of its 150 x 150 x 150 cm
grid; here that grid frame is the world W: the grid spans [0, 1.5]^3 m from W's origin, so a
paper point in cm divided by 100 is a W point in metres. The table top is the plane
z = 0.80 m (table centre at x = 0.50, y = 1.00, 95 x 90 cm); in experiments 1, 2, 3 and 5 the
UR3 base is on the table at (0.55, 1.05, 0.80), axes parallel to W. Experiment 4's points
are 81 cm apart, more than a UR3 on that table spans, so its scenario stands the arm on a
pedestal at (1.36, 0.43, 0.80), turned 39 degrees about z. There P0 = [140, 5, 120] cm is
outside what the UR3 reaches with the tool pointing straight down (it is at the edge of its
reach); the arm starts there with the tool tilted by the smallest angle that reaches it
(0.15 rad steps) and holds that orientation over the motion (Pf is reachable with it; where
a goal is not, the orientation is turned to the goal's over the motion).

Demonstrations (via-points in W, metres), chosen from the paper's description of each
experiment, never from its κ:

1. *around the table only*: teaching moves from behind the arm (y ~ 1.3 m) round its left
   side to in front of it (y ~ 0.8 m), plus one move on the arm's right.
2. *a static box known while teaching*: the same kind of moves, which go over or round the
   box to reach behind it.
3. *experiment 1's demonstrations*, then a box (``late_box``, 16 x 10 x 25 cm) standing
   across the corridor of its three moves from behind the arm to its front, between P0 and
   Pf: every one of those moves goes through it (the paper's Fig. 26), so a path from P0 to
   Pf has to leave what was taught.
4. *only vertical motions*: raising and lowering the tool at five places round the arm.
5. *incorrect data*: seeded random polylines with sharp turns near the start and the goal.
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Experiment",
    "EXPERIMENTS",
    "PAPER_RESULTS",
    "add_arguments",
    "run",
    "run_experiment",
    "run_all",
    "format_table",
    "experiment_demonstrations",
    "teach_experiment",
    "plan_checked_motion",
    "CheckedMotion",
    "experiment_figure",
    "turning_angles_per_cm",
    "resample_by_arc_length",
    "tool_position_configurations",
    "solve_tool_position_ik",
    "obstacle_aoi_for",
]

# Paper parameters (section 4.2).
GRID_RESOLUTION = 0.01
SAT = 0.25
AOI = 5
KAPPA_THRESHOLD = 0.6
# Teaching and motion settings of these experiments.
TEACHING_TIME_STEP = 0.004  # s; the teaching results match 0.002 s to ~1e-6 m
MAX_TOOL_SPEED = 0.25  # m/s where F = 1
MAX_TOOL_ACCELERATION = 0.5  # m/s^2
MAX_REPLANS = 3
# m: radius of the colliding region added round each colliding tool position (the loop's
# default is 6 cm); the start and the goal keep a free ball of KEEP_FREE_RADIUS, and balls
# near them shrink to stay outside it, so a replan can still reach them (colliding_region).
REGION_RADIUS = 0.03
KEEP_FREE_RADIUS = 0.02
START_BRANCHES = 5  # start configurations tried when the arm cannot reach the goal collision-free
# m: a taught move ending further from its last via-point got stuck (TeachingResult.stuck)
BLOCKED_TEACHING_GAP = 0.02
MAX_IK_ERROR = 0.005  # m: a joint path whose tool strays further from the plan is not executed
EXPERIMENT_5_SEED = 5
TABLE_TOP_Z = 0.80  # m, in every scenario (the pedestal's top too)
# How far Eq. 7 slows F round the obstacles:
# "paper": F_o,sat is the paper's FM² map with saturation sat as a fraction of the largest
#   obstacle distance d_max on the grid, F_o = min(d / (sat d_max), 1); Eq. 7 then acts
#   where F_o < sat, i.e. within sat^2 d_max (about 5.6 cm here) of every obstacle, and
#   F there falls below sat (which is how the paper's κ of 0.21 and 0.105 can be below sat).
#   The learner gives exactly that map with obstacle_aoi = sat^2 d_max (cells): its Eq. 7
#   acts within obstacle_aoi cells, F rising from 0 to sat there.
# "core": the learner's default, obstacle_aoi = aoi (Eq. 7 acts within aoi = 5 cells).
EQ7_MARGINS = ("paper", "core")


@dataclass(frozen=True)
class Experiment:
    """One of the paper's 3-D experiments.

    Attributes:
        number: 1..5.
        title: a short name.
        section: the paper's section.
        scenario: shipped scenario name.
        start_cm, goal_cm: the paper's P0 and Pf, cm, grid (= W) frame.
        demonstrations_of: the experiment whose demonstrations are taught (itself by default).
        description: what is taught and asked, in one sentence.
    """

    number: int
    title: str
    section: str
    scenario: str
    start_cm: tuple
    goal_cm: tuple
    description: str
    demonstrations_of: int | None = None

    @property
    def start_W(self) -> np.ndarray:
        return np.asarray(self.start_cm, dtype=float) / 100.0

    @property
    def goal_W(self) -> np.ndarray:
        return np.asarray(self.goal_cm, dtype=float) / 100.0

    @property
    def teaching_source(self) -> int:
        return self.number if self.demonstrations_of is None else self.demonstrations_of


EXPERIMENTS = {
    1: Experiment(1, "empty workspace", "4.2.1", "empty", (30, 130, 110), (40, 78, 87),
                  "demonstrations taught around the table only"),
    2: Experiment(2, "static box known at teaching", "4.2.2", "static_box", (30, 130, 110), (40, 78, 87),
                  "demonstrations avoid a box present while teaching; the goal is behind the box"),
    3: Experiment(3, "box added after teaching", "4.2.3", "box_added_later", (28, 130, 100), (25, 87, 89),
                  "experiment 1's demonstrations, then a box across them (Eq. 7)", demonstrations_of=1),
    4: Experiment(4, "segregated data", "4.2.4", "segregated_data", (140, 5, 120), (100, 55, 70),
                  "only vertical motions taught; the path asked for needs a horizontal component"),
    5: Experiment(5, "incorrect data", "4.2.5", "incorrect_data", (40, 87, 90), (40, 78, 87),
                  "demonstrations with random turns, unrelated to the task"),
}

# What the paper reports (section 4.2); experiment 5 gives no κ.
PAPER_RESULTS = {
    1: {"kappa": 0.635, "auto_learned": False},
    2: {"kappa": 0.7894, "auto_learned": False},
    3: {"kappa": 0.2096, "auto_learned": True},
    4: {"kappa": 0.105, "auto_learned": True},
    5: {"kappa": None, "auto_learned": None, "note": "smooth path ignoring the bad data"},
}


# -- demonstrations ----------------------------------------------------------------------------
def _around_the_table() -> list:
    """Experiment 1 (and 3): moves from behind the arm round its left side to its front."""
    return [
        {"via_points": [[0.30, 1.31, 1.09], [0.27, 1.16, 0.99], [0.29, 0.98, 0.92], [0.36, 0.84, 0.88],
                        [0.41, 0.78, 0.87]], "speed": 0.15},
        {"via_points": [[0.27, 1.29, 1.01], [0.25, 1.10, 0.94], [0.25, 0.95, 0.90], [0.26, 0.86, 0.89]],
         "speed": 0.12, "tremor": 0.002},
        {"via_points": [[0.33, 1.33, 1.13], [0.28, 1.12, 1.02], [0.33, 0.93, 0.95], [0.44, 0.80, 0.90]],
         "speed": 0.18},
        {"via_points": [[0.70, 0.80, 0.95], [0.80, 0.95, 1.00], [0.78, 1.22, 0.95]], "speed": 0.15},
    ]


def _around_the_box() -> list:
    """Experiment 2: the box (x 0.27-0.39, y 0.86-0.94, z <= 0.94) is taught around."""
    return [
        # over the box, then down behind it
        {"via_points": [[0.31, 1.28, 1.08], [0.33, 1.05, 1.06], [0.36, 0.93, 1.06], [0.37, 0.82, 0.97],
                        [0.38, 0.78, 0.88]], "speed": 0.15},
        # round its left side (4 cm clear of its left edge), then along its far side
        {"via_points": [[0.28, 1.31, 1.04], [0.25, 1.06, 0.98], [0.21, 0.93, 0.94], [0.24, 0.82, 0.89],
                        [0.38, 0.77, 0.87]], "speed": 0.12, "tremor": 0.002},
        # higher over the box (ending 2 cm further right, at 0.42, 0.78 m, the arm taught from
        # its start posture folded until its wrist met its shoulder)
        {"via_points": [[0.32, 1.31, 1.12], [0.35, 1.08, 1.09], [0.37, 0.93, 1.07], [0.39, 0.83, 0.98],
                        [0.40, 0.78, 0.90]], "speed": 0.18},
        {"via_points": [[0.70, 0.80, 0.95], [0.80, 0.95, 1.00], [0.78, 1.22, 0.95]], "speed": 0.15},
    ]


def _vertical_only() -> list:
    """Experiment 4: raising and lowering the tool at five places round the pedestal arm."""
    places = [(1.30, 0.12), (1.12, 0.22), (1.06, 0.42), (1.20, 0.64), (1.47, 0.22)]
    demos = []
    for i, (x, y) in enumerate(places):
        top, bottom = 1.08, 0.78
        z0, z1 = (top, bottom) if i % 2 == 0 else (bottom, top)
        demos.append({"via_points": [[x, y, z0], [x, y, z1]], "speed": 0.12})
    return demos


def _random_turns(seed: int = EXPERIMENT_5_SEED) -> list:
    """Experiment 5: polylines that turn by 70-150 degrees at every via-point (seeded)."""
    rng = np.random.default_rng(seed)
    lower = np.array([0.26, 0.70, 0.87])
    upper = np.array([0.50, 0.93, 1.06])
    demos = []
    for _ in range(4):
        point = rng.uniform(lower, upper)
        direction = _unit(rng.normal(size=3))
        points = [point]
        for _ in range(7):
            for _attempt in range(100):
                candidate = _unit(rng.normal(size=3))
                turn = np.degrees(np.arccos(np.clip(candidate @ direction, -1, 1)))
                step = rng.uniform(0.06, 0.11)
                target = point + step * candidate
                if 70 <= turn <= 150 and np.all(target >= lower) and np.all(target <= upper):
                    break
            point, direction = target, candidate
            points.append(point)
        demos.append({"via_points": np.round(np.asarray(points), 4).tolist(), "speed": 0.10, "tremor": 0.002})
    return demos


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def experiment_demonstrations(number: int) -> list:
    """The teaching tasks of experiment ``number``: dicts with ``via_points`` (n, 3) in W, m,
    ``speed`` (m/s) and optional ``tremor`` (m)."""
    source = EXPERIMENTS[number].teaching_source
    return {1: _around_the_table, 2: _around_the_box, 4: _vertical_only, 5: _random_turns}[source]()


# -- inverse kinematics for a tool position ---------------------------------------------------
def tool_position_configurations(diagram, scene, p_W, *, R_WT=None, q_guess=None,
                                 tolerances=(0.0, 0.15, 0.3, 0.45, 0.6), min_distance: float = 0.01,
                                 attempts: int = 16, seed: int = 0):
    """Collision-free joint configurations putting the tool tip at ``p_W``, best first (a generator).

    Yields ``(q (6,), tolerance)``: configurations whose tool orientation is within
    ``tolerance`` (rad) of ``R_WT`` (default: the home pose's, tool pointing down), all those
    found at the smallest tolerance first, each distinct from the ones before (another arm
    branch; joint angles compared modulo 2 pi), each kept near ``q_guess`` (default home).
    Each candidate is first solved without collision constraints (fast); if it comes closer
    than ``min_distance`` to the scene or to the arm itself it is solved again from there
    with a minimum-distance constraint. Deterministic: extra initial guesses come from a
    seeded RNG.
    """
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant = scene.plant
    root_context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    scene_graph_context = scene.scene_graph.GetMyContextFromRoot(root_context)
    if R_WT is None:
        R_WT = scene.tool_frame.CalcPoseInWorld(plant.CreateDefaultContext()).rotation()
    q_nominal = scene.q_home if q_guess is None else np.asarray(q_guess, dtype=float)
    p_W = np.asarray(p_W, dtype=float)
    rng = np.random.default_rng(seed)
    guesses = [q_nominal, scene.q_home] + [q_nominal + rng.uniform(-np.pi, np.pi, 6) for _ in range(attempts)]

    def solve(tolerance, guess, avoid_collisions):
        ik = InverseKinematics(plant, plant_context)
        ik.AddPositionConstraint(scene.tool_frame, np.zeros(3), plant.world_frame(), p_W - 1e-5, p_W + 1e-5)
        ik.AddOrientationConstraint(plant.world_frame(), R_WT, scene.tool_frame, RotationMatrix(), tolerance)
        if avoid_collisions:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance)
        program = ik.get_mutable_prog()
        program.AddQuadraticErrorCost(np.eye(6), q_nominal, ik.q())
        program.SetInitialGuess(ik.q(), guess)
        result = Solve(program)
        return np.asarray(result.GetSolution(ik.q())) if result.is_success() else None

    def clear(q, margin):
        plant.SetPositions(plant_context, scene.robot, q)
        query = scene.scene_graph.get_query_output_port().Eval(scene_graph_context)
        return all(pair.distance >= margin for pair in query.ComputeSignedDistancePairwiseClosestPoints(margin))

    def distinct(q, others):
        return all(np.max(np.abs(np.angle(np.exp(1j * (q - other))))) > 0.3 for other in others)

    found = []
    for tolerance in tolerances:
        for guess in guesses:
            q = solve(tolerance, guess, avoid_collisions=False)
            if q is None:
                continue
            if not clear(q, min_distance):
                q = solve(tolerance, q, avoid_collisions=True)
                # the constraint holds to the solver's tolerance: accept 1 mm less
                if q is None or not clear(q, min_distance - 1e-3):
                    continue
            if distinct(q, found):
                found.append(q)
                yield q, float(tolerance)


def solve_tool_position_ik(diagram, scene, p_W, **options):
    """The first of :func:`tool_position_configurations`: ``(q (6,), tolerance)``.

    Raises:
        ValueError: no configuration within the largest tolerance (``p_W`` out of reach).
    """
    for solution in tool_position_configurations(diagram, scene, p_W, **options):
        return solution
    tolerances = options.get("tolerances", (0.6,))
    raise ValueError(f"no collision-free configuration puts the tool at {np.asarray(p_W).tolist()} m "
                     f"(orientation within {max(tolerances):.2f} rad of the home pose's)")


# -- measures -------------------------------------------------------------------------------
def resample_by_arc_length(path, spacing: float) -> np.ndarray:
    """Points (k, 3) every ``spacing`` metres of arc length along ``path`` (m, 3), ends included."""
    path = np.asarray(path, dtype=float)
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-12])
    path = path[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if s[-1] <= 0:
        return path[:1]
    samples = np.linspace(0.0, s[-1], max(int(np.floor(s[-1] / spacing)) + 1, 2))
    return np.stack([np.interp(samples, s, path[:, a]) for a in range(path.shape[1])], axis=1)


def turning_angles_per_cm(path) -> np.ndarray:
    """Smoothness measure: the path resampled every 1 cm of arc length, the angle (degrees)
    between each pair of consecutive 1 cm chords. A straight path gives 0; a sharp corner
    gives up to 180. Returns (k,) angles (empty for paths shorter than 2 cm)."""
    points = resample_by_arc_length(path, 0.01)
    chords = np.diff(points, axis=0)
    if len(chords) < 2:
        return np.zeros(0)
    a, b = chords[:-1], chords[1:]
    cosine = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-15)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def _horizontal_extent(path) -> float:
    """Largest horizontal (x, y) distance of a path's points from its first point, m."""
    path = np.asarray(path)
    return float(np.max(np.linalg.norm(path[:, :2] - path[0, :2], axis=1)))


def _distance_to_cells(grid, cells_mask, points) -> float:
    """Smallest distance (m) from points (n, 3) to the nearest occupied cell's box; 0 inside."""
    cells = np.argwhere(cells_mask)
    if len(cells) == 0:
        return float("inf")
    lower = grid.lower + cells * grid.resolution
    upper = lower + grid.resolution
    best = np.inf
    for p in np.asarray(points):
        gap = np.maximum(np.maximum(lower - p, p - upper), 0.0)
        best = min(best, float(np.min(np.linalg.norm(gap, axis=1))))
    return best


# -- figure ------------------------------------------------------------------------------------
def _view_box(grid, paths, pad: float = 0.08):
    points = np.concatenate([np.asarray(p).reshape(-1, 3) for p in paths])
    lower = np.maximum(points.min(axis=0) - pad, grid.lower)
    upper = np.minimum(points.max(axis=0) + pad, grid.upper)
    return lower, upper


def _cells_in_box(grid, mask, lower, upper, limit: int, rng):
    """Centres (n, 3) of the True cells of ``mask`` inside [lower, upper], subsampled to ``limit``."""
    lo = np.clip(np.floor((lower - grid.lower) / grid.resolution).astype(int), 0, np.asarray(grid.shape))
    hi = np.clip(np.ceil((upper - grid.lower) / grid.resolution).astype(int), 0, np.asarray(grid.shape))
    cells = np.argwhere(mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]) + lo
    if len(cells) > limit:
        cells = cells[np.sort(rng.choice(len(cells), limit, replace=False))]
    return grid.lower + (cells + 0.5) * grid.resolution, cells


def experiment_figure(path, *, title, grid, demonstrations_W, path_W, start_W, goal_W, velocity_map, obstacles,
                      late_obstacles=None, velocity_map_before=None, high_speed: float = 0.8):
    """The paper-style figure of one experiment (matplotlib, Agg), axes in cm in the grid frame.

    (a) demonstrations (blue), planned path (green), start point (red dot), goal (red star),
    obstacle surface cells (grey; an added box in brown). (b) the 3-D velocity map: the cells
    with F >= ``high_speed`` coloured by F, the fast "lines" the planner can use. (c) F on the
    horizontal slice through the goal, with the demonstrations and the path projected on it;
    or, when an obstacle was added after teaching, the fast cells before it was added.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.ndimage import binary_erosion

    rng = np.random.default_rng(0)
    lower, upper = _view_box(grid, list(demonstrations_W) + [path_W, start_W, goal_W])
    surface = obstacles & ~binary_erosion(obstacles)
    cm = 100.0
    figure = plt.figure(figsize=(17, 5.6))
    figure.suptitle(title)

    def decorate(axes, label):
        axes.set_xlim(lower[0] * cm, upper[0] * cm)
        axes.set_ylim(lower[1] * cm, upper[1] * cm)
        axes.set_zlim(lower[2] * cm, upper[2] * cm)
        axes.set_xlabel("x (cm)")
        axes.set_ylabel("y (cm)")
        axes.set_zlabel("z (cm)")
        axes.set_title(label, fontsize=10)
        axes.set_box_aspect(upper - lower)
        axes.view_init(elev=28, azim=-125)

    def draw_obstacles(axes):
        centres, _ = _cells_in_box(grid, surface, lower, upper, 4000, rng)
        if len(centres):
            # the table top (and lower) light, anything standing above it darker
            above = centres[:, 2] > TABLE_TOP_Z + grid.resolution
            axes.scatter(*(centres[~above].T * cm), s=1.5, c="0.6", alpha=0.25, depthshade=False)
            axes.scatter(*(centres[above].T * cm), s=2.5, c="0.3", alpha=0.45, depthshade=False)
        if late_obstacles is not None:
            late_surface = late_obstacles & ~binary_erosion(late_obstacles)
            centres, _ = _cells_in_box(grid, late_surface, lower, upper, 3000, rng)
            axes.scatter(*(centres.T * cm), s=3, c="#8c564b", alpha=0.5, depthshade=False)

    def draw_path(axes, with_demonstrations=True):
        if with_demonstrations:
            for i, demo in enumerate(demonstrations_W):
                axes.plot(*(np.asarray(demo).T * cm), color="tab:blue", lw=1.2,
                          label="demonstrations" if i == 0 else None)
        axes.plot(*(np.asarray(path_W).T * cm), color="tab:green", lw=2.5, label="planned path")
        axes.scatter(*(np.asarray(start_W) * cm), color="red", s=40, label="start P0", depthshade=False)
        axes.scatter(*(np.asarray(goal_W) * cm), color="red", marker="*", s=90, label="goal Pf", depthshade=False)

    axes = figure.add_subplot(1, 3, 1, projection="3d")
    draw_obstacles(axes)
    draw_path(axes)
    axes.legend(loc="upper left", fontsize=8)
    decorate(axes, "(a) learned data (blue) and generated path (green)")

    def draw_fast_cells(axes, speed, label):
        centres, cells = _cells_in_box(grid, speed >= high_speed, lower, upper, 7000, rng)
        values = speed[tuple(cells.T)] if len(cells) else np.zeros(0)
        artist = axes.scatter(*(centres.T * cm), s=2, c=values, cmap="autumn_r", vmin=high_speed, vmax=1.0,
                              alpha=0.35, depthshade=False)
        draw_obstacles(axes)
        axes.plot(*(np.asarray(path_W).T * cm), color="tab:green", lw=2.5)
        axes.scatter(*(np.asarray(start_W) * cm), color="red", s=40, depthshade=False)
        decorate(axes, label)
        return artist

    axes = figure.add_subplot(1, 3, 2, projection="3d")
    artist = draw_fast_cells(axes, velocity_map, f"(b) velocity map: cells with F >= {high_speed}")
    figure.colorbar(artist, ax=axes, shrink=0.6, label="F")

    if velocity_map_before is not None:
        axes = figure.add_subplot(1, 3, 3, projection="3d")
        draw_fast_cells(axes, velocity_map_before, "(c) the same cells before the box was added (Eq. 7)")
    else:
        axes = figure.add_subplot(1, 3, 3)
        k = int(grid.cell_of(goal_W)[0][2])
        lo = np.clip(np.floor((lower - grid.lower) / grid.resolution).astype(int), 0, None)
        hi = np.ceil((upper - grid.lower) / grid.resolution).astype(int)
        window = velocity_map[lo[0]:hi[0], lo[1]:hi[1], k]
        extent = [(grid.lower[0] + lo[0] * grid.resolution) * cm, (grid.lower[0] + hi[0] * grid.resolution) * cm,
                  (grid.lower[1] + lo[1] * grid.resolution) * cm, (grid.lower[1] + hi[1] * grid.resolution) * cm]
        image = axes.imshow(window.T, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
        for demo in demonstrations_W:
            axes.plot(*(np.asarray(demo)[:, :2].T * cm), color="tab:blue", lw=0.8)
        axes.plot(*(np.asarray(path_W)[:, :2].T * cm), color="tab:green", lw=2)
        axes.scatter(*(np.asarray(start_W)[:2] * cm), color="red", s=30, zorder=3)
        axes.scatter(*(np.asarray(goal_W)[:2] * cm), color="red", marker="*", s=70, zorder=3)
        axes.set_xlabel("x (cm)")
        axes.set_ylabel("y (cm)")
        axes.set_title(f"(c) F on the slice z = {(grid.lower[2] + (k + 0.5) * grid.resolution) * cm:.0f} cm "
                       "(paths projected)", fontsize=10)
        figure.colorbar(image, ax=axes, shrink=0.8, label="F")
    figure.tight_layout()
    path = pathlib.Path(path)
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


# -- one experiment ---------------------------------------------------------------------------
@dataclass
class Taught:
    """Demonstrations taught for one experiment (reusable by experiment 3)."""

    source: int
    results: list
    demonstrations: object  # fml_drake.systems.demonstrations.Demonstrations
    tasks: list
    start_configurations: list
    seconds: float
    X_WB: np.ndarray = field(default_factory=lambda: np.eye(4))
    end_gaps: list = field(default_factory=list)  # m, recorded end to last via-point, per demonstration


def teach_experiment(number: int) -> Taught:
    """Teach experiment ``number``'s demonstrations in its scenario as taught (no ``late_*``)."""
    from fml_drake.systems.demonstrations import Demonstrations
    from fml_drake.systems.scene import build_scene
    from fml_drake.systems.teaching import teach

    started = time.perf_counter()
    experiment = EXPERIMENTS[number]
    tasks = experiment_demonstrations(number)
    diagram, scene = build_scene(experiment.scenario, include_late=False)
    results, starts, end_gaps = [], [], []
    for i, task in enumerate(tasks):
        via = np.asarray(task["via_points"], dtype=float)
        best = None
        # The teacher starts with the arm in a posture near home; if the arm gets stuck on the
        # scene on the way (the tool ends away from the last via-point), the move is taught
        # again starting in the posture the arm needs at its end.
        for posture in ("home", "end"):
            guess = None if posture == "home" else solve_tool_position_ik(diagram, scene, via[-1], seed=i)[0]
            q_start, _ = solve_tool_position_ik(diagram, scene, via[0], q_guess=guess, seed=i)
            result = teach(experiment.scenario, via, speed=task.get("speed", 0.12), tremor=task.get("tremor", 0.0),
                           seed=i, q_start=q_start, include_late=False, time_step=TEACHING_TIME_STEP,
                           stuck_gap=BLOCKED_TEACHING_GAP)
            if best is None or result.end_gap < best[2]:
                best = (result, q_start, result.end_gap)
            if not result.stuck:
                break
        results.append(best[0])
        starts.append(best[1])
        end_gaps.append(best[2])
    demonstrations = Demonstrations(paths=[r.points_B for r in results], times=[r.times for r in results],
                                    frame="base", X_WB=results[0].X_WB)
    return Taught(source=experiment.teaching_source, results=results, demonstrations=demonstrations, tasks=tasks,
                  start_configurations=starts, seconds=time.perf_counter() - started, X_WB=results[0].X_WB,
                  end_gaps=end_gaps)


def obstacle_aoi_for(obstacles, eq7_margin: str = "paper") -> float | None:
    """The learner's ``obstacle_aoi`` (cells) for an Eq. 7 margin (see ``EQ7_MARGINS``)."""
    from fml_drake.waves import distance_from

    if eq7_margin == "core":
        return None
    if eq7_margin != "paper":
        raise ValueError(f"eq7_margin must be one of {EQ7_MARGINS}, got {eq7_margin!r}")
    if not np.any(obstacles):
        return None
    return float(SAT ** 2 * distance_from(obstacles).max())


@dataclass
class CheckedMotion:
    """The outcome of :func:`plan_checked_motion`.

    Attributes:
        motion: the collision-free PlannedMotion (None if there is none).
        attempts: one dict per plan tried (start branch, κ, IK error, collision summary).
        rejected_paths: tool paths (M, 3) whose joint path collided.
        reason: why there is no motion ("" when there is one).
        planning_times: seconds of each FML plan.
        start_configurations_tried: how many start configurations were tried.
        timings: seconds spent in inverse kinematics, planning + differential IK, checks.
    """

    motion: object
    attempts: list
    rejected_paths: list
    reason: str
    planning_times: list
    start_configurations_tried: int
    timings: dict


def plan_checked_motion(learner, grid, diagram, scene, checker, start_W, goal_W, *, seed: int = 0) -> CheckedMotion:
    """Plan ``start_W -> goal_W`` with FML and return a joint path the whole arm can follow.

    Start configurations come from inverse kinematics, first near the goal's own
    collision-free configuration, then near the home pose: differential IK continues the
    start's arm branch, so a start on the goal's branch can end collision-free. For each, the
    tool orientation is held from the start (or, if the goal needs it, turned to the goal's
    own). A joint path that collides is never returned: a collision along the way turns the
    colliding tool positions (``REGION_RADIUS`` balls, the start and the goal kept free) into
    obstacles (Eq. 7) and plans again, up to ``MAX_REPLANS`` times; a colliding goal
    configuration or a path the arm cannot follow moves on to the next start configuration.
    Auto-learning is left to the caller (the path is planned with ``auto_learn=False``).
    """
    from fml_drake import NoPathError
    from fml_drake.systems.check import check_joint_path, colliding_region
    from fml_drake.systems.planner import plan_joint_path

    timings = {"ik": 0.0, "plan_ik": 0.0, "check": 0.0}
    started = time.perf_counter()
    def start_configurations():
        yielded = []
        guesses = []
        try:
            guesses.append(solve_tool_position_ik(diagram, scene, goal_W, seed=seed)[0])
        except ValueError:
            pass
        guesses.append(scene.q_home)
        for guess in guesses:
            for q, tilt in itertools.islice(tool_position_configurations(diagram, scene, start_W, q_guess=guess,
                                                                         seed=seed), START_BRANCHES):
                if all(np.max(np.abs(np.angle(np.exp(1j * (q - other))))) > 0.3 for other in yielded):
                    yielded.append(q)
                    yield q, tilt

    start_candidates = start_configurations()
    branches_tried = 0
    plant_context = scene.plant.CreateDefaultContext()

    def tool_rotation(q):
        scene.plant.SetPositions(plant_context, scene.robot, q)
        return scene.tool_frame.CalcPoseInWorld(plant_context).rotation()

    timings["ik"] += time.perf_counter() - started

    attempts, rejected, motion, reason = [], [], None, ""
    planning_times = []
    for branch, (q_start, start_tilt) in enumerate(start_candidates):
        branches_tried += 1
        started = time.perf_counter()
        R_start = tool_rotation(q_start)
        # goal orientations to try: the start's held throughout, then the goal's own best (turned to)
        goal_orientations = []
        for R_WT, tolerances in ((R_start, (0.0,)), (None, (0.0, 0.15, 0.3, 0.45, 0.6))):
            try:
                q_goal, tilt = solve_tool_position_ik(diagram, scene, goal_W, R_WT=R_WT, q_guess=q_start,
                                                      tolerances=tolerances, seed=seed)
            except ValueError:
                continue
            R_goal = tool_rotation(q_goal)
            if (R_start.inverse() @ R_goal).ToAngleAxis().angle() <= 1e-3:
                R_goal = None
            if not any((R_goal is None and other is None) or (R_goal is not None and other is not None and
                       (other.inverse() @ R_goal).ToAngleAxis().angle() <= 1e-3) for other, _ in goal_orientations):
                goal_orientations.append((R_goal, tilt))
        timings["ik"] += time.perf_counter() - started
        for R_goal, goal_tilt in goal_orientations:
            for attempt in range(MAX_REPLANS + 1):
                started = time.perf_counter()
                try:
                    learner.plan(start_W, goal_W, auto_learn=False)  # the FML plan itself, timed alone
                except (ValueError, NoPathError) as error:
                    reason = f"no plan after {attempt} replan(s): {error}"
                    break
                planning_times.append(time.perf_counter() - started)
                started = time.perf_counter()
                try:
                    # same learner, same goal: the arrival-time field is reused, only the descent reruns
                    candidate = plan_joint_path(learner, scene.plant, scene.robot, scene.tool_frame, q_start, goal_W,
                                                max_speed=MAX_TOOL_SPEED, max_acceleration=MAX_TOOL_ACCELERATION,
                                                auto_learn=False, R_WE_goal=R_goal)
                except (ValueError, NoPathError) as error:
                    reason = f"no joint path after {attempt} replan(s): {error}"
                    break
                timings["plan_ik"] += time.perf_counter() - started
                started = time.perf_counter()
                check = check_joint_path(checker, candidate.q)
                timings["check"] += time.perf_counter() - started
                attempts.append({"start_branch": branch, "kappa": candidate.plan.kappa, "planning_time_s": planning_times[-1],
                                 "path_points": int(len(candidate.waypoints)), "ik_error_mm": candidate.ik_error * 1000,
                                 "collision_free": check.collision_free,
                                 "colliding_samples": int(len(check.colliding_indices)),
                                 "first_collision": check.first_collision})
                if candidate.ik_error > MAX_IK_ERROR:
                    reason = (f"differential IK could not follow the path from start configuration {branch} "
                              f"(error {candidate.ik_error * 1000:.1f} mm)")
                    break
                if check.collision_free:
                    motion = candidate
                    break
                rejected.append(candidate.waypoints)
                if check.goal_collides:
                    reason = f"the arm collides at the goal configuration ({check.first_collision})"
                    break
                region = colliding_region(grid, candidate.tool_W[check.colliding_indices], REGION_RADIUS,
                                          keep_free=np.stack([start_W, goal_W]), keep_free_radius=KEEP_FREE_RADIUS)
                learner.add_obstacles(region)
                reason = f"whole-arm collision not resolved after {MAX_REPLANS} replans ({check.first_collision})"
            if motion is not None:
                break
        if motion is not None:
            break
    if branches_tried == 0:
        reason = f"no collision-free configuration puts the tool at the start {start_W.tolist()} m"
    return CheckedMotion(motion=motion, attempts=attempts, rejected_paths=rejected, reason=reason,
                         planning_times=planning_times, start_configurations_tried=branches_tried, timings=timings)


def run_experiment(number: int, out_dir="experiments_output", *, html: bool = True, rrd: bool = True,
                   figure: bool = True, meshcat=None, taught: Taught | None = None,
                   eq7_margin: str = "paper") -> dict:
    """Run experiment ``number`` (1..5) and write its files to ``out_dir/experiment_<number>``.

    Args:
        number: the experiment.
        out_dir: parent output directory (created).
        html, rrd, figure: write ``playback.html`` / ``playback.rrd`` / ``figure.png``.
        meshcat: a Meshcat for the HTML recording (default: start one on localhost).
        taught: demonstrations already taught for this experiment's teaching source (e.g.
            experiment 1's for experiment 3); taught here if None.
        eq7_margin: ``"paper"`` or ``"core"``, how far Eq. 7 slows F round obstacles
            (see ``EQ7_MARGINS`` in this module).

    Returns:
        the results (also written to ``results.json``); keys starting with ``_`` are not
        written: ``_taught`` (the demonstrations, for reuse) and ``_joint_path`` (the
        executed plan's joint path (K, 6), for checking it again).
    """
    from fml_drake import FastMarchingLearner
    from fml_drake.paths import interpolate
    from fml_drake.systems.demonstrations import save_demonstrations
    from fml_drake.systems.execution import execute_joint_path
    from fml_drake.systems.scene import build_scene, make_collision_checker, obstacle_occupancy, workspace_grid

    if number not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {number}")
    experiment = EXPERIMENTS[number]
    total_started = time.perf_counter()
    timings: dict[str, float] = {}
    out = pathlib.Path(out_dir) / f"experiment_{number}"
    out.mkdir(parents=True, exist_ok=True)
    start_W, goal_W = experiment.start_W, experiment.goal_W

    # 1. teach
    reused = taught is not None and taught.source == experiment.teaching_source
    if not reused:
        taught = teach_experiment(number)
    timings["teach"] = 0.0 if reused else taught.seconds
    demos_W = taught.demonstrations.in_world()
    files = {"demonstrations": str(save_demonstrations(out / "demonstrations.csv", taught.demonstrations))}

    # 2. obstacles and learning
    started = time.perf_counter()
    grid = workspace_grid(GRID_RESOLUTION)
    taught_obstacles = obstacle_occupancy(experiment.scenario, grid, include_late=False)
    all_obstacles = obstacle_occupancy(experiment.scenario, grid, include_late=True)
    late_obstacles = all_obstacles & ~taught_obstacles
    timings["occupancy"] = time.perf_counter() - started
    started = time.perf_counter()
    obstacle_aoi = obstacle_aoi_for(all_obstacles, eq7_margin)
    learner = FastMarchingLearner(grid, sat=SAT, aoi=AOI, kappa_threshold=KAPPA_THRESHOLD, obstacles=taught_obstacles,
                                  obstacle_aoi=obstacle_aoi)
    learner.learn(demos_W, times=[r.times for r in taught.results])
    velocity_map_taught = np.array(learner.velocity_map) if late_obstacles.any() else None
    kappa_before_added = None
    if late_obstacles.any():
        # the same query on the map as taught, before the box appears (for comparison only)
        kappa_before_added = float(learner.plan(start_W, goal_W, auto_learn=False).kappa)
        learner.add_obstacles(late_obstacles)
    timings["learn"] = time.perf_counter() - started

    # 3-4. start configuration, plan, differential IK, whole-arm check, replan
    diagram, scene = build_scene(experiment.scenario, include_late=True)
    checker, _ = make_collision_checker(experiment.scenario, include_late=True)
    checked = plan_checked_motion(learner, grid, diagram, scene, checker, start_W, goal_W, seed=number)
    timings.update(checked.timings)
    motion, attempts, rejected, reason = checked.motion, checked.attempts, checked.rejected_paths, checked.reason
    planning_times, branches_tried = checked.planning_times, checked.start_configurations_tried

    paper = PAPER_RESULTS[number]
    results = {
        "experiment": number,
        "title": experiment.title,
        "paper_section": experiment.section,
        "scenario": experiment.scenario,
        "description": experiment.description,
        "start_cm": list(experiment.start_cm),
        "goal_cm": list(experiment.goal_cm),
        "start_W_m": start_W.tolist(),
        "goal_W_m": goal_W.tolist(),
        "start_configurations_tried": branches_tried,
        "parameters": {"grid_shape": list(grid.shape), "resolution_m": grid.resolution, "aoi_voxels": AOI,
                       "sat": SAT, "kappa_threshold": KAPPA_THRESHOLD, "max_tool_speed_m_s": MAX_TOOL_SPEED,
                       "eq7_margin": eq7_margin, "obstacle_aoi_voxels": learner.obstacle_aoi,
                       "eq7_reach_voxels": learner.obstacle_aoi},
        "demonstrations": {
            "taught_for_experiment": experiment.teaching_source,
            "reused_from_previous_run": reused,
            "count": len(demos_W),
            "points": [int(len(d)) for d in demos_W],
            "via_points_W_m": [np.asarray(t["via_points"]).tolist() for t in taught.tasks],
            "max_turning_angle_deg_per_cm": [float(np.max(turning_angles_per_cm(d), initial=0.0)) for d in demos_W],
            "horizontal_extent_m": [_horizontal_extent(d) for d in demos_W],
            "end_gap_m": [float(g) for g in taught.end_gaps],
            # the virtual hand got stuck (TeachingResult.stuck): the move did not reach its end
            "stuck": [bool(r.stuck) for r in taught.results],
        },
        "paper": paper,
        "attempts": attempts,
        "replans": max(len(attempts) - 1, 0),
        "collision_free": motion is not None,
        "executed": False,
        "reason": "" if motion is not None else reason,
    }
    if motion is None:
        timings["total"] = time.perf_counter() - total_started
        results["wall_time_s"] = timings
        results["files"] = files
        (out / "results.json").write_text(json.dumps(_public(results), indent=2), encoding="utf-8")
        results["_taught"] = taught
        return results

    plan = motion.plan
    path = motion.waypoints
    results["_joint_path"] = motion.q
    R_home = scene.tool_frame.CalcPoseInWorld(scene.plant.CreateDefaultContext()).rotation().matrix()

    def tilt_from_home(R):
        return float(np.arccos(np.clip((np.trace(R_home.T @ np.asarray(R)) - 1) / 2, -1.0, 1.0)))

    # the tool's angle from the home pose's (pointing down) at the start and at the goal
    results["start_tool_tilt_rad"] = tilt_from_home(motion.R_WE)
    results["goal_tool_tilt_rad"] = tilt_from_home(motion.R_WE_goal)
    angles = turning_angles_per_cm(path)
    results.update({
        "kappa": float(plan.kappa),
        "kappa_side_matches_paper": None if paper["kappa"] is None else
        bool((plan.kappa < KAPPA_THRESHOLD) == (paper["kappa"] < KAPPA_THRESHOLD)),
        # the first plan of the query (later attempts reuse its arrival-time field when the map is unchanged)
        "planning_time_s": planning_times[0],
        "planning_time_total_s": float(sum(planning_times)),
        "path_length_m": float(plan.length),
        "straight_line_m": float(np.linalg.norm(goal_W - start_W)),
        "planned_goal_error_m": float(np.linalg.norm(path[-1] - goal_W)),
        "path_max_turning_angle_deg_per_cm": float(np.max(angles, initial=0.0)),
        "path_p95_turning_angle_deg_per_cm": float(np.percentile(angles, 95)) if len(angles) else 0.0,
        "path_horizontal_extent_m": _horizontal_extent(path),
        # before any auto-learning: how much of the path runs inside the demonstrations' tubes
        "path_fraction_in_tube": float(np.mean(np.asarray(learner.tube)[tuple(grid.cell_of(path).T)])),
        "path_fraction_F_above_threshold": float(np.mean(
            interpolate(np.asarray(learner.velocity_map), grid.to_index(path)) >= KAPPA_THRESHOLD)),
        "ik_error_mm": motion.ik_error * 1000,
    })
    if late_obstacles.any():
        inside_each = [int(np.count_nonzero(late_obstacles[tuple(grid.cell_of(d).T)])) for d in demos_W]
        results["added_obstacle"] = {
            "cells": int(late_obstacles.sum()),
            "demonstration_points_inside": int(sum(inside_each)),
            # recorded points of each demonstration inside the added obstacle's cells
            "demonstration_points_inside_each": inside_each,
            "start_goal_inside": [bool(late_obstacles[tuple(grid.cell_of(p)[0])]) for p in (start_W, goal_W)],
            "path_min_distance_m": _distance_to_cells(grid, late_obstacles, path),
            "kappa_same_query_before_it": kappa_before_added,
        }

    # 5. auto-learning of the checked path, and the same query again
    auto_learned = bool(plan.kappa < learner.kappa_threshold)
    results["auto_learned"] = auto_learned
    if auto_learned:
        learner.add_path(path, auto_learned=True)
        started = time.perf_counter()
        again = learner.plan(start_W, goal_W, auto_learn=False)
        results["replanned_same_query"] = {"kappa": float(again.kappa), "planning_time_s": time.perf_counter() - started,
                                           "path_length_m": float(again.length)}

    # 6. execute (recorded in meshcat)
    started = time.perf_counter()
    if html and meshcat is None:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
    if html:
        meshcat.Delete()
    lines = {f"demonstration_{i}": (d, (0.12, 0.35, 0.85, 1.0)) for i, d in enumerate(demos_W)}
    lines["planned_path"] = (path, (0.1, 0.75, 0.2, 1.0))
    execution = execute_joint_path(experiment.scenario, motion.times, motion.q, goal=goal_W, include_late=True,
                                   checker=checker, meshcat=meshcat if html else None, recording_path_lines=lines)
    timings["execute"] = time.perf_counter() - started
    results["executed"] = True
    results.update({
        "goal_error_m": execution.goal_error,
        "goal_error_cells": execution.goal_error / grid.resolution,
        "min_clearance_m": execution.min_clearance,
        "tracking_error_max_m": execution.tracking_error_max,
        "tracking_error_mean_m": execution.tracking_error_mean,
        "motion_duration_s": execution.duration,
    })

    # 7. files
    if html:
        from fml_drake.systems.playback import save_meshcat_html

        started = time.perf_counter()
        files["html"] = str(save_meshcat_html(meshcat, out / "playback.html"))
        timings["playback_html"] = time.perf_counter() - started
    if rrd:
        from fml_drake.systems.playback import arm_chain, write_rerun_recording

        started = time.perf_counter()
        arm_times, arm_points = arm_chain(scene, execution.times, execution.q)
        files["rrd"] = str(write_rerun_recording(
            out / "playback.rrd", grid=grid, velocity_map=learner.velocity_map, demonstrations_W=demos_W,
            planned_path_W=path, executed_times=execution.times, executed_tool_W=execution.tool_W,
            joint_times=execution.times, q=execution.q, q_desired=execution.q_desired, goal_W=goal_W,
            obstacles=learner.obstacles, rejected_paths_W=rejected, arm_times=arm_times, arm_points_W=arm_points,
            application_id=f"fml_drake_experiment_{number}",
        ))
        timings["playback_rrd"] = time.perf_counter() - started
    if figure:
        started = time.perf_counter()
        files["figure"] = str(experiment_figure(
            out / "figure.png", title=f"Experiment {number}: {experiment.title} "
                                      f"(κ = {plan.kappa:.3f}, auto-learned: {'yes' if auto_learned else 'no'})",
            grid=grid, demonstrations_W=demos_W, path_W=path, start_W=start_W, goal_W=goal_W,
            velocity_map=np.asarray(learner.velocity_map), obstacles=np.asarray(learner.obstacles),
            late_obstacles=late_obstacles if late_obstacles.any() else None,
            velocity_map_before=velocity_map_taught,
        ))
        timings["figure"] = time.perf_counter() - started
    timings["total"] = time.perf_counter() - total_started
    results["wall_time_s"] = timings
    files["results"] = str(out / "results.json")
    results["files"] = files
    (out / "results.json").write_text(json.dumps(_public(results), indent=2), encoding="utf-8")
    results["_taught"] = taught
    return results


def _public(results: dict) -> dict:
    return {k: v for k, v in results.items() if not k.startswith("_")}


def run_all(out_dir="experiments_output", *, numbers=(1, 2, 3, 4, 5), html: bool = True, rrd: bool = True,
            figure: bool = True, meshcat=None, progress=None, eq7_margin: str = "paper") -> list:
    """Run several experiments in order, teaching each demonstration set once.

    Experiment 3 reuses experiment 1's demonstrations (taught in the same scene: the
    table and the arm; the late box is absent while teaching). ``progress``, if given, is
    called with each experiment's results as soon as it finishes. Returns the results.
    """
    if html and meshcat is None:
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
    taught: dict[int, Taught] = {}
    everything = []
    for number in numbers:
        source = EXPERIMENTS[number].teaching_source
        results = run_experiment(number, out_dir, html=html, rrd=rrd, figure=figure, meshcat=meshcat,
                                 taught=taught.get(source), eq7_margin=eq7_margin)
        taught[source] = results.get("_taught")
        everything.append(results)
        if progress is not None:
            progress(results)
    summary = [_public(r) for r in everything]
    out = pathlib.Path(out_dir)
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    (out / "summary.txt").write_text(format_table(everything) + "\n", encoding="utf-8")
    return everything


def format_table(results: list) -> str:
    """One table of the experiments next to the paper's κ values."""
    header = (f"{'exp':>3}  {'scenario':<16} {'kappa':>7} {'paper':>7} {'side':>5} {'auto-learned':>13} "
              f"{'again':>6} {'goal err':>9} {'free':>5} {'clearance':>10} {'track max':>10} "
              f"{'length':>7} {'plan':>6} {'total':>6}")
    units = (f"{'':>3}  {'':<16} {'':>7} {'':>7} {'':>5} {'ours/paper':>13} {'kappa':>6} {'mm':>9} {'':>5} "
             f"{'mm':>10} {'mm':>10} {'m':>7} {'s':>6} {'s':>6}")
    lines = [header, units]
    for r in results:
        paper = r["paper"]
        if not r.get("executed"):
            lines.append(f"{r['experiment']:>3}  {r['scenario']:<16} not executed: {r['reason']}")
            continue
        paper_kappa = "-" if paper["kappa"] is None else f"{paper['kappa']:.4g}"
        side = "-" if r.get("kappa_side_matches_paper") is None else ("same" if r["kappa_side_matches_paper"] else "DIFF")
        paper_auto = "-" if paper["auto_learned"] is None else ("yes" if paper["auto_learned"] else "no")
        auto = f"{'yes' if r['auto_learned'] else 'no'}/{paper_auto}"
        again = f"{r['replanned_same_query']['kappa']:.3f}" if "replanned_same_query" in r else "-"
        lines.append(
            f"{r['experiment']:>3}  {r['scenario']:<16} {r['kappa']:>7.3f} {paper_kappa:>7} {side:>5} {auto:>13} "
            f"{again:>6} {r['goal_error_m'] * 1000:>9.3f} {'yes' if r['collision_free'] else 'no':>5} "
            f"{r['min_clearance_m'] * 1000:>10.1f} {r['tracking_error_max_m'] * 1000:>10.3f} "
            f"{r['path_length_m']:>7.3f} {r['planning_time_s']:>6.2f} {r['wall_time_s']['total']:>6.1f}"
        )
    for r in results:
        if r.get("executed") and r["experiment"] == 5:
            lines.append(
                f"exp 5 smoothness (max turning angle between consecutive 1 cm chords): path "
                f"{r['path_max_turning_angle_deg_per_cm']:.1f} deg/cm, demonstrations "
                f"{min(r['demonstrations']['max_turning_angle_deg_per_cm']):.1f}-"
                f"{max(r['demonstrations']['max_turning_angle_deg_per_cm']):.1f} deg/cm "
                f"(paper: {r['paper']['note']})")
    lines.append(f"kappa threshold {KAPPA_THRESHOLD}; 'side': our kappa on the same side of it as the paper's; "
                 "'again': kappa of the same query planned after auto-learning")
    return "\n".join(lines)


# -- command line -------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("which", help="experiment number 1..5, or 'all'")
    parser.add_argument("--out", default="experiments_output",
                        help="output directory; each experiment writes experiment_<N>/ (default: experiments_output)")
    parser.add_argument("--no-html", action="store_true", help="skip the meshcat HTML recording")
    parser.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    parser.add_argument("--no-figure", action="store_true", help="skip the matplotlib figure")
    parser.add_argument("--eq7-margin", choices=EQ7_MARGINS, default="paper",
                        help="how far Eq. 7 slows F round obstacles: 'paper' (within sat^2 of the largest obstacle "
                             "distance, the paper's FM2 saturation) or 'core' (the learner's default, sat*aoi cells)")


def run(args) -> int:
    which = str(args.which).strip().lower()
    if which == "all":
        numbers = tuple(sorted(EXPERIMENTS))
    elif which.isdigit() and int(which) in EXPERIMENTS:
        numbers = (int(which),)
    else:
        print(f"fml-drake experiment: expected 1..5 or 'all', got {args.which!r}")
        return 2
    started = time.perf_counter()

    def report(r):
        state = (f"kappa {r['kappa']:.3f}, auto-learned {r['auto_learned']}" if r.get("executed")
                 else f"not executed: {r['reason']}")
        print(f"experiment {r['experiment']} ({r['title']}): {state}, {r['wall_time_s']['total']:.1f} s", flush=True)

    results = run_all(args.out, numbers=numbers, html=not args.no_html, rrd=not args.no_rrd,
                      figure=not args.no_figure, progress=report, eq7_margin=args.eq7_margin)
    print(format_table(results))
    print(f"wall time {time.perf_counter() - started:.1f} s; files in {pathlib.Path(args.out).resolve()}")
    return 0 if all(r.get("executed") for r in results) else 1
