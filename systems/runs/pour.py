"""``fml-drake experiment pour``: teaching and reproducing the tool's orientation (pouring over a box).

The paper's FML learns positions; here the demonstrations carry the tool's full pose and the
planned motions reproduce its orientation from the experience near the path
(:mod:`fml_drake.orientation`). The task (scenario ``pour``): the tool carries a cup from in
front of the arm over a box, turns it 70-80 degrees mid-way to pour, and turns it back before
it goes on. It runs through the steps of every run (:mod:`fml_drake.systems.runs.skeleton`):

1. **Teach** the three moves (via-points with orientations; small variations of path, turn,
   speed and tremor); the recorder samples the full tool pose.
2. **Learn** them with FML (the paper's 150^3 grid at 1 cm, aoi 5, sat 0.25), orientations too.
3. **Reproduce** from each demonstration's start and from two new starts (:data:`NEW_STARTS_W`,
   6.6 and 9.1 cm from the nearest demonstration sample, outside the experience's 6 cm reach):
   the station plans, checks the whole arm (the turned tool) and executes each.
4. **Peer**: ``movement_primitives``' Cartesian DMP (:class:`CartesianDmpPeer`) learns the same
   demonstrations in the same run and reproduces from the same starts, with the same start and
   goal orientations.
5. **Measure** (:func:`~fml_drake.systems.runs.measures.pose_measures`): every path resampled every 5 mm of arc length; at each
   sample the angle between its orientation and the orientation of the nearest demonstration
   sample (nearest in position, over all three demonstrations), mean and max in degrees;
   position fidelity as the distance to the nearest demonstration (mean, max) and the discrete
   Fréchet distance to the closest one; for the executed motions also the orientation tracking
   (executed against planned at the same instant).
6. **Write** ``pour/``: ``figure.png`` (tool frames along the demonstrations, the FML and the DMP
   reproductions, and the tool's turn along the way), ``playback_<i>.html`` / ``.rrd`` for each
   reproduction, ``demonstrations.csv``, ``results.json`` and ``summary.txt`` (the table).
"""

from __future__ import annotations

import inspect
import pathlib
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from fml_drake.orientation import angles_between
from fml_drake.systems.playback.viewer import LOCAL_HOST
from fml_drake.systems.runs.measures import POSE_SPACING, demonstration_spread, pose_measures, run_summary
from fml_drake.systems.runs.skeleton import Query, RunOptions, RunSkeleton
from fml_drake.systems.runs.tables import Column, text_table

__all__ = ["CartesianDmpPeer", "NEW_STARTS_W", "PourResult", "format_pour_table", "pose_measures", "run_pour"]

SCENARIO = "pour"
# m, W: two starts off the demonstrations (beside the first one's start, and above and behind it)
NEW_STARTS_W = ((0.35, 0.85, 1.13), (0.21, 0.90, 1.18))
# m: arc length between the samples every path is measured at (pose_measures)
MEASURE_SPACING = POSE_SPACING
# m, W: the playback's camera looks from this side (its distance is fitted to the scene)
CAMERA_W = (-0.25, 0.70, 1.35)
# targets of the issue (degrees): from the demonstrations' starts
TARGET_MEAN_DEG, TARGET_MAX_DEG = 5.0, 15.0


