"""Scene change -> new plan: the goal's wave repaired (fml_drake.repair) beside a fresh plan on the same map.

The scene is bench_core's 150³ table-and-box scene with five demonstrations (1 cm cells,
sat 0.25, aoi 5). The learner plans from the demonstrations' start to their goal and from the
arm's place on that path (15 % of its length), untimed. Then an obstacle stands across the
running path (centred on the path at 35 % of its length) and moves step by step across it,
horizontally and square to the path; each step is one ``set_dynamic_obstacles`` call with the
obstacle's cells, then a plan from the arm's place. Per step and obstacle, timed:

- **map update**: ``set_dynamic_obstacles`` (Eq. 7 over the old and the new obstacle's reach);
- **planning map**: the fine and coarse cell maps of the new F (the stencils, direction-aware);
- **repair**: the goal's kept waves repaired onto the new map (exact and experience-region
  waves: kept cells, rebuilt front);
- **plan**: the plan from the arm's place on the repaired planner (the repaired wave marched on
  until the arm's place is known, the descent), so the repair's march is in this row;
- **change -> plan**: the four together;
- **fresh plan**: the same plan on the same map by a planner made anew (the learner's planner
  dropped), the cost the repair removes; the two paths are compared bit for bit.

With ``--check`` the new plan is also checked as the station checks one (``fml_drake.systems``):
the tool path, mapped by a fixed similarity into the UR3's reach in the default workcell (the
150³ scene is not the arm's workcell, so the check's verdict is not the point, its cost is),
is timed at the scene's top tool speed and rolled out as the station rolls a plan out
(``fml_drake.systems.check.whole_arm.roll_out``: its differential IK steps, the tool held until
the release, the settling steps), and the joint path with its edges goes through
``check_joint_path``; **change -> checked plan** adds both.

Medians and 95th percentiles over every step of every obstacle, per variant (isotropic;
direction-aware, a = 4; each with the learner's default planning, the experience region on, and
as the station plans, ``set_planning(**replanning_options(shape))``: the region off, coarse blocks
of 3 cells, an exact budget of 50 k cells, so the fresh plan is mostly the corridor's too). With
``--whole`` each step is also planned by the exact wave over the whole grid (untimed), and the
plans' distance from its path is reported. Timings are wall clock; the first step of each
obstacle is a warm-up.

    python benchmarks/bench_replan.py [--steps 10] [--step-cm 1.5] [--anisotropy 1 4] [--region both]
        [--check] [--whole] [--figure PNG] [--planning coarsening=3 exact_budget=50000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
from scipy.spatial.distance import directed_hausdorff

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_core import _pose, robot_scene  # noqa: E402  (the 150³ scene, shared with bench_core)

OBSTACLES = {"post 10x8x30 cm": (0.10, 0.08, 0.30), "block 5x5x10 cm": (0.05, 0.05, 0.10),
             "wall 20x4x40 cm": (0.20, 0.04, 0.40)}


def _along(path: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The point at ``fraction`` of a polyline's length and the unit direction there."""
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    i = int(np.clip(np.searchsorted(arc, fraction * arc[-1]), 1, len(path) - 1))
    direction = path[i] - path[i - 1]
    return path[i], direction / np.linalg.norm(direction)


def _p95(values) -> float:
    return float(np.percentile(values, 95))


def _row(label: str, values, unit: float = 1e3) -> str:
    return f"  {label:<40} median {statistics.median(values) * unit:8.1f} ms   p95 {_p95(values) * unit:8.1f} ms"


