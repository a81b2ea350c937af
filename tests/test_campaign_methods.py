"""The campaign's methods answer the station's planner as the FML learner does."""

import copy
from types import SimpleNamespace

import numpy as np
import pytest

from fml_drake.paths import NoPathError
from fml_drake.systems.campaign import methods as mut
from fml_drake.systems.scenario.scene import workspace_grid

pytest.importorskip("movement_primitives")

GRID = workspace_grid(0.01)
WORKCELL = SimpleNamespace(grid=GRID)  # the path planners below read only the grid


def _demonstrations(count=3, seed=0):
    """Arcs from (0.4, 1.0, 1.1) over to near (0.25, 1.3, 0.9), seeded jitter of their middles."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, 200)[:, None]
    start, end = np.array([0.4, 1.0, 1.1]), np.array([0.25, 1.3, 0.9])
    demos = []
    for _ in range(count):
        bump = np.array([0.0, 0.0, 0.08]) + rng.normal(0.0, 0.005, 3)
        demos.append(start + u * (end - start) + np.sin(np.pi * u) * bump)
    return demos


def _times(demos):
    return [np.linspace(0.0, 4.0, len(d)) for d in demos]


def test_a_retargeted_demonstration_runs_from_the_new_start_to_the_new_goal():
    demo = _demonstrations(1)[0]
    np.testing.assert_array_equal(mut.retargeted(demo, demo[0], demo[-1]), demo)
    moved = mut.retargeted(demo, demo[0] + 0.05, demo[-1] - 0.02)
    np.testing.assert_allclose(moved[0], demo[0] + 0.05, atol=1e-12)
    np.testing.assert_allclose(moved[-1], demo[-1] - 0.02, atol=1e-12)


def test_the_straight_line_plan_is_the_segment_with_exact_ends():
    start, goal = np.array([0.4, 1.0, 1.1]), np.array([0.3, 1.3, 0.9])
    result = mut.StraightLinePlanner(WORKCELL, _demonstrations()).plan(start, goal)
    np.testing.assert_array_equal(result.path[0], start)
    np.testing.assert_array_equal(result.path[-1], goal)
    direction = (goal - start) / np.linalg.norm(goal - start)
    off_line = np.linalg.norm(np.cross(result.path - start, direction), axis=1)
    assert off_line.max() < 1e-12
    assert np.diff(result.path, axis=0).__abs__().sum(axis=1).max() <= 3 * mut.PATH_SPACING
    assert result.length == pytest.approx(np.linalg.norm(goal - start))
    assert not result.auto_learned


def test_a_copy_shares_the_method_and_keeps_its_own_added_cells():
    planner = mut.StraightLinePlanner(WORKCELL, _demonstrations())
    mask = np.zeros(GRID.shape, dtype=bool)
    mask[10:14, 20:24, 30:34] = True
    twin = copy.deepcopy(planner)
    twin.add_obstacles(mask)
    assert planner.added is None and twin.added.sum() == 64
    assert twin.demonstrations_W is planner.demonstrations_W
    other = np.zeros(GRID.shape, dtype=bool)
    other[100:102, 100:102, 100:102] = True
    twin.add_obstacles(other)
    centres = sorted(twin.obstacle_centres().tolist())
    expected = sorted(GRID.to_world(np.array([[11.5, 21.5, 31.5], [100.5, 100.5, 100.5]])).tolist())
    np.testing.assert_allclose(centres, expected)
    with pytest.raises(ValueError, match="obstacle mask"):
        twin.add_obstacles(np.zeros((3, 3, 3), dtype=bool))


def test_the_dmp_is_conditioned_on_start_and_goal_and_its_coupling_turns_it_from_an_obstacle():
    demos = _demonstrations()
    start, goal = np.array([0.42, 1.0, 1.1]), np.array([0.28, 1.32, 0.92])
    planner = mut.DmpPlanner(WORKCELL, demos, _times(demos))  # the library's defaults
    free = planner.tool_path(start, goal)
    assert np.linalg.norm(free[0] - start) < 1e-9
    assert np.linalg.norm(free[-1] - goal) < 0.01  # a DMP converges to its goal, it does not jump there
    middle = free[len(free) // 2]
    mask = np.zeros(GRID.shape, dtype=bool)
    mask[tuple(GRID.cell_of(middle)[0])] = True
    planner.add_obstacles(mask)
    centre = planner.obstacle_centres()[0]
    avoided = planner.tool_path(start, goal)
    distance = lambda path: np.linalg.norm(path - centre, axis=1).min()  # noqa: E731
    assert distance(avoided) > distance(free) + 0.005
    assert planner.tool_path(start, goal).tobytes() == avoided.tobytes()  # deterministic


def test_the_promp_passes_through_the_start_and_the_goal():
    demos = _demonstrations()
    start, goal = np.array([0.42, 1.0, 1.1]), np.array([0.28, 1.32, 0.92])
    path = mut.PrompPlanner(WORKCELL, demos).tool_path(start, goal)
    # three demonstrations: without the prior's variance their weights would barely move (1.5 cm off)
    np.testing.assert_allclose(path[0], start, atol=1e-4)
    np.testing.assert_allclose(path[-1], goal, atol=1e-4)


def test_a_path_out_of_the_workspace_is_no_plan_and_an_unknown_method_is_named():
    planner = mut.StraightLinePlanner(WORKCELL, _demonstrations())
    with pytest.raises(NoPathError, match="leaves the workspace"):
        planner.plan(np.array([0.4, 1.0, 1.1]), np.array([0.4, 1.0, 1.6]))
    with pytest.raises(ValueError, match="unknown method 'rrt'; the methods are fml, dmp"):
        mut.make_planner("rrt", WORKCELL, None, SimpleNamespace(in_world=lambda: _demonstrations()))