# -- the peer ------------------------------------------------------------------------------------------
class CartesianDmpPeer:
    """``movement_primitives.dmp.CartesianDMP`` of all demonstrations (mean of per-demonstration weights).

    Each demonstration (positions and unit quaternions w, x, y, z over its sample times) is
    imitated by its own DMP; the weights are averaged (the DMP of all the demonstrations, as the
    LASA benchmark's DMP peer does) and the reproduction runs for the demonstrations' mean
    duration from a given start pose to a given goal pose. A DMP is indexed by time, not by
    position: from another start its path bends back to the demonstrations' shape while its
    orientation follows the clock.

    Args:
        n_weights_per_dim: basis functions per dimension (50, as the LASA peer).
        dt: reproduction time step, s.
    """

    def __init__(self, n_weights_per_dim: int = 50, dt: float = 0.01):
        # lazy: movement_primitives is optional (the bench extra); imported here to fail early if missing
        from movement_primitives.dmp import CartesianDMP  # noqa: F401

        self.n_weights_per_dim, self.dt = int(n_weights_per_dim), float(dt)
        self.weights_, self.duration_ = None, None

    def imitate(self, positions, orientations, times) -> "CartesianDmpPeer":
        """Learn from demonstrations: lists of (N_i, 3) positions, (N_i, 4) quaternions, (N_i,) times (s)."""
        from movement_primitives.dmp import CartesianDMP  # lazy: movement_primitives is optional (the bench extra)

        weights, durations = [], []
        for p, q, t in zip(positions, orientations, times):
            t = np.asarray(t, dtype=float) - t[0]
            dmp = CartesianDMP(execution_time=float(t[-1]), dt=self.dt, n_weights_per_dim=self.n_weights_per_dim)
            dmp.imitate(t, np.hstack([p, q]))
            weights.append(dmp.get_weights())
            durations.append(float(t[-1]))
        self.weights_, self.duration_ = np.mean(weights, axis=0), float(np.mean(durations))
        return self

    def reproduce(self, start, start_orientation, goal, goal_orientation):
        """``(times (K,), positions (K, 3), orientations (K, 4))`` from the start pose to the goal pose."""
        from movement_primitives.dmp import CartesianDMP  # lazy: movement_primitives is optional (the bench extra)

        dmp = CartesianDMP(execution_time=self.duration_, dt=self.dt, n_weights_per_dim=self.n_weights_per_dim)
        dmp.set_weights(self.weights_)
        q0 = np.asarray(start_orientation, dtype=float)
        qg = np.asarray(goal_orientation, dtype=float)
        qg = qg if np.dot(qg, q0) >= 0 else -qg  # the same orientation, the short way round
        dmp.configure(start_y=np.hstack([start, q0]), goal_y=np.hstack([goal, qg]))
        times, Y = dmp.open_loop()
        return np.asarray(times), np.asarray(Y[:, :3]), np.asarray(Y[:, 3:])


# -- the experiment ------------------------------------------------------------------------------------
@dataclass
class Reproduction:
    """One start: the station's run (FML) and the DMP's reproduction.

    Attributes:
        label: e.g. ``"demonstration 1's start"``. kind: ``"demonstration start"`` or ``"new start"``.
        start_W: (3,). run: the :class:`~fml_drake.systems.runs.pipeline.MotionRun`.
        dmp: ``(times, positions, orientations)`` of the DMP.
        measures: the record written to ``results.json``.
    """

    label: str
    kind: str
    start_W: np.ndarray
    run: object
    dmp: tuple
    measures: dict = field(default_factory=dict)


@dataclass
class PourResult:
    """The pouring experiment's run: ``results`` (``results.json``), the teaching, the learner,
    each :class:`Reproduction`, the output files."""

    results: dict
    taught: object
    learner: object
    reproductions: list
    files: dict = field(default_factory=dict)


def run_pour(out_dir="out/experiment", *, html: bool = True, rrd: bool = True, figure: bool = True, meshcat=None,
             meshcat_host: str = LOCAL_HOST, policy=None, resolution: float | None = None, starts=None, say=None) -> PourResult:
    """Run the pouring experiment and write ``out_dir/pour`` (see the module docstring).

    Args:
        out_dir: parent output directory. html, rrd, figure: which files to write.
        meshcat: a Meshcat for the HTML recordings (default: start one listening on ``meshcat_host``).
        meshcat_host: where a Meshcat started here listens (see :func:`~fml_drake.systems.playback.viewer.start_meshcat`).
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy` (default constants).
        resolution: grid cell size, m (default: the scenario's, 1 cm).
        starts: indices of the reproductions to run, in the order of the three demonstrations'
            starts then :data:`NEW_STARTS_W` (default: all five).
        say: called with a line of text as each long stage starts and ends (None: quiet).
    """
    options = RunOptions(out=pathlib.Path(out_dir) / SCENARIO, record="results.json", label="pour: ",
                         resolution=resolution, check_reach=False, auto_learn=False, html=html, rrd=rrd, figure=figure,
                         meshcat=meshcat, meshcat_host=meshcat_host, policy=policy, say=say)
    pour = _PourRun(SCENARIO, options, starts).run()
    return PourResult(results=pour.record, taught=pour.taught, learner=pour.learner,
                      reproductions=pour.reproductions, files=pour.files)