class ArmCheck:
    """The station's check of a tool path: differential IK's rollout, then the whole-arm check."""

    def __init__(self, scene_points: np.ndarray):
        from fml_drake.systems.check.whole_arm import check_joint_path, roll_out
        from fml_drake.systems.planner.system import ReplanPolicy
        from fml_drake.systems.scenario.schema import load_scenario
        from fml_drake.systems.scenario.scene import make_collision_checker, scene_directives
        from fml_drake.systems.station.control import DIK_TIME_STEP, DifferentialIK

        scenario = load_scenario("default")
        self.checker, self.scene = make_collision_checker(scene_directives(scenario))
        self._check, self._roll_out, self._policy = check_joint_path, roll_out, ReplanPolicy()
        self.dik = DifferentialIK(plant=self.scene.plant, tool_frame=self.scene.tool_frame, q_start=self.scene.q_home,
                                  time_step=DIK_TIME_STEP)
        self.speed = scenario.motion.max_tool_speed
        # the similarity: the scene's points scaled by 0.25 about their centre, onto the taught
        # moves' region of the default workcell
        self.centre = scene_points.mean(axis=0)
        self.target = np.array([0.25, 1.17, 1.02])

    def __call__(self, path: np.ndarray) -> tuple[float, float, bool]:
        """(rollout seconds, check seconds, collision free) of one plan's tool path (scene metres)."""
        from fml_drake.systems.planner.system import Motion, MotionKind, ReplanReason

        mapped = self.target + 0.25 * (path - self.centre)
        steps = np.linalg.norm(np.diff(mapped, axis=0), axis=1)
        times = np.concatenate([[0.0], np.cumsum(steps)]) / self.speed  # at the top tool speed throughout
        X_home = self.scene.X_WE(self.scene.q_home)
        motion = Motion(id=0, kind=MotionKind.PLAN, reason=ReplanReason.MAP_CHANGED, waypoints=mapped, times=times,
                        R_WE=X_home.rotation(), R_WE_goal=None, goal=mapped[-1], created_at=0.0)
        begin = time.perf_counter()
        # the station's rollout: released at the planner's next update, the tool held until then
        rollout = self._roll_out(self.dik, motion, self.scene.q_home, 0.0, X_home,
                                 check_period=self._policy.check_period, settle=self._policy.rollout_settle)
        rolled = time.perf_counter()
        result = self._check(self.checker, rollout.q)
        checked = time.perf_counter()
        return rolled - begin, checked - rolled, bool(result.collision_free)


