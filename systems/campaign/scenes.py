"""Seeded random scenes around the taught motions, each one a scenario file.

Scene ``index`` of campaign seed ``seed`` is a function of ``(seed, index)`` and the base
scenario alone (its numbers come from ``numpy.random.default_rng([seed, index])``), so one
scene can be made again without the others. From the base scenario (default: the shipped
``default``) a scene keeps the table, the obstacles known while teaching and the taught
moves, and adds:

- 1 to 3 obstacles, boxes (edges 4-14 cm) and upright cylinders (radius 2-6 cm, length
  6-24 cm) of random size, each centred near a point of a taught move (between 20 % and 85 %
  of its via-point polyline, within :data:`PLACEMENT_SPREAD` of it), above the table, clear
  of the tool's start and the goal and of each other. They are ``late_*`` models: absent
  while teaching, so the demonstrations are the base scenario's.
- A random goal: the mean of the moves' last via-points plus a uniform offset within
  :data:`GOAL_SPREAD`, inside the workspace, at least :data:`GOAL_CLEARANCE` from every
  obstacle, reachable from home by the project's inverse kinematics (``check_reach``, the
  tool held as at home) with a configuration the whole-arm checker finds collision-free in
  the full scene.
- In every odd-numbered scene one of the obstacles appears mid-motion (at
  :data:`APPEARS_AT` s after the motion starts); the others are there before the first plan.
- The obstacles are announced (``perception.late_obstacles: announced``): every method is told
  of each at its time, so the planners are compared on the same knowledge. In FML's map they
  are grown by :data:`ANNOUNCED_DILATION` (``perception.announced_dilation``), about the
  radius of the UR3's wrist round the tool point, so the planned tool path keeps the wrist
  clear; the other methods have obstacle models of their own and are told them as they are.

A scene is written as ``scene_<index>.scenario.yaml`` (``dump_scenario``) with one SDF file per
obstacle beside it in ``obstacles/``, named by absolute ``file://`` URLs, so
``fml-drake loop --scenario FILE`` replays it. Positions in W, metres; times in seconds.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import threading
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective

from fml_drake.systems.scenario.schema import LATE_PREFIX, LateObstacle, Scenario, dump_scenario, load_scenario
from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.station.kinematics import GoalOutOfReach, check_reach

__all__ = ["APPEARS_AT", "GOAL_CLEARANCE", "GOAL_SPREAD", "PLACEMENT_SPREAD", "SceneObstacle", "SceneSpec", "base_workcell",
           "generate_scenes", "goal_configuration", "make_scene", "scene_file_name", "write_obstacles", "write_scene"]

PLACEMENT_SPREAD = np.array([0.06, 0.06, 0.05])  # m, half-range of an obstacle's centre about its move's point
GOAL_SPREAD = np.array([0.16, 0.16, 0.10])  # m, half-range of the goal about the moves' mean end
GOAL_CLEARANCE = 0.05  # m, the goal's least distance from any obstacle's bounding box
START_CLEARANCE = 0.08  # m, the tool's start's least distance from any obstacle's bounding box
OBSTACLE_GAP = 0.01  # m, between obstacles' bounding boxes
TABLE_CLEARANCE = 0.005  # m, an obstacle's bottom above the table top
APPEARS_AT = (0.6, 2.0)  # s, range of a mid-motion obstacle's appearance time
ANNOUNCED_DILATION = 0.04  # m, the obstacles' growth in FML's map (docs/campaign.md: seed 0's first 20 scenes, 18 reached, 16 at 0)
MAX_ATTEMPTS = 40


@dataclass(frozen=True)
class SceneObstacle:
    """One obstacle of a scene: a solid welded in W.

    Attributes:
        name: its model instance name (``late_obstacle_<k>``).
        shape: ``"box"`` or ``"cylinder"`` (upright, its axis along z).
        size: box: full edges (x, y, z); cylinder: (radius, radius, length), m.
        centre: (3,) its centre in W, m.
        appears_at: s after the motion starts (0: before the first plan).
    """

    name: str
    shape: str
    size: tuple
    centre: tuple
    appears_at: float = 0.0

    @property
    def half_extent(self) -> np.ndarray:
        """(3,) half edges of its axis-aligned bounding box, m."""
        if self.shape == "box":
            return np.asarray(self.size, dtype=float) / 2
        radius, _, length = self.size
        return np.array([radius, radius, length / 2])

    def distance_to(self, point) -> float:
        """Distance (m) from ``point`` (3,) to its axis-aligned bounding box (0 inside)."""
        gap = np.abs(np.asarray(point, dtype=float) - np.asarray(self.centre)) - self.half_extent
        return float(np.linalg.norm(np.maximum(gap, 0.0)))

    def drake_shape(self):
        """The solid as a Drake shape, in a frame at its centre (the geometry of :meth:`sdf`)."""
        if self.shape == "box":
            return Box(*self.size)
        return Cylinder(self.size[0], self.size[2])

    def sdf(self) -> str:
        """The obstacle as an SDFormat model: one link, its frame at the solid's centre."""
        if self.shape == "box":
            geometry = "<box><size>{:.6f} {:.6f} {:.6f}</size></box>".format(*self.size)
        else:
            geometry = "<cylinder><radius>{:.6f}</radius><length>{:.6f}</length></cylinder>".format(
                self.size[0], self.size[2])
        return ('<?xml version="1.0"?>\n'
                f'<!-- {self.name}: a campaign scene\'s {self.shape}, frame at its centre -->\n'
                '<sdf version="1.7">\n'
                f'  <model name="{self.name}">\n'
                '    <link name="body">\n'
                '      <inertial><mass>0.5</mass><inertia><ixx>0.001</ixx><iyy>0.001</iyy><izz>0.001</izz>'
                '<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>\n'
                f'      <visual name="visual"><geometry>{geometry}</geometry>'
                '<material><diffuse>0.85 0.35 0.2 1</diffuse></material></visual>\n'
                f'      <collision name="collision"><geometry>{geometry}</geometry></collision>\n'
                '    </link>\n'
                '  </model>\n'
                '</sdf>\n')