class _PourRun(RunSkeleton):
    """The pour: a Cartesian DMP learns beside FML, a motion from each start, the pose measures."""

    def __init__(self, scenario, options: RunOptions, starts=None):
        super().__init__(scenario, options)
        self.chosen, self.starts, self.reproductions, self.peer = starts, [], [], None
        self.demos_W = self.demos_q = None  # the demonstrations' poses in W, once learned

    def after_learning(self) -> None:
        self.demos_W, self.demos_q = self.demonstrations.in_world(), self.demonstrations.orientations_in_world()
        self.peer = CartesianDmpPeer().imitate(self.demos_W, self.demos_q, self.demonstrations.times)

    def queries(self) -> list:
        starts = [(f"demonstration {i + 1}'s start", "demonstration start", d[0]) for i, d in enumerate(self.demos_W)]
        starts += [(f"new start {i + 1}", "new start", np.asarray(s, dtype=float)) for i, s in enumerate(NEW_STARTS_W)]
        self.starts = starts if self.chosen is None else [starts[i] for i in self.chosen]
        # the playback looks from the side of the box away from the arm: the tool frames turning over it
        direction = np.asarray(CAMERA_W) - (self.goal + [0.0, -0.2, 0.0])
        return [Query(start=start, label=f" from {label} ({i} of {len(self.starts)})", playback=f"playback_{i}",
                      suffix=f"_{i}", application_id=f"fml_drake_pour_{i}", view_direction=direction,
                      title=f"Pouring over a box: FML from {label}")
                for i, (label, _, start) in enumerate(self.starts, start=1)]

    def after_motion(self, motion) -> None:
        label, kind, start = self.starts[len(self.reproductions)]  # the motions come in the order of the starts
        self.reproductions.append(_reproduction(self, label, kind, start, motion.run))

    def results(self) -> dict:
        down = self.workcell.scene.X_WE(self.workcell.scene.q_home).rotation().ToQuaternion().wxyz()
        summary = {"demonstration_starts": _aggregate(self.reproductions, "demonstration start"),
                   "new_starts": _aggregate(self.reproductions, "new start")}
        summary["targets"] = _targets(summary)
        demos_W, demos_q = self.demos_W, self.demos_q
        return {
            "experiment": SCENARIO, "scenario": SCENARIO, "goal_W_m": self.scenario.task.goal.tolist(),
            "parameters": self._parameters(),
            "demonstrations": {"count": len(demos_W), "points": [int(len(d)) for d in demos_W],
                               "largest_turn_from_pointing_down_deg": [float(np.degrees(angles_between(q, down)).max())
                                                                       for q in demos_q],
                               "stuck": [bool(r.stuck) for r in self.taught.results],
                               "min_clearance_while_teaching_m": self.taught.min_clearance,
                               "each_against_the_others": demonstration_spread(demos_W, demos_q)},
            "reproductions": [r.measures for r in self.reproductions],
            "summary": summary,
        }

    def _parameters(self) -> dict:
        config, h, peer = self.learner.config, self.workcell.grid.resolution, self.peer
        smoothing = inspect.signature(self.learner.orientations_along).parameters["smoothing_cells"].default
        return {**self.parameters(),
                "orientation": {"neighbours": config.tangent_neighbours, "radius_m": (config.aoi + 1) * h,
                                "smoothing_m": smoothing * h, "blend_m": (config.aoi + 1) * h},
                "dmp": {"n_weights_per_dim": peer.n_weights_per_dim, "dt_s": peer.dt, "duration_s": peer.duration_},
                "measure_spacing_m": MEASURE_SPACING, "new_starts_W_m": [list(s) for s in NEW_STARTS_W]}

    def figure(self):
        # lazy: the figures module pulls matplotlib
        from fml_drake.systems.playback.figures import PourFigureData, pour_figure

        reached = [r for r in self.reproductions if r.run.reached]
        return pour_figure(self.options.out / "figure.png", PourFigureData(
            grid=self.workcell.grid, obstacles=self.workcell.taught_occupancy, goal_W=self.scenario.task.goal,
            demonstrations_W=self.demos_W, demonstration_orientations_W=self.demos_q,
            fml_W=[r.run.final_plan.waypoints for r in reached],
            fml_orientations_W=[r.run.final_plan.orientations for r in reached],
            dmp_W=[r.dmp[1] for r in self.reproductions], dmp_orientations_W=[r.dmp[2] for r in self.reproductions],
            starts_W=[r.start_W for r in self.reproductions], start_kinds=[r.kind for r in self.reproductions],
            R_reference=self.workcell.scene.X_WE(self.workcell.scene.q_home).rotation().ToQuaternion().wxyz(),
            title=_figure_title(self.record["summary"])))

    def write_more(self) -> None:
        (self.options.out / "summary.txt").write_text(format_pour_table(self.record) + "\n", encoding="utf-8")