def run_variant(anisotropy: float, steps: int, step_cm: float, check: ArmCheck | None, region: bool = True,
                planning: dict | None = None, whole: bool = False) -> dict:
    from fml_drake import FastMarchingLearner
    from fml_drake.obstacles import Box, occupancy
    from fml_drake.config import MAX_EXACT_BUDGET
    from fml_drake.planners import replanning_options

    grid, static, demos, scene = robot_scene()

    def learner():
        made = FastMarchingLearner(grid, sat=scene["sat"], aoi=scene["aoi"], anisotropy=anisotropy,
                                   auto_learning=False, obstacles=static).learn(demos)
        if not region:
            made.set_planning(**replanning_options(grid.shape))  # as the station plans
        if planning:
            made.set_planning(**planning)
        return made

    dut, reference = learner(), learner()
    if whole:  # every plan by the exact wave over the whole grid: the paths the bounded ones are measured against
        exact = learner()
        exact.set_planning(region_budget=0, exact_budget=MAX_EXACT_BUDGET)
    off_whole, above_whole = [], []
    goal = dut.default_goal
    first = dut.plan(demos[0][0])
    arm, _ = _along(first.path, 0.15)
    dut.plan(arm)  # the arm on its way: the kept waves cover its place
    kind = "isotropic" if anisotropy == 1.0 else f"direction-aware (a = {anisotropy:g})"
    kind += "" if region else (", as the station plans (replanning_options: "
                               + ", ".join(f"{k} {v}" for k, v in replanning_options(grid.shape).items()) + ")")
    kind += "".join(f", {key} {value}" for key, value in (planning or {}).items())
    print(f"\n== {kind}: grid {'x'.join(map(str, grid.shape))}, 5 demonstrations, arm at "
          f"{np.round(arm, 3).tolist()} m, goal {np.round(goal, 3).tolist()} m", flush=True)
    rows = {name: [] for name in ("occupancy", "map update", "planning map", "repair", "plan", "change -> plan",
                                  "fresh plan", "rollout", "check", "change -> checked plan")}
    same, steps_done, modes = 0, 0, set()
    share = {"above the cut": [], "changed": [], "up to the arm": [], "marched": []}
    for label, size in OBSTACLES.items():
        centre, direction = _along(first.path, 0.35)
        across = np.array([-direction[1], direction[0], 0.0])
        across /= np.linalg.norm(across)
        z = max(centre[2], 0.04 + size[2] / 2)  # standing on the table or crossing the path, whichever is higher
        for step in range(steps):
            offset = (step - (steps - 1) / 2) * step_cm / 100.0
            where = centre + offset * across
            begin = time.perf_counter()
            mask = occupancy(grid, [Box(size, _pose(where[0], where[1], z))]) & ~static
            occupied = time.perf_counter()
            for point in (goal, arm):
                if mask[tuple(grid.cell_of(point)[0])]:
                    raise SystemExit(f"the {label} at step {step} covers the arm or the goal: change --step-cm")
            # untimed: what the change really changes, on the reference's whole region wave (the
            # repaired one is marched only as far as the plan needs)
            kept = reference._current_planner()._goal_planner(goal)._region_wave
            before = None if kept is None else kept.known_time()
            occupied = time.perf_counter()
            dut.set_dynamic_obstacles(mask)
            updated = time.perf_counter()
            planner = dut._current_planner()
            planner._space = planner._planning_map()
            mapped = time.perf_counter()
            goal_planner = planner._goal_planner(goal)
            repaired = time.perf_counter()
            result = dut.plan(arm)
            planned = time.perf_counter()
            reference._planner = None  # dropped: the reference plans on the same map from scratch
            reference.set_dynamic_obstacles(mask)
            fresh_begin = time.perf_counter()
            fresh = reference.plan(arm)
            fresh_end = time.perf_counter()
            if step == 0:
                continue  # warm-up (kernels, first allocations)
            steps_done += 1
            same += bool(np.array_equal(result.path, fresh.path) and result.arrival_time == fresh.arrival_time)
            if whole:
                exact.set_dynamic_obstacles(mask)
                full = exact.plan(arm)
                off_whole.append(max(directed_hausdorff(result.path, full.path)[0],
                                     directed_hausdorff(full.path, result.path)[0]) / grid.resolution)
                above_whole.append(result.arrival_time / full.arrival_time - 1.0)
            modes.add(goal_planner.plan(grid.to_index(arm)[0]).mode)
            after = reference._current_planner()._goal_planner(goal)._region_wave
            if before is not None and after is not None and "region" in goal_planner.last_repair:
                # of the region wave's cells: above the cut (marched again) and changed (any bit)
                new = after.known_time()
                reached = np.isfinite(before) | np.isfinite(new)
                share["above the cut"].append(np.count_nonzero(reached & ~(before < goal_planner.last_repair["region"].cut))
                                              / np.count_nonzero(reached))
                share["changed"].append(np.count_nonzero(reached & (before != new)) / np.count_nonzero(reached))
                cut = goal_planner.last_repair["region"].cut
                share["up to the arm"].append(np.count_nonzero(reached & (new >= cut) & (new <= result.arrival_time))
                                              / np.count_nonzero(reached))
                marched = goal_planner._region_wave.accepted - goal_planner.last_repair["region"].kept
                share["marched"].append(marched / np.count_nonzero(reached))
            for name, value in (("occupancy", occupied - begin), ("map update", updated - occupied),
                                ("planning map", mapped - updated), ("repair", repaired - mapped),
                                ("plan", planned - repaired), ("change -> plan", planned - occupied),
                                ("fresh plan", fresh_end - fresh_begin)):
                rows[name].append(value)
            if check is not None:
                rollout, checked, _ = check(result.path)
                rows["rollout"].append(rollout)
                rows["check"].append(checked)
                rows["change -> checked plan"].append(planned - occupied + rollout + checked)
    print(f"  {steps_done} steps ({len(OBSTACLES)} obstacles: {', '.join(OBSTACLES)}; {steps - 1} timed steps "
          f"of {step_cm:g} cm each); branch serving the plans: {', '.join(sorted(modes))}", flush=True)
    for name, values in rows.items():
        if values:
            print(_row(name, values), flush=True)
    ratio = [f / (r + p) for f, r, p in zip(rows["fresh plan"], rows["repair"], rows["plan"])]
    total_ratio = [f / r for f, r in zip(rows["fresh plan"], rows["change -> plan"])]
    print(f"  fresh plan / (repair + plan): median {statistics.median(ratio):.1f}x (min {min(ratio):.1f}x); "
          f"fresh plan / (change -> plan): median {statistics.median(total_ratio):.1f}x", flush=True)
    print(f"  repaired plan = fresh plan, bit for bit: {same} of {steps_done} steps", flush=True)
    if off_whole:
        print(f"  against the whole grid's exact march: the path's Hausdorff distance median "
              f"{statistics.median(off_whole):.2f}, largest {max(off_whole):.2f} cells "
              f"({sum(d == 0.0 for d in off_whole)} of {len(off_whole)} at 0); T above it: largest "
              f"{100 * max(above_whole):.2f} %", flush=True)
    if share["changed"]:
        print(f"  region wave's cells marched again (above the cut): median {100 * statistics.median(share['above the cut']):.0f} %; "
              f"whose T changed at all: median {100 * statistics.median(share['changed']):.0f} % "
              f"(the least any exact repair of the whole region wave marches); between the cut and the arm's T: "
              f"median {100 * statistics.median(share['up to the arm']):.0f} % (the least a march from the cut to "
              f"the arm alone accepts); marched again by the repaired plan: median "
              f"{100 * statistics.median(share['marched']):.0f} %", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="positions per obstacle (the first is a warm-up)")
    parser.add_argument("--step-cm", type=float, default=1.5, help="how far the obstacle moves per step, cm")
    parser.add_argument("--anisotropy", type=float, nargs="+", default=[1.0, 4.0])
    parser.add_argument("--check", action="store_true", help="also the station's whole-arm check of each new plan")
    parser.add_argument("--region", choices=("on", "off", "both"), default="both",
                        help="the learner's default planning (the experience region on: its wave repaired), "
                             "off (replanning_options: as the station plans), or both")
    parser.add_argument("--whole", action="store_true",
                        help="also plan each step by the exact wave over the whole grid and report how far the "
                             "plans lie from its path (cells) and how much longer their T is")
    parser.add_argument("--figure", metavar="PNG", help="also draw the medians of each variant's steps to this file")
    parser.add_argument("--planning", nargs="+", default=[], metavar="OPTION=VALUE",
                        help="planning options for every variant's learners (FastMarchingLearner.set_planning: "
                             "exact_budget, coarsening, step), e.g. --planning coarsening=3 exact_budget=50000")
    args = parser.parse_args(argv)
    planning = {}
    for item in args.planning:
        key, _, value = item.partition("=")
        if key not in ("exact_budget", "coarsening", "step") or not value:
            parser.error(f"--planning takes exact_budget=N, coarsening=N or step=X, got {item!r}")
        try:
            planning[key] = float(value) if key == "step" else int(value)
        except ValueError:
            parser.error(f"--planning {key} takes a {'number' if key == 'step' else 'whole number'}, got {value!r}")
    if args.steps < 2:
        parser.error("--steps must be at least 2 (the first step of each obstacle is a warm-up)")
    load = os.getloadavg()
    print(f"bench_replan: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the start",
          flush=True)
    check = None
    if args.check:
        grid, static, demos, scene = robot_scene()
        check = ArmCheck(np.concatenate(demos))
    regions = {"on": [True], "off": [False], "both": [True, False]}[args.region]
    measured = []
    for a in args.anisotropy:
        for region in regions:
            label = ("isotropic" if a == 1.0 else f"a = {a:g}") + ("" if region else ",\nas the station plans")
            measured.append((label, run_variant(a, args.steps, args.step_cm, check, region, planning, args.whole)))
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end", flush=True)
    if args.figure:
        write_figure(args.figure, measured)
        print(f"figure: {args.figure}", flush=True)
    return 0


