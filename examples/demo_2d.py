"""A 2-D tour of FML: two demonstrations around an obstacle, new starts planned with
and without auto-learning, then a dynamic obstacle placed across the learned motion.

    python3 examples/demo_2d.py --out out/demo2d

writes ``demo2d.png`` (like the paper's Figs. 11 and 15: velocity map, the field's
arrows, demonstrations and paths, one panel per step) and prints what happened at each
step. Units: metres; the learner's ``aoi`` in cells of the 5 mm grid.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np

from fml_drake.grid import Grid
from fml_drake.learning import FastMarchingLearner, PlanResult


@dataclass
class DemoOutcome:
    """What :func:`run_demo` did, for scripts and tests."""

    figure: str
    plans: dict  # label -> PlanResult
    learner: FastMarchingLearner


def _scene(resolution: float):
    grid = Grid((0.0, 0.0), (1.0, 0.8), resolution)
    centres = grid.cell_centers()
    obstacle = np.all(np.abs(centres - np.array([0.5, 0.35])) < np.array([0.08, 0.12]), axis=-1)
    t = np.linspace(0.0, 1.0, 120)[:, None]
    # two taught motions that both pass above the obstacle to the goal at the right
    goal = np.array([0.9, 0.3])
    first = (1 - t) ** 2 * np.array([0.1, 0.25]) + 2 * t * (1 - t) * np.array([0.45, 0.85]) + t ** 2 * goal
    second = (1 - t) ** 2 * np.array([0.1, 0.45]) + 2 * t * (1 - t) * np.array([0.55, 0.8]) + t ** 2 * goal
    box = np.zeros(grid.shape, dtype=bool)
    box[np.all(np.abs(centres - np.array([0.5, 0.58])) < np.array([0.04, 0.06]), axis=-1)] = True
    return grid, obstacle, [first, second], box


def run_demo(out_dir: str, resolution: float = 0.005, show_progress: bool = True) -> DemoOutcome:
    """Run the 2-D demonstration and write ``demo2d.png`` into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    grid, obstacle, demos, box = _scene(resolution)
    say = print if show_progress else (lambda *a, **k: None)
    learner = FastMarchingLearner(grid, sat=0.1, aoi=8, kappa_threshold=0.6, auto_learning=False, obstacles=obstacle)
    begin = time.perf_counter()
    learner.learn(demos)
    say(f"learned {len(demos)} demonstrations on a {grid.shape[0]}x{grid.shape[1]} grid "
        f"in {time.perf_counter() - begin:.2f} s")
    plans: dict[str, PlanResult] = {}
    panels: list[tuple] = []

    def record(label, result):
        plans[label] = result
        say(f"  {label}: length {result.length:.3f} m, kappa {result.kappa:.3f}, "
            f"auto-learned {result.auto_learned}")

    def snapshot(title, labels):
        paths = [p.copy() for p in learner.experience.paths]
        auto = list(learner.experience.auto_learned)
        blocked = learner.velocity_map <= 0
        panels.append((title, learner.velocity_map.copy(), learner.arrival_time_field(), paths, auto, blocked,
                       [(label, plans[label]) for label in labels]))

    record("exploit: near a demonstration", learner.plan([0.12, 0.35]))
    record("exploit: far start, no auto-learning", learner.plan([0.3, 0.05]))
    snapshot("(a) learned map, no auto-learning", list(plans))
    learner.auto_learning = True
    # plans are queries; auto-learning is the caller's step (the κ rule: slow paths join the experience)
    record("explore: start off the demonstrations, auto-learning", learner.auto_learn(learner.plan([0.72, 0.06])))
    record("replan: same query", learner.auto_learn(learner.plan([0.72, 0.06])))
    snapshot("(b) after auto-learning", ["explore: start off the demonstrations, auto-learning", "replan: same query"])
    learner.add_obstacles(box)
    record("dynamic obstacle across the demonstrations", learner.plan([0.12, 0.35]))
    snapshot("(c) dynamic obstacle added (Eq. 7)", ["dynamic obstacle across the demonstrations"])

    figure, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 6.4), constrained_layout=True)
    extent = [grid.lower[0], grid.upper[0], grid.lower[1], grid.upper[1]]
    x, y = grid.axes()
    plan_styles = (dict(color="tab:cyan", linewidth=3.5), dict(color="tab:pink", linewidth=1.5))
    for axis, (title, speed, arrival, paths, auto, blocked, results) in zip(axes, panels):
        image = axis.imshow(speed.T, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=1)
        figure.colorbar(image, ax=axis, shrink=0.75, label="velocity F (relative speed, 0-1)")
        axis.contour(x, y, blocked.T.astype(float), levels=[0.5], colors="white", linewidths=1.2)
        axis.plot([], [], color="white", linewidth=1.2, label="obstacle outline (F = 0)")
        gy, gx = np.gradient(np.where(np.isfinite(arrival), arrival, np.nan).T)
        norm = np.hypot(gx, gy)
        stride = max(1, grid.shape[0] // 25)
        with np.errstate(invalid="ignore", divide="ignore"):
            axis.quiver(x[::stride], y[::stride], (-gx / norm)[::stride, ::stride], (-gy / norm)[::stride, ::stride],
                        color="white", alpha=0.6, scale=35, width=0.003, label="direction -∇T")
        for demo in paths[: len(demos)]:
            axis.plot(demo[:, 0], demo[:, 1], ".", color="red", markersize=2, label="demonstration")
        for learned in [p for p, a in zip(paths, auto) if a]:
            axis.plot(learned[:, 0], learned[:, 1], "--", color="orange", linewidth=1.5, label="auto-learned path")
        for style, (label, result) in zip(plan_styles, results):
            axis.plot(result.path[:, 0], result.path[:, 1], **style,
                      label=f"plan: {label.split(': ', 1)[-1]}, κ {result.kappa:.2f}")
            axis.plot(*result.start, "o", color=style["color"], markeredgecolor="black", label="start (colour of its plan)")
            axis.plot(*result.goal, "k*", markersize=10, label="goal")
        axis.set_title(title)
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
        handles, labels = axis.get_legend_handles_labels()
        unique = dict(zip(labels, handles))
        # grey behind the legend, so the white marks (outline, arrows) show
        axis.legend(unique.values(), unique.keys(), loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=7,
                    ncol=1, facecolor="0.6", framealpha=1.0)
    path = os.path.join(out_dir, "demo2d.png")
    figure.savefig(path, dpi=110)
    plt.close(figure)
    say(f"figure written to {path}")
    return DemoOutcome(figure=path, plans=plans, learner=learner)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/demo2d", help="output folder (default: out/demo2d)")
    parser.add_argument("--resolution", type=float, default=0.005, help="cell size in metres (default 0.005)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    run_demo(args.out, resolution=args.resolution)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