def _reproduction(pour: _PourRun, label: str, kind: str, start, run) -> Reproduction:
    """The measures of one start: the station's run, and the DMP from the same start pose to the goal's."""
    goal, demos_W, demos_q, learner = pour.scenario.task.goal, pour.demos_W, pour.demos_q, pour.learner
    dmp = pour.peer.reproduce(start, learner.orientation_at(start)[0], goal, learner.default_goal_orientation)
    distance, _ = cKDTree(np.concatenate(demos_W)).query(start)
    measures = {"label": label, "kind": kind, "start_W_m": np.asarray(start).tolist(),
                "start_distance_to_demonstrations_m": float(distance), "status": run.status.value}
    measures["dmp"] = pose_measures(dmp[1], dmp[2], demos_W, demos_q, goal)
    measures["dmp"]["duration_s"] = float(dmp[0][-1] - dmp[0][0])
    if run.reached:
        final, execution = run.final_plan, run.execution
        measures["fml_planned"] = pose_measures(final.waypoints, final.orientations, demos_W, demos_q, goal)
        measures["fml_planned"].update(kappa=float(final.plan.kappa), duration_s=final.duration)
        measures["fml_executed"] = pose_measures(execution.tool_W, execution.tool_orientations_W, demos_W, demos_q, goal)
        measures["fml_executed"].update(
            orientation_to_plan_max_deg=float(np.degrees(execution.orientation_error_to_plan_max)),
            orientation_to_plan_mean_deg=float(np.degrees(execution.orientation_error_to_plan_mean)),
            orientation_tracking_max_deg=float(np.degrees(execution.orientation_tracking_error_max)),
            tracking_error_max_mm=execution.tracking_error_max * 1000, min_clearance_mm=execution.min_clearance * 1000,
            collision_free_every_step=execution.collision_free)
    measures["run"] = run_summary(run, None)
    return Reproduction(label=label, kind=kind, start_W=np.asarray(start), run=run, dmp=dmp, measures=measures)


def _aggregate(reproductions, kind: str) -> dict:
    chosen = [r.measures for r in reproductions if r.kind == kind]
    out = {"starts": len(chosen), "reached": sum(m["status"] == "reached" for m in chosen)}
    for method in ("fml_planned", "fml_executed", "dmp"):
        rows = [m[method] for m in chosen if method in m]
        if rows:
            out[method] = {
                "orientation_error_mean_deg": float(np.mean([r["orientation_error_mean_deg"] for r in rows])),
                "orientation_error_max_deg": float(np.max([r["orientation_error_max_deg"] for r in rows])),
                "distance_to_demonstrations_mean_mm": float(np.mean([r["distance_to_demonstrations_mean_mm"]
                                                                     for r in rows])),
                "frechet_to_closest_demonstration_mm": float(np.mean([r["frechet_to_closest_demonstration_mm"]
                                                                      for r in rows])),
            }
    return out