STAGES = ("map update", "planning map", "repair", "plan", "rollout", "check")
"""The steps of change -> checked plan, in the order they run."""


def write_figure(path: str, measured) -> None:
    """Stacked bars of each variant's median steps from the scene change to the checked plan,
    beside the fresh plan's median and the targets (100 ms median, isotropic; twice that
    direction-aware)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = dict(zip(STAGES, ("#9467bd", "#8c564b", "#2ca02c", "#1f77b4", "#ff7f0e", "#d62728")))
    figure, axes = plt.subplots(figsize=(8.5, 0.9 + 0.75 * len(measured)))
    for y, (label, rows) in enumerate(measured):
        left = 0.0
        for stage in STAGES:
            if rows[stage]:
                width = statistics.median(rows[stage]) * 1e3
                axes.barh(y, width, left=left, color=colours[stage], edgecolor="white",
                          label=stage if y == 0 else None)
                left += width
        fresh = statistics.median(rows["fresh plan"]) * 1e3
        axes.plot([fresh, fresh], [y - 0.4, y + 0.4], color="black", lw=2,
                  label="fresh plan (the planning alone)" if y == 0 else None)
        total = rows.get("change -> checked plan") or rows.get("change -> plan")
        axes.text(left + 4, y, f"{statistics.median(total) * 1e3:.0f} ms", va="center", fontsize=9, zorder=5,
                  bbox={"facecolor": "white", "edgecolor": "none", "pad": 1.0})
    for y, (label, _) in enumerate(measured):
        target = 100.0 if label.startswith("isotropic") else 200.0
        axes.plot([target, target], [y - 0.45, y + 0.45], color="grey", ls="--", lw=1,
                  label="target (median)" if y == 0 else None)
    axes.set_yticks(range(len(measured)), [label for label, _ in measured])
    axes.invert_yaxis()
    axes.set_xlabel("ms: each step's median over the timed steps; the figure, the median of the whole")
    axes.set_title("Scene change -> checked plan, 150³ (benchmarks/bench_replan.py)")
    axes.legend(loc="lower right", fontsize=8, ncol=2)
    axes.set_xlim(0, max(axes.get_xlim()[1], 520))
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


if __name__ == "__main__":
    raise SystemExit(main())
