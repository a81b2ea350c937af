"""The promises every planner of the core keeps, and random scenes to check them on.

Used by the property-based tests (``tests/test_planning_properties.py``, with
hypothesis) and by the fuzz script (``benchmarks/fuzz_core.py``, with a seeded RNG), so
both check the same things. A *planner* is a dict of learner options
(:data:`PLANNERS`); a *scene* is a grid, obstacles, demonstrations and queries. The
checks are written from the definitions, independently of the code under test:

- **completeness**: a path exists iff the start's and the goal's cells are joined by
  free cells sharing a face (the connectivity both marches use: the isotropic update
  reads face neighbours; an anisotropic stencil piece is used only if every cell
  touching it is free, so it can only join cells that are face-connected, and its
  vertex pieces along the axes join every face neighbour);
- **obstacle-free segments**: no segment of a path meets the interior of an obstacle
  cell (Liang-Barsky clipping against the open cell, up to rounding of 1e-12 cells);
- **exact ends**: the path starts on the start and ends on the goal, bit for bit;
- **history independence**: the same query on the same experience gives the same
  path bit for bit whatever was planned before, and after save -> load;
- **incremental = full**: after auto-learning, the velocity map equals the map of a
  learner that learned the whole experience at once.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from fml_drake import FastMarchingLearner, Grid, NoPathError

PLANNERS = {
    "isotropic": {},
    "isotropic corridor": {"exact_budget": 0, "coarsening": 2, "region_budget": 0},
    "isotropic experience": {"exact_budget": 0, "coarsening": 2},
    "direction-aware r1": {"anisotropy": 6.0, "stencil_radius": 1},
    "direction-aware r2": {"anisotropy": 6.0, "stencil_radius": 2},
    "direction-aware r3": {"anisotropy": 6.0, "stencil_radius": 3},
    "direction-aware selling": {"anisotropy": 6.0, "aoi": 2.0},
    "direction-aware selling corridor": {"anisotropy": 6.0, "aoi": 2.0, "exact_budget": 0, "coarsening": 2,
                                         "region_budget": 0},
    "direction-aware selling experience": {"anisotropy": 6.0, "aoi": 2.0, "exact_budget": 0, "coarsening": 2},
}
"""Planner name -> learner options. Every path of the learner's bounded planner
(:mod:`fml_drake.planning`) is covered: the exact branch (the default budget covers these
small grids), the corridor branch (``exact_budget`` 0, coarse blocks of 2 cells, the
experience branch off) and its full-grid fallback, the experience branch (the same with
``region_budget`` at its default: on these small scenes it serves most queries); the direction-aware schemes: semi-Lagrangian (2-D; 3-D with
``aoi < 2``; stencil radii 2 and 3 in 2-D only) and Selling (3-D with ``aoi >= 2``)."""


def planners_for(ndim: int) -> list[str]:
    def serves(options):
        if ndim == 3:
            return options.get("stencil_radius", 1) == 1
        return "aoi" not in options  # the Selling planners are 3-D ones
    return [name for name, options in PLANNERS.items() if serves(options)]


@dataclass
class Scene:
    grid: Grid
    obstacles: np.ndarray
    demonstrations: list
    queries: list  # [(start, goal)], world points in free cells
    options: dict = field(default_factory=dict)  # sat, aoi, ...

    def learner(self, planner: str, **extra) -> FastMarchingLearner:
        options = {**self.options, **PLANNERS[planner], **extra}
        learner = FastMarchingLearner(self.grid, obstacles=self.obstacles, **options)
        learner.learn(self.demonstrations)
        return learner


# -- scenes ------------------------------------------------------------------------------
def _sub_cell(rng) -> float:
    """A position inside a cell, in cell units from its lower face: often a face, the centre
    or a quarter, so that segments through edges and corners are common."""
    choice = rng.integers(0, 4)
    if choice == 0:
        return float(rng.choice([0.0, 0.25, 0.5, 0.75]))
    return float(rng.uniform(0.0, 1.0))


def free_point(rng, grid: Grid, obstacles: np.ndarray) -> np.ndarray:
    """A world point whose cell (as the grid computes it) is free."""
    free = np.argwhere(~obstacles)
    for _ in range(20):
        cell = free[rng.integers(0, len(free))]
        point = grid.lower + (cell + np.array([_sub_cell(rng) for _ in cell])) * grid.resolution
        point = np.minimum(point, grid.upper)
        if not obstacles[tuple(grid.cell_of(point)[0])]:
            return point
    return grid.lower + (free[0] + 0.5) * grid.resolution


def random_scene(rng, ndim: int, n_queries: int = 3) -> Scene:
    """A small maze: random obstacle cells (sometimes walls with doors), one or two random
    demonstrations, queries between free points, random sat and aoi."""
    shape = tuple(int(n) for n in rng.integers(4, 13 if ndim == 2 else 7, size=ndim))
    resolution = float(rng.choice([1.0, 0.5, 0.1, 0.03]))
    lower = np.round(rng.uniform(-2.0, 2.0, ndim), 2)
    grid = Grid(lower, lower + np.asarray(shape) * resolution, resolution)
    density = float(rng.uniform(0.1, 0.45))
    obstacles = rng.random(grid.shape) < density
    if rng.random() < 0.3:
        axis = int(rng.integers(0, ndim))
        index = [slice(None)] * ndim
        index[axis] = int(rng.integers(1, grid.shape[axis] - 1))
        obstacles[tuple(index)] = True  # a wall across the grid ...
        door = tuple(int(rng.integers(0, n)) for n in grid.shape)
        door = tuple(index[axis] if a == axis else door[a] for a in range(ndim))
        if rng.random() < 0.7:
            obstacles[door] = False  # ... usually with a door
    if obstacles.all():
        obstacles[(0,) * ndim] = False
    demonstrations = []
    for _ in range(int(rng.integers(1, 3))):
        points = [free_point(rng, grid, obstacles) for _ in range(int(rng.integers(2, 5)))]
        if np.allclose(points[0], points[-1]):
            points.append(np.minimum(points[0] + 0.5 * resolution, grid.upper))
        demonstrations.append(np.array(points))
    queries = [(free_point(rng, grid, obstacles), free_point(rng, grid, obstacles)) for _ in range(n_queries)]
    options = {
        "sat": float(rng.choice([0.1, 0.25, 0.5])),
        "aoi": float(rng.choice([0.0, 1.0, 2.0])),
        "auto_learning": False,
    }
    return Scene(grid, obstacles, demonstrations, queries, options)


# -- the oracles -----------------------------------------------------------------------------
def face_connected(obstacles: np.ndarray, a, b) -> bool:
    labels, _ = ndimage.label(~obstacles)  # default structure: face neighbours only
    return bool(labels[tuple(a)] > 0 and labels[tuple(a)] == labels[tuple(b)])


_ROUNDING = 1e-12  # cells: world -> cell coordinates round by ~1e-15 cells


def _meets_open_cell(a: np.ndarray, b: np.ndarray, cell: np.ndarray) -> bool:
    """Whether the segment a-b (cell coordinates, cell i spans [i, i+1)) meets the open cell."""
    low, high = 0.0, 1.0
    for axis in range(len(a)):
        lo = cell[axis] + _ROUNDING
        hi = cell[axis] + 1.0 - _ROUNDING
        delta = b[axis] - a[axis]
        if delta == 0.0:
            if not lo < a[axis] < hi:
                return False
            continue
        t0, t1 = (lo - a[axis]) / delta, (hi - a[axis]) / delta
        if t0 > t1:
            t0, t1 = t1, t0
        low, high = max(low, t0), min(high, t1)
        if low >= high:
            return False
    return low < high


def first_obstacle_crossing(path: np.ndarray, grid: Grid, obstacles: np.ndarray):
    """(segment index, cell) of the first path segment meeting an obstacle cell's interior, or None."""
    cells = (np.asarray(path, dtype=float) - grid.lower) / grid.resolution
    shape = np.asarray(grid.shape)
    for s in range(len(cells) - 1):
        a, b = cells[s], cells[s + 1]
        pieces = max(1, int(np.ceil(np.max(np.abs(b - a)))))
        for piece in range(pieces):
            p = a + (b - a) * (piece / pieces)
            q = a + (b - a) * ((piece + 1) / pieces)
            low = np.clip(np.floor(np.minimum(p, q)).astype(int) - 1, 0, shape - 1)
            high = np.clip(np.floor(np.maximum(p, q)).astype(int) + 1, 0, shape - 1)
            for cell in itertools.product(*[range(lo, hi + 1) for lo, hi in zip(low, high)]):
                if obstacles[cell] and _meets_open_cell(p, q, np.asarray(cell, dtype=float)):
                    return s, cell
    return None