@dataclass(frozen=True)
class SceneSpec:
    """A generated scene: what :func:`write_scene` turns into a scenario file.

    Attributes:
        seed, index: the campaign seed and the scene's number.
        base: the base scenario's name or file.
        goal: (3,) tool goal in W, m.
        obstacles: its :class:`SceneObstacle` s.
        goal_distance_from_ends: m, from the goal to the nearest of the taught moves' last via-points.
        attempts: draws it took to find a valid scene (diagnostics).
    """

    seed: int
    index: int
    base: str
    goal: tuple
    obstacles: tuple
    goal_distance_from_ends: float
    attempts: int = 1

    @property
    def name(self) -> str:
        return scene_file_name(self.index).split(".")[0]

    @property
    def has_mid_motion_obstacle(self) -> bool:
        return any(o.appears_at > 0 for o in self.obstacles)

    def scenario(self, obstacle_files: dict) -> Scenario:
        """The scene as a Scenario; ``obstacle_files`` maps obstacle names to their SDF files."""
        scenario = _base_scenario(self.base)
        directives = [d for d in scenario.directives if not _is_late(d)]
        for obstacle in self.obstacles:
            url = pathlib.Path(obstacle_files[obstacle.name]).resolve().as_uri()
            directives.append(ModelDirective(add_model=AddModel(name=obstacle.name, file=url)))
            directives.append(ModelDirective(add_weld=AddWeld(parent="world", child=f"{obstacle.name}::body",
                                                              X_PC=Transform(translation=list(obstacle.centre)))))
        task = dataclasses.replace(scenario.task, goal=np.asarray(self.goal, dtype=float), goal_changes=[],
                                   late_obstacles=[LateObstacle(model=o.name, appears_at=o.appears_at)
                                                   for o in self.obstacles])
        # every method is told of each obstacle at its time (announced): the campaign compares the
        # planners on the same knowledge; perceiving would hand trajectory optimisation voxels it
        # has no geometry for (docs/campaign.md)
        perception = dataclasses.replace(scenario.perception, late_obstacles="announced",
                                         announced_dilation=ANNOUNCED_DILATION)
        return dataclasses.replace(scenario, directives=directives, task=task, name=self.name, perception=perception)


def scene_file_name(index: int) -> str:
    return f"scene_{int(index):04d}.scenario.yaml"


def _is_late(directive) -> bool:
    if directive.add_model is not None:
        return directive.add_model.name.startswith(LATE_PREFIX)
    if directive.add_weld is not None:
        return directive.add_weld.child.startswith(LATE_PREFIX)
    return False


def _base_scenario(base) -> Scenario:
    """A fresh copy of the base scenario (callers change it)."""
    return load_scenario(base)