def _targets(summary: dict) -> dict:
    demos = summary["demonstration_starts"]
    fml, dmp = demos.get("fml_executed"), demos.get("dmp")
    if fml is None or dmp is None or demos["reached"] < demos["starts"]:
        return {"met": False, "reason": "not every reproduction from a demonstration's start was run and reached the goal"}
    behind = fml["orientation_error_mean_deg"] - dmp["orientation_error_mean_deg"]
    return {"mean_at_most_deg": TARGET_MEAN_DEG, "max_at_most_deg": TARGET_MAX_DEG,
            "mean_met": fml["orientation_error_mean_deg"] <= TARGET_MEAN_DEG,
            "max_met": fml["orientation_error_max_deg"] <= TARGET_MAX_DEG,
            "below_dmp_mean": behind < 0, "fml_minus_dmp_mean_deg": float(behind)}


def _figure_title(summary) -> str:
    demos, new = summary["demonstration_starts"], summary["new_starts"]
    parts = []
    for name, part in (("demonstrations' starts", demos), ("new starts", new)):
        if "fml_executed" in part:
            parts.append(f"{name}: orientation error FML {part['fml_executed']['orientation_error_mean_deg']:.1f}° "
                         f"mean / {part['fml_executed']['orientation_error_max_deg']:.1f}° max, "
                         f"DMP {part['dmp']['orientation_error_mean_deg']:.1f}° / "
                         f"{part['dmp']['orientation_error_max_deg']:.1f}°")
    from fml_drake.systems.playback.figures import POUR_FRAME_SPACING  # lazy: the figures module pulls matplotlib

    return (f"Pouring over a box, taught 3 times (tool frames every {POUR_FRAME_SPACING * 100:.0f} cm: x red, y green, "
            "z blue)\n" + "; ".join(parts))


POUR_TABLE_COLUMNS = (
    Column("start", 24, left=True), Column("FML err mean", 12, "deg", ".2f"), Column("max", 6, "deg", ".1f"),
    Column("DMP err mean", 12, "deg", ".2f"), Column("max", 6, "deg", ".1f"), Column("FML dist", 9, "mm", ".1f"),
    Column("DMP dist", 9, "mm", ".1f"), Column("FML Frechet", 11, "mm", ".1f"), Column("DMP Frechet", 11, "mm", ".1f"),
    Column("to plan", 8, "deg", ".2f"), Column("track", 6, "mm", ".3f"), Column("clear", 6, "mm", ".1f"),
)  # fmt: skip
"""The columns of :func:`format_pour_table`."""


def format_pour_table(results: dict) -> str:
    """The table of ``summary.txt``: every reproduction, FML (executed) against the Cartesian DMP."""
    rows = []
    for r in results["reproductions"]:
        d = r["dmp"]
        if "fml_executed" not in r:
            rows.append((r["label"], f"not reached ({r['status']})"))
            continue
        f = r["fml_executed"]
        rows.append((r["label"], f["orientation_error_mean_deg"], f["orientation_error_max_deg"],
                     d["orientation_error_mean_deg"], d["orientation_error_max_deg"],
                     f["distance_to_demonstrations_mean_mm"], d["distance_to_demonstrations_mean_mm"],
                     f["frechet_to_closest_demonstration_mm"], d["frechet_to_closest_demonstration_mm"],
                     f["orientation_to_plan_max_deg"], f["tracking_error_max_mm"], f["min_clearance_mm"]))
    lines = text_table(POUR_TABLE_COLUMNS, rows)
    targets = results["summary"]["targets"]
    if "mean_met" in targets:
        demos = results["summary"]["demonstration_starts"]
        lines.append(f"from the demonstrations' starts: FML {demos['fml_executed']['orientation_error_mean_deg']:.2f} deg "
                     f"mean (target <= {TARGET_MEAN_DEG:g}: {'met' if targets['mean_met'] else 'NOT met'}), "
                     f"{demos['fml_executed']['orientation_error_max_deg']:.1f} deg max (target <= {TARGET_MAX_DEG:g}: "
                     f"{'met' if targets['max_met'] else 'NOT met'}); FML minus DMP mean error "
                     f"{targets['fml_minus_dmp_mean_deg']:+.2f} deg")
    lines.append("err: angle to the nearest demonstration sample's orientation, every 5 mm of path; dist: distance to "
                 "the nearest demonstration; to plan: executed against planned orientation; track: tool position "
                 "tracking; clear: smallest arm-scene distance")
    return "\n".join(lines)
