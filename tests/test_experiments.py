"""The paper's five 3-D UR3 experiments (``fml-drake experiment``), run headless.

One module-scoped run of all five (about 30-60 s on a 2-core machine) feeds the
experiment tests; the measures and the command line have quick tests of their own.
"""

import json
import os

import numpy as np
import pytest

from _execution_checks import distance_to_cells, environment_clearances, recompute_execution, tool_positions
from fml_drake.metrics import resample_by_arc_length

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("RERUN_ANALYTICS", "false")
os.environ.setdefault("MPLBACKEND", "Agg")

pytest.importorskip("pydrake")

from fml_drake.systems.runs import experiments as mut  # noqa: E402

ONE_CELL = 0.01  # m, the paper's grid resolution


# -- measures ------------------------------------------------------------------------------
def test_turning_angle_of_a_straight_line_is_zero():
    line = np.linspace([0.0, 0.0, 0.0], [0.3, 0.1, 0.2], 57)
    angles = mut.turning_angles_per_cm(line)
    assert len(angles) > 10
    # arccos near 1 loses precision: 1e-5 rad is ~6e-4 degrees
    assert np.max(angles) < 1e-3


def test_turning_angle_of_a_right_angle_corner_is_ninety_at_one_sample():
    corner = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.1, 0.0]])
    angles = mut.turning_angles_per_cm(corner)
    # the corner falls exactly on a 1 cm sample: one turn of 90 degrees, the rest straight
    assert np.isclose(np.max(angles), 90.0, atol=1e-6)
    assert np.count_nonzero(angles > 1e-6) == 1


def test_resample_keeps_the_ends_and_the_spacing():
    path = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.05, 0.05, 0.0]])
    points = resample_by_arc_length(path, 0.01)
    np.testing.assert_allclose(points[0], path[0])
    np.testing.assert_allclose(points[-1], path[-1])
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=0), axis=1)[:5], 0.01)