@functools.lru_cache(maxsize=4)
def base_workcell(base: str):
    """The base scenario's workcell (its late models removed): the arm, home, the checker of
    the scene as taught. Built once per process."""
    return make_workcell(_taught_scenario(base))


def _taught_scenario(base) -> Scenario:
    """The base scenario without its late models: the scene as taught."""
    scenario = _base_scenario(base)
    scenario.directives = [d for d in scenario.directives if not _is_late(d)]
    scenario.task.late_obstacles = []
    scenario.task.moving_obstacles = []
    return scenario


def _move_polylines(workcell) -> list:
    """Each taught move as the hand pulls it: from the tool at home through its via-points."""
    home = workcell.scene.X_WE(workcell.scene.q_home).translation()
    task = workcell.scenario.task
    start = home if task.teach_from == "home" else None
    return [np.vstack(([start] if start is not None else []) + [np.asarray(d.via_points)]) for d in task.demonstrations]


def _point_along(polyline: np.ndarray, fraction: float) -> np.ndarray:
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(polyline, axis=0), axis=1))])
    s = fraction * arc[-1]
    return np.array([np.interp(s, arc, polyline[:, a]) for a in range(3)])


def _draw_obstacle(rng, name: str, polylines: list, table_top: float) -> SceneObstacle:
    shape = "box" if rng.random() < 0.5 else "cylinder"
    if shape == "box":
        size = tuple(float(v) for v in np.round(rng.uniform(0.04, 0.14, 3), 4))
    else:
        radius, length = (float(np.round(v, 4)) for v in (rng.uniform(0.02, 0.06), rng.uniform(0.06, 0.24)))
        size = (radius, radius, length)
    move = polylines[int(rng.integers(len(polylines)))]
    centre = _point_along(move, float(rng.uniform(0.2, 0.85))) + rng.uniform(-1, 1, 3) * PLACEMENT_SPREAD
    half = SceneObstacle(name, shape, size, tuple(centre)).half_extent
    centre[2] = max(centre[2], table_top + half[2] + TABLE_CLEARANCE)
    return SceneObstacle(name=name, shape=shape, size=size, centre=tuple(float(v) for v in np.round(centre, 4)))


def _apart(a: SceneObstacle, b: SceneObstacle) -> bool:
    gap = np.abs(np.asarray(a.centre) - np.asarray(b.centre)) - a.half_extent - b.half_extent
    return bool(np.any(gap > OBSTACLE_GAP))


def make_scene(seed: int, index: int, base: str = "default") -> SceneSpec:
    """Scene ``index`` of ``seed`` (see the module docstring): a function of (seed, index, base) alone.

    Raises:
        ValueError: a negative seed or index, or no valid scene within :data:`MAX_ATTEMPTS` draws.
    """
    seed, index = int(seed), int(index)
    if seed < 0 or index < 0:
        raise ValueError(f"the seed and the scene index must be >= 0, got seed {seed}, index {index}")
    rng = np.random.default_rng([seed, index])
    workcell = base_workcell(str(base))
    polylines = _move_polylines(workcell)
    ends = np.array([p[-1] for p in polylines])
    start = workcell.scene.X_WE(workcell.scene.q_home).translation()
    grid = workcell.grid
    table_top = _table_top(workcell)
    for attempt in range(1, MAX_ATTEMPTS + 1):
        count = int(rng.integers(1, 4))
        obstacles = []
        while len(obstacles) < count:
            candidate = _draw_obstacle(rng, f"{LATE_PREFIX}obstacle_{len(obstacles)}", polylines, table_top)
            if candidate.distance_to(start) >= START_CLEARANCE and all(_apart(candidate, o) for o in obstacles):
                obstacles.append(candidate)
        goal = np.round(ends.mean(axis=0) + rng.uniform(-1, 1, 3) * GOAL_SPREAD, 4)
        goal[2] = max(goal[2], table_top + GOAL_CLEARANCE)
        mid_motion = index % 2 == 1
        late = int(rng.integers(count))
        appears = float(np.round(rng.uniform(*APPEARS_AT), 3))
        if not grid.contains(goal)[0] or min(o.distance_to(goal) for o in obstacles) < GOAL_CLEARANCE:
            continue
        if mid_motion:
            obstacles[late] = dataclasses.replace(obstacles[late], appears_at=appears)
        spec = SceneSpec(seed=seed, index=index, base=str(base), goal=tuple(float(v) for v in goal),
                         obstacles=tuple(obstacles), attempts=attempt,
                         goal_distance_from_ends=float(np.min(np.linalg.norm(ends - goal, axis=1))))
        if _valid(workcell, spec):
            return spec
    raise ValueError(f"no valid scene {index} for seed {seed} in {MAX_ATTEMPTS} draws (base scenario {base!r})")