def path_failures(path: np.ndarray, start, goal, grid: Grid, obstacles: np.ndarray) -> list[str]:
    """The promises a returned path breaks (empty if none)."""
    failures = []
    if not np.array_equal(path[0], start):
        failures.append(f"path starts at {path[0].tolist()}, not on the start {np.asarray(start).tolist()}")
    if not np.array_equal(path[-1], goal):
        failures.append(f"path ends at {path[-1].tolist()}, not on the goal {np.asarray(goal).tolist()}")
    if not np.all(grid.contains(path)):
        failures.append("a path point lies outside the grid")
    crossing = first_obstacle_crossing(path, grid, obstacles)
    if crossing is not None:
        failures.append(f"segment {crossing[0]} of the path crosses obstacle cell {list(crossing[1])}")
    return failures


def learner_state(learner: FastMarchingLearner) -> tuple:
    """Everything a caller can observe of a learner's learned state (copies)."""
    experience = learner.experience
    return (
        learner.velocity_map.copy(),
        learner.tube.copy(),
        learner.obstacles.copy(),
        [p.copy() for p in experience.paths],
        list(experience.auto_learned),
        [None if t is None else t.copy() for t in experience.times],
        getattr(learner, "config", None),
    )


def same_state(a: tuple, b: tuple) -> bool:
    if len(a[3]) != len(b[3]):
        return False
    return (
        np.array_equal(a[0], b[0])
        and np.array_equal(a[1], b[1])
        and np.array_equal(a[2], b[2])
        and all(np.array_equal(x, y) for x, y in zip(a[3], b[3]))
        and a[4] == b[4]
        and all((x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))
                for x, y in zip(a[5], b[5]))
        and a[6] == b[6]
    )