def test_cli_rejects_an_unknown_experiment_on_stderr(capsys, tmp_path):
    from fml_drake.cli import main

    assert main(["experiment", "7", "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert "expected 1..5, 'all' or 'pour'" in captured.err and captured.out == ""
    assert not (tmp_path / "out").exists()


# -- the five experiments --------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """All five experiments once, with every output file (meshcat HTML on localhost only)."""
    out = tmp_path_factory.mktemp("experiments")
    results = mut.run_all(out, html=True, rrd=True, figure=True)
    return out, {r.number: r.results for r in results}, {r.number: r for r in results}


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_experiment_runs_headless_and_writes_its_files(runs, number):
    out, results, _ = runs
    r = results[number]
    assert r["executed"] and r["reached"], r["reason"]
    folder = out / f"experiment_{number}"
    for name in ("figure.png", "playback.html", "playback.rrd", "results.json", "demonstrations.csv"):
        assert (folder / name).stat().st_size > 0, name
    written = json.loads((folder / "results.json").read_text())
    # κ comes from the planner's path: the written value is the value of the executed plan
    assert written["kappa"] == pytest.approx(r["kappa"])
    executed = [p for p in written["plans"] if p["released_at_s"] is not None]
    assert executed[-1]["kappa"] == pytest.approx(r["kappa"]) and executed[-1]["check"]["code"] == "free"
    parameters = written["parameters"]
    assert parameters["workspace"]["grid_shape"] == [150, 150, 150] and parameters["workspace"]["eq7_margin"] == "paper"
    learner = parameters["learner"]
    assert (learner["aoi"], learner["sat"], learner["kappa_threshold"]) == (5, 0.25, 0.6)
    # the paper's margin sets the learner's obstacle_aoi from the scene: the config records it as used
    assert learner["obstacle_aoi"] == parameters["workspace"]["obstacle_aoi_cells"] > 5


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_experiment_motion_is_collision_free_for_the_whole_arm_at_every_step(runs, number):
    from fml_drake.systems.scenario.schema import load_scenario
    from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives

    _, results, full = runs
    r = results[number]
    # checked again here with a fresh checker of the full scene (late box included), every 1 ms step
    checker, _ = make_collision_checker(scene_directives(load_scenario(r["scenario"])))
    executed = full[number].run.execution.q
    assert np.all(checker.CheckConfigsCollisionFree(list(executed)))
    assert r["execution"]["collision_free_every_step"]
    # the clearance every 20 ms, recomputed with that checker, is positive and is the one reported
    clearances = environment_clearances(checker, executed[::20])
    assert clearances.min() > 0 and r["min_clearance_m"] == pytest.approx(clearances.min(), rel=0, abs=1e-9)
    assert r["rollout_error_rad"] < 1e-9  # the check saw the joints differential IK commanded


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_experiment_reaches_the_goal_within_one_cell(runs, number):
    _, results, full = runs
    r, run = results[number], full[number].run
    workcell = run.station.workcell
    planned = float(np.linalg.norm(run.final_plan.waypoints[-1] - workcell.scenario.task.goal))
    assert planned < 1e-9 and r["planned_goal_error_m"] == pytest.approx(planned, rel=0, abs=1e-15)
    # recomputed from the logged joints: the executed tool ends within the loop's target, a tenth
    # of a cell, and followed the commanded joints within its 2 mm; the results say the same
    recomputed = recompute_execution(workcell, run.execution, run.goal)
    assert recomputed.goal_error < 1e-3
    assert recomputed.tracking_error_max <= 2e-3
    assert r["goal_error_m"] == pytest.approx(recomputed.goal_error, rel=0, abs=1e-12)
    assert r["tracking_error_max_m"] == pytest.approx(recomputed.tracking_error_max, rel=0, abs=1e-12)


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_every_taught_move_reached_its_last_via_point(runs, number):
    _, results, _ = runs
    # a move the arm got stuck on would end far from where the hand went (2 cm: the
    # compliant arm's lag at the end of a move is under 1.5 cm)
    from fml_drake.systems.teaching.kinesthetic import STUCK_END_GAP

    assert max(results[number]["demonstrations"]["end_gap_m"]) < STUCK_END_GAP
    # the teaching system's own flag says the same
    assert results[number]["demonstrations"]["stuck"] == [False] * len(results[number]["demonstrations"]["stuck"])


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_auto_learning_follows_the_threshold(runs, number):
    _, results, _ = runs
    r = results[number]
    assert r["auto_learned"] == (r["kappa"] < r["parameters"]["learner"]["kappa_threshold"])
    assert ("replanned_same_query" in r) == r["auto_learned"]
    # the learner's own rule decided: the executed plan's PlanResult says it took the path
    assert r["plans"][-1]["auto_learned"] == r["auto_learned"]


@pytest.mark.parametrize("number", [1, 2, 4])
def test_kappa_is_on_the_papers_side_of_the_threshold(runs, number):
    _, results, _ = runs
    r = results[number]
    paper = mut.PAPER_RESULTS[number]
    assert (r["kappa"] < 0.6) == (paper["kappa"] < 0.6), (r["kappa"], paper["kappa"])


def test_experiment_3_path_avoids_the_box_placed_across_the_demonstrations(runs):
    _, results, full = runs
    added = results[3]["added_obstacle"]
    # the box does lie across what was taught ...
    assert added["demonstration_points_inside"] > 0
    # ... and the planned tool path keeps out of it (more than a cell from its cells' boxes,
    # measured here), as the results say
    run = full[3].run
    workcell = run.station.workcell
    box = np.logical_or.reduce(list(workcell.late_occupancy.values())) & ~workcell.taught_occupancy
    planned = distance_to_cells(workcell.grid, box, run.final_plan.waypoints)
    assert planned > ONE_CELL
    assert added["path_min_distance_m"] == pytest.approx(planned, rel=0, abs=1e-12)
    # so does the executed tool (forward kinematics of the logged joints, every 20 ms)
    executed = distance_to_cells(workcell.grid, box, tool_positions(workcell, run.execution.q[::20]))
    assert executed > ONE_CELL
    # the box pushed the path off the learned data: the same query scored higher before it
    assert results[3]["kappa"] < added["kappa_same_query_before_it"] - 0.1


def test_experiment_3_is_auto_learned_and_then_known(runs):
    _, results, _ = runs
    r = results[3]
    # paper: κ = 0.2096, auto-learned; the new path does not coincide with what was taught
    assert r["kappa"] < 0.6
    assert r["auto_learned"]
    assert r["replanned_same_query"]["kappa"] >= 0.6


def test_experiment_3_box_stands_across_every_move_from_behind_the_arm(runs):
    _, results, _ = runs
    added = results[3]["added_obstacle"]
    # experiment 1's moves 0-2 run from behind the arm to its front (move 3 is on the arm's
    # other side): each of them goes through the box, as in the paper's Fig. 26
    inside = added["demonstration_points_inside_each"]
    assert len(inside) == 4
    assert min(inside[:3]) >= 10, inside
    # P0 and Pf (fixed by the paper) are free, on either side of the box
    assert added["start_goal_inside"] == [False, False]


def _tool_down_ik(scene, diagram, p_W):
    """Joint positions nearest home putting the tool at ``p_W`` pointing down (no collision
    constraint), and the robot's smallest signed distance to the scene's non-robot geometry."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant = scene.plant
    root = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    R_down = scene.tool_frame.CalcPoseInWorld(plant.CreateDefaultContext()).rotation()
    ik = InverseKinematics(plant, plant_context)
    p_W = np.asarray(p_W, dtype=float)
    ik.AddPositionConstraint(scene.tool_frame, np.zeros(3), plant.world_frame(), p_W - 1e-6, p_W + 1e-6)
    ik.AddOrientationConstraint(plant.world_frame(), R_down, scene.tool_frame, RotationMatrix(), 0.0)
    program = ik.get_mutable_prog()
    program.AddQuadraticErrorCost(np.eye(6), scene.q_home, ik.q())
    program.SetInitialGuess(ik.q(), scene.q_home)
    result = Solve(program)
    assert result.is_success()
    plant.SetPositions(plant_context, scene.robot, result.GetSolution(ik.q()))
    inspector = scene.scene_graph.model_inspector()
    query = scene.scene_graph.get_query_output_port().Eval(scene.scene_graph.GetMyContextFromRoot(root))
    to_box = [pair.distance for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.3)
              if "box" in inspector.GetName(pair.id_A) + inspector.GetName(pair.id_B)]
    return min(to_box)


def test_static_box_leaves_the_arm_room_at_p0_and_pf_and_hides_pf():
    from fml_drake.systems.playback.figures import TABLE_TOP_Z
    from fml_drake.systems.station.diagram import make_workcell

    workcell = make_workcell(mut.EXPERIMENTS[2].scenario)
    task, grid = workcell.scenario.task, workcell.grid
    # with the tool pointing down (the home pose's orientation) at P0 and at Pf, the arm's
    # posture nearest home keeps clear of the box
    for point in (task.start, task.goal):
        assert _tool_down_ik(workcell.scene, workcell.diagram, point) > 0.01
    # Pf is behind the box: the straight line from P0 to Pf goes through it
    box = workcell.taught_occupancy & (np.arange(150)[None, None, :] * 0.01 >= TABLE_TOP_Z)
    line = np.linspace(task.start, task.goal, 200)
    assert np.count_nonzero(box[tuple(grid.cell_of(line).T)]) >= 3
    assert not box[tuple(grid.cell_of(task.goal)[0])]


def test_experiment_3_box_lies_across_the_taught_via_point_polylines():
    """Without running anything: the scenario's late box cuts each of experiment 1's three
    moves from behind the arm, and P0 and Pf are outside it."""
    from fml_drake.systems.station.diagram import make_workcell

    workcell = make_workcell("box_added_later")
    grid, task, late = workcell.grid, workcell.scenario.task, workcell.late_occupancy["late_box"]
    for demo in task.demonstrations[:3]:
        polyline = resample_by_arc_length(demo.via_points, 0.005)
        assert np.count_nonzero(late[tuple(grid.cell_of(polyline).T)]) >= 10
    for point in (task.start, task.goal):
        assert not late[tuple(grid.cell_of(point)[0])]


def test_experiment_4_adds_a_horizontal_component_and_learns_it(runs):
    _, results, _ = runs
    r = results[4]
    # taught: vertical moves only (the compliant arm's lag leaves at most ~2 cm sideways)
    assert max(r["demonstrations"]["horizontal_extent_m"]) < 0.03
    # asked: P0 -> Pf is 64 cm apart horizontally; the path covers it
    assert r["path_horizontal_extent_m"] > 0.5
    assert r["auto_learned"]


@pytest.mark.parametrize("number", [4, 5])
def test_an_auto_learned_path_is_experience_for_the_same_query(runs, number):
    _, results, _ = runs
    r = results[number]
    assert r["auto_learned"] and r["kappa"] < 0.6
    # planning the same query again runs on the learned path's tube
    assert r["replanned_same_query"]["kappa"] >= 0.6


def test_the_experiments_run_direction_aware_fml_which_follows_the_taught_moves_closer(runs):
    """Experiments 1-4 run a = 4 (experiment 5 isotropic); on experiment 2's taught moves, each
    reproduced from its start to its end, a = 4 stays closer to them than isotropic FML."""
    from fml_drake import FastMarchingLearner
    from fml_drake.metrics import dtw_distance, resample_for_sea
    from fml_drake.systems.runs.pipeline import obstacle_aoi_for
    from fml_drake.systems.station.diagram import make_workcell

    _, results, by_number = runs
    assert [results[n]["parameters"]["learner"]["anisotropy"] for n in (1, 2, 3, 4, 5)] == [4.0, 4.0, 4.0, 4.0, 1.0]
    workcell = make_workcell(mut.EXPERIMENTS[2].scenario)
    config, margin = workcell.scenario.learner, workcell.scenario.workspace.eq7_margin
    paths = by_number[2].taught.demonstrations.in_world()
    options = dict(sat=config.sat, aoi=config.aoi, auto_learning=False,
                   obstacle_aoi=obstacle_aoi_for(workcell.all_obstacles, config.sat, margin))
    mean_dtw = {}
    for a in (1.0, config.anisotropy):
        learner = FastMarchingLearner(workcell.grid, obstacles=workcell.taught_occupancy, anisotropy=a, **options)
        learner.learn(paths)
        scores = []
        for demo in paths:
            even, paired = resample_for_sea(demo, learner.plan(demo[0], goal=demo[-1]).path)
            scores.append(dtw_distance(even, paired) / len(even))
        mean_dtw[a] = float(np.mean(scores))
    # measured: 38.0 mm isotropic, 8.1 mm direction-aware
    assert mean_dtw[config.anisotropy] < 0.5 * mean_dtw[1.0], mean_dtw


def test_playback_files_are_valid_rerun_recordings(runs):
    import shutil
    import subprocess

    out, _, _ = runs
    if shutil.which("rerun") is None:
        pytest.skip("the rerun command line is not installed")
    for number in (1, 3):
        completed = subprocess.run(["rerun", "rrd", "verify", str(out / f"experiment_{number}" / "playback.rrd")],
                                   capture_output=True, text=True, timeout=120)
        assert completed.returncode == 0, completed.stderr
    # experiment 3 perceives its box: the cells its cameras saw are on the time line, one row per growth
    printed = subprocess.run(["rerun", "rrd", "print", str(out / "experiment_3" / "playback.rrd")],
                             capture_output=True, text=True, timeout=120).stdout
    growths = [line for line in printed.splitlines() if "/world/perceived" in line and "Points3D:positions" in line]
    assert growths and f"with {_perceived_growths(out)} rows" in growths[0]


def _perceived_growths(out) -> int:
    import json

    return json.loads((out / "experiment_3" / "results.json").read_text())["perceived"]["growths"]


def test_experiment_5_path_is_smooth_although_its_demonstrations_are_not(runs):
    _, results, _ = runs
    r = results[5]
    # measure: the largest angle between consecutive 1 cm chords of the resampled path.
    # 25 deg/cm is a bend radius of about 2.3 cm; every demonstration turns at least twice that
    # (58-123 deg/cm as the UR3 records them).
    assert r["path_max_turning_angle_deg_per_cm"] < 25.0
    assert min(r["demonstrations"]["max_turning_angle_deg_per_cm"]) > 50.0


def test_table_lists_the_five_next_to_the_papers_kappa(runs):
    _, results, _ = runs
    table = mut.format_table([results[n] for n in range(1, 6)])
    for paper_kappa in ("0.635", "0.7894", "0.2096", "0.105"):
        assert paper_kappa in table
    for n in range(1, 6):
        assert f"{results[n]['kappa']:.3f}" in table


def test_experiment_3_reuses_experiment_1s_teaching(runs):
    _, results, full = runs
    assert results[3]["demonstrations"]["reused_from_previous_run"]
    assert full[3].taught is full[1].taught
    assert not results[1]["demonstrations"]["reused_from_previous_run"]


def test_an_experiment_whose_goal_is_out_of_reach_says_so(tmp_path, monkeypatch):
    """Fails before teaching, with the reason in results.json (and a ValueError for the caller)."""
    from fml_drake.systems.station import diagram as station
    from fml_drake.systems.station.kinematics import GoalOutOfReach

    real = station.load_scenario

    def far_goal(name):
        scenario = real(name)
        scenario.task.goal = np.array([1.4, 0.1, 1.4])  # inside the grid, a metre beyond the arm
        return scenario

    monkeypatch.setattr(station, "load_scenario", far_goal)
    with pytest.raises(GoalOutOfReach, match="out of the arm's reach"):
        mut.run_experiment(1, tmp_path, html=False, rrd=False, figure=False)
    written = json.loads((tmp_path / "experiment_1" / "results.json").read_text())
    assert written["status"] == "goal_out_of_reach" and not written["executed"]
    assert "out of the arm's reach" in written["reason"]
    assert not (tmp_path / "experiment_1" / "demonstrations.csv").exists()


def test_the_eq7_margin_given_on_the_command_line_is_the_one_learned_with_and_recorded(tmp_path):
    """`--eq7-margin core` on a scenario that says `paper`: results.json records the configuration
    the learner was built with (obstacle_aoi unset: Eq. 7 within aoi cells), not the scenario's."""
    from fml_drake.cli import main
    from fml_drake.systems.scenario.schema import load_scenario

    scenario = load_scenario(mut.EXPERIMENTS[5].scenario)
    assert scenario.workspace.eq7_margin == "paper"
    assert main(["experiment", "5", "--eq7-margin", "core", "--out", str(tmp_path), "--no-html", "--no-rrd",
                 "--no-figure"]) == 0
    parameters = json.loads((tmp_path / "experiment_5" / "results.json").read_text())["parameters"]
    assert parameters["workspace"]["eq7_margin"] == "core" and parameters["workspace"]["obstacle_aoi_cells"] == 5.0
    assert parameters["learner"] == scenario.learner.to_dict() and parameters["learner"]["obstacle_aoi"] is None


@pytest.mark.slow
def test_experiments_are_deterministic(tmp_path, runs):
    _, results, full = runs
    again = mut.run_experiment(5, tmp_path, html=False, rrd=False, figure=False)
    assert again.results["kappa"] == results[5]["kappa"]
    np.testing.assert_array_equal(again.run.execution.q, full[5].run.execution.q)


@pytest.mark.slow
def test_example_script_runs_one_experiment(tmp_path):
    import runpy
    import sys

    from fml_drake.models import package_directory

    script = package_directory().parent / "examples" / "paper_experiments.py"
    if not script.is_file():
        pytest.skip("examples/ is not installed with the package")
    argv = sys.argv
    sys.argv = [str(script), "4", "--out", str(tmp_path), "--no-html"]
    try:
        with pytest.raises(SystemExit) as exit_info:
            runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = argv
    assert exit_info.value.code == 0
    assert (tmp_path / "experiment_4" / "results.json").is_file()


@pytest.mark.slow
def test_single_experiment_from_the_command_line(tmp_path):
    """`fml-drake experiment 5` on its own (teaches its own demonstrations)."""
    from fml_drake.cli import main

    assert main(["experiment", "5", "--out", str(tmp_path), "--no-html"]) == 0
    written = json.loads((tmp_path / "experiment_5" / "results.json").read_text())
    assert written["executed"]


@pytest.mark.slow
@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_experiment_playback_screenshot_shows_the_scene_large_with_start_goal_and_paths(runs, number):
    from _systems_support import check_screenshot

    out, _, _ = runs
    page = out / f"experiment_{number}" / "playback.html"
    assert f"<title>Experiment {number}: {mut.EXPERIMENTS[number].title}</title>" in page.read_text()
    check_screenshot(page)