def _table_top(workcell) -> float:
    """The top of the occupied cells under the moves' mean end (the table top), m."""
    taught, grid = workcell.taught_occupancy, workcell.grid
    ends = np.array([p[-1] for p in _move_polylines(workcell)])
    i, j, _ = grid.cell_of(ends.mean(axis=0))[0]
    column = np.flatnonzero(taught[i, j, :])
    return float(grid.lower[2] + (column.max() + 1) * grid.resolution) if len(column) else float(grid.lower[2])


def goal_configuration(workcell, goal) -> np.ndarray:
    """The goal configuration the project's inverse kinematics gives from home (tool held as at
    home, or the smallest tilt that reaches): ``check_reach``'s."""
    return check_reach(workcell.controller, workcell.scene.q_home, np.asarray(goal, dtype=float)).q_goal


def _valid(workcell, spec: SceneSpec) -> bool:
    """Home and the goal's configuration collision-free in the full scene, the goal in reach."""
    try:
        q_goal = goal_configuration(workcell, spec.goal)
    except GoalOutOfReach:
        return False
    with _VALIDITY_LOCK:
        checker = _scene_checker(spec)
        try:
            return all(bool(checker.CheckConfigCollisionFree(q)) for q in (workcell.scene.q_home, q_goal))
        finally:
            checker.RemoveAllAddedCollisionShapes(_SCENE_GROUP)


_SCENE_GROUP = "campaign_scene"
_VALIDITY_LOCK = threading.Lock()


def _scene_checker(spec: SceneSpec):
    """The whole-arm checker of the full scene (every obstacle present): the base scene's checker,
    parsed once per process, with each obstacle added as its solid (the shape and pose its SDF
    file gives the scene's stations); the caller removes them (group :data:`_SCENE_GROUP`)."""
    checker = _base_checker(spec.base)
    world = checker.plant().world_frame()
    for obstacle in spec.obstacles:
        checker.AddCollisionShapeToFrame(_SCENE_GROUP, world, obstacle.drake_shape(),
                                         RigidTransform(list(obstacle.centre)))
    return checker


@functools.lru_cache(maxsize=4)
def _base_checker(base: str):
    scenario = _taught_scenario(base)
    checker, _ = make_collision_checker(scene_directives(scenario), robot=scenario.robot)
    return checker


def write_obstacles(spec: SceneSpec, folder: pathlib.Path) -> dict:
    """Each obstacle's SDF file in ``folder`` (made if need be); obstacle name -> path."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    for obstacle in spec.obstacles:
        path = folder / f"{spec.name}_{obstacle.name}.sdf"
        path.write_text(obstacle.sdf(), encoding="utf-8")
        files[obstacle.name] = path
    return files


def write_scene(spec: SceneSpec, out_dir) -> pathlib.Path:
    """Write the scene's scenario file (and its obstacles' SDF files under ``obstacles/``) in ``out_dir``."""
    out_dir = pathlib.Path(out_dir)
    files = write_obstacles(spec, out_dir / "obstacles")
    path = out_dir / scene_file_name(spec.index)
    header = (f"# Campaign scene {spec.index} of seed {spec.seed} (base scenario {spec.base!r}): "
              f"{len(spec.obstacles)} obstacle(s), goal {list(spec.goal)} m.\n"
              f"# Replay: fml-drake loop --scenario {path.resolve()}\n")
    path.write_text(header + dump_scenario(spec.scenario(files)), encoding="utf-8")
    return path


def generate_scenes(count: int, seed: int, out_dir, *, base: str = "default", first: int = 0) -> list:
    """Scenes ``first .. first + count - 1`` of ``seed``, written to ``out_dir``; their SceneSpecs."""
    if int(count) < 0:
        raise ValueError(f"the number of scenes must be >= 0, got {count}")
    specs = [make_scene(seed, index, base) for index in range(int(first), int(first) + int(count))]
    for spec in specs:
        write_scene(spec, out_dir)
    return specs