def _plan(learner, start, goal):
    try:
        return learner.plan(start, goal).path
    except NoPathError:
        return None


def check_scene(scene: Scene, planner: str, history: bool = True, auto_learning: bool = True) -> list[str]:
    """Every property on one scene and planner; returns the failures as sentences.

    Raises whatever the learner raises outside its contract (a crash)."""
    failures = []
    fresh = scene.learner(planner)
    state = learner_state(fresh)
    paths = []
    for start, goal in scene.queries:
        cells = scene.grid.cell_of(np.stack([start, goal]))
        connected = face_connected(scene.obstacles, cells[0], cells[1])
        path = _plan(fresh, start, goal)
        paths.append(path)
        where = f"{planner}: {np.asarray(start).tolist()} -> {np.asarray(goal).tolist()}"
        if connected and path is None:
            failures.append(f"{where}: no path although the cells are face-connected")
        elif not connected and path is not None:
            failures.append(f"{where}: a path although the cells are not face-connected")
        if path is not None:
            failures += [f"{where}: {f}" for f in path_failures(path, start, goal, scene.grid, scene.obstacles)]
    if not same_state(state, learner_state(fresh)):
        failures.append(f"{planner}: planning without auto-learning changed the learner")
    if history:
        # the same queries in reverse order on one learner, and on a saved-and-loaded one
        reused = scene.learner(planner)
        for (start, goal), path in reversed(list(zip(scene.queries, paths))):
            again = _plan(reused, start, goal)
            if not _same_path(path, again):
                failures.append(f"{planner}: {np.asarray(start).tolist()} -> {np.asarray(goal).tolist()} "
                                "gives another path after other queries")
        with tempfile.TemporaryDirectory() as directory:
            file = os.path.join(directory, "experience.npz")
            fresh.save(file)
            loaded = FastMarchingLearner.load(file)
        for (start, goal), path in zip(scene.queries, paths):
            if not _same_path(path, _plan(loaded, start, goal)):
                failures.append(f"{planner}: {np.asarray(start).tolist()} -> {np.asarray(goal).tolist()} "
                                "gives another path after save -> load")
    if auto_learning:
        learner = scene.learner(planner, kappa_threshold=1.01)  # every path is learned
        for start, goal in scene.queries:
            try:
                learner.auto_learn(learner.plan(start, goal))
            except NoPathError:
                pass
        relearned = scene.learner(planner)
        relearned.learn(learner.experience.paths)
        if not np.array_equal(relearned.velocity_map, learner.velocity_map):
            failures.append(f"{planner}: the auto-learned map differs from a full relearn")
    return failures


def _same_path(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and np.array_equal(a, b)
