"""One run, the skeleton ``fml-drake loop``, ``fml-drake experiment`` and its ``pour`` fill in.

:meth:`RunSkeleton.run` takes every run through the same steps, in order::

    scene     load the scenario, build the workcell (make_workcell); the goal in the workspace
    reach     the goal within the arm's reach (else the record says why, and GoalOutOfReach)
    teach     simulated kinesthetic teaching, or demonstrations given (a file, an earlier teaching)
    learn     FML on the workcell's grid (pipeline.learn), then the after_learning hook
    motions   for each of the queries: plan -> check -> execute (plan_checked_motion), auto-learn,
              the after_motion hook, the playback (meshcat HTML, rerun)
    measure   the results hook: the record
    write     the figure hook, demonstrations.csv, each executed motion's joint trajectory
              (trajectory.csv, see trajectory_file), the record (with wall times and files), write_more

A command is a subclass: :class:`RunOptions` (data: the output folder, the record's name, what to
write, the progress lines' prefix, the overrides of the scenario) and the hooks it overrides
(:meth:`~RunSkeleton.queries`, :meth:`~RunSkeleton.after_learning`,
:meth:`~RunSkeleton.after_motion`, :meth:`~RunSkeleton.results`, :meth:`~RunSkeleton.rejected`,
:meth:`~RunSkeleton.figure`, :meth:`~RunSkeleton.write_more`). Every record holds
:meth:`~RunSkeleton.parameters`: the learner's configuration and the workspace as the run used them.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from fml_drake.systems.playback.replay import playback_of, write_playback
from fml_drake.systems.playback.viewer import LOCAL_HOST, start_meshcat
from fml_drake.systems.runs.pipeline import (auto_learn, check_goal, eq7_margin_of, learn, plan_checked_motion)
from fml_drake.systems.runs.trajectory_file import trajectory_of, write_trajectory
from fml_drake.systems.scenario.schema import load_scenario
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.station.kinematics import GoalOutOfReach, check_reach
from fml_drake.systems.teaching.demonstrations import load_demonstrations, save_demonstrations
from fml_drake.systems.teaching.kinesthetic import teach_task

__all__ = ["Motion", "Query", "RunOptions", "RunSkeleton", "Stopwatch", "meshcat_for", "say_on_stderr", "write_json"]


@dataclass
class Query:
    """One checked motion a run asks for, and where its playback goes.

    Attributes:
        goal, start: (3,) tool positions in W, m (None: the run's goal, the task's start).
        seed: of the start configurations' inverse kinematics.
        label: what the progress line adds after "planning, checking the whole arm and executing".
        playback: the playback files' stem. suffix: added to their kinds in the run's files
            (``"_1"``: ``html_1``). title, application_id, view_direction: of the playback.
    """

    goal: np.ndarray | None = None
    start: np.ndarray | None = None
    seed: int = 0
    label: str = ""
    playback: str = "playback"
    suffix: str = ""
    title: str | None = None
    application_id: str = "fml_drake_loop"
    view_direction: np.ndarray | None = None


@dataclass
class Motion:
    """A query's outcome: the :class:`~fml_drake.systems.runs.pipeline.MotionRun` and its
    auto-learning (None if the run does not auto-learn or nothing reached the goal)."""

    query: Query
    run: object
    learned: object = None


@dataclass
class RunOptions:
    """What a command sets for its run (see each command's function for the user's side).

    Attributes:
        out: the run's folder. record: the name of the JSON record written there.
        label: prefix of the progress lines (``"experiment 3: "``).
        goal: (3,) tool goal in W, m (None: the task's). resolution: grid cell size, m (None: the
            scenario's). eq7_margin: ``"core"`` or ``"paper"`` (None: the scenario's).
        check_reach: check the goal is in the arm's reach from home before anything slow.
        demonstrations_file: recorded demonstrations used instead of teaching.
        taught: an earlier teaching of the same scene and moves, used instead of teaching.
        auto_learn: offer each executed plan to the learner's rule.
        html, rrd, figure: which files to write. meshcat, meshcat_host: where the HTML is recorded.
        policy: the :class:`~fml_drake.systems.planner.system.ReplanPolicy` (None: the defaults).
        say: called with a line of text as each long stage starts and ends (None: quiet).
    """

    out: pathlib.Path
    record: str
    label: str = ""
    goal: np.ndarray | None = None
    resolution: float | None = None
    eq7_margin: str | None = None
    check_reach: bool = True
    demonstrations_file: object = None
    taught: object = None
    auto_learn: bool = True
    html: bool = True
    rrd: bool = True
    figure: bool = True
    meshcat: object = None
    meshcat_host: str = LOCAL_HOST
    policy: object = None
    say: object = None


class Stopwatch(dict):
    """Wall time (s) per stage name; a stage timed twice adds up."""

    @contextmanager
    def __call__(self, name: str):
        started = time.perf_counter()
        try:
            yield
        finally:
            self[name] = self.get(name, 0.0) + time.perf_counter() - started


def write_json(path: pathlib.Path, record) -> pathlib.Path:
    """``record`` as indented JSON at ``path`` (its folder made if need be)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2), encoding="utf-8")
    return path


def say_on_stderr(text: str) -> None:
    """Progress of a command's long stages, on stderr (stdout carries its results)."""
    print(text, file=sys.stderr, flush=True)


def meshcat_for(meshcat, html: bool, host: str = LOCAL_HOST):
    """The Meshcat to record the HTML into (None without HTML), and why HTML was skipped if it was."""
    if not html:
        return None, None
    if meshcat is not None:
        return meshcat, None
    try:
        return start_meshcat(host), None  # no browser is opened
    except RuntimeError as error:  # e.g. DRAKE_ALLOW_NETWORK=none switches Meshcat off
        return None, str(error)


class RunSkeleton:
    """A run through the steps of the module docstring; a command overrides the hooks.

    After :meth:`run`: ``scenario``, ``workcell``, ``goal``, ``taught`` (None for demonstrations
    given in a file), ``demonstrations``, ``learner`` (as taught), ``motions`` (a :class:`Motion`
    per query), ``record`` (what was written), ``files`` and ``timings``.

    Args:
        scenario: a shipped scenario name, a scenario file or a Scenario.
        options: the run's :class:`RunOptions`.
    """

    def __init__(self, scenario, options: RunOptions):
        self.source, self.options = scenario, options
        self.say = options.say or (lambda text: None)
        self.timings, self.files, self.motions, self.html_note = Stopwatch(), {}, [], None
        self.taught = self.demonstrations = self.learner = self.record = None

    # -- hooks ------------------------------------------------------------------------------------
    def queries(self) -> list:
        """The run's checked motions (called once the learner is made): the task's, by default."""
        return [Query()]

    def after_learning(self) -> None:
        """Called right after learning (timed with it): e.g. a peer learns the same demonstrations."""

    def after_motion(self, motion: Motion) -> None:
        """Called after each motion, before its playback is written."""

    def results(self) -> dict:
        """The record of the run (the skeleton adds ``wall_time_s`` and ``files``)."""
        raise NotImplementedError

    def rejected(self, error: GoalOutOfReach) -> dict:
        """The record written when the goal is out of the arm's reach."""
        raise NotImplementedError

    def figure(self):
        """Write the run's figure and return its path (None: no figure)."""
        return None

    def write_more(self) -> None:
        """Write the run's other files (after the record)."""

    # -- the steps ----------------------------------------------------------------------------------
    def run(self) -> "RunSkeleton":
        """Take the run through every step; returns self.

        Raises:
            FileNotFoundError, ValueError: a bad scenario, demonstrations file or goal (nothing
                written).
            GoalOutOfReach: the arm cannot reach the goal (the record says so).
        """
        total = time.perf_counter()
        self._scene()
        self._reach()
        self.options.out.mkdir(parents=True, exist_ok=True)
        self._teach()
        self._learn()
        self.meshcat, self.html_note = meshcat_for(self.options.meshcat, self.options.html, self.options.meshcat_host)
        for query in self.queries():
            self._motion(query)
        self.record = self.results()
        if self.options.figure:
            started = time.perf_counter()
            figure = self.figure()
            if figure is not None:
                self.timings["figure"] = time.perf_counter() - started
                self.files["figure"] = str(figure)
        self.timings["total"] = time.perf_counter() - total
        self._write()
        return self

    @property
    def eq7_margin(self) -> str:
        """The Eq. 7 margin the run learns with (the option, else the scenario's)."""
        return eq7_margin_of(self.workcell, self.options.eq7_margin)

    def parameters(self) -> dict:
        """What the run learned and moved with: the learner's configuration as it was used (the
        ``obstacle_aoi`` the Eq. 7 margin set included), the workspace (grid, margin, the cells
        within which Eq. 7 slows F), the motion block."""
        grid, config = self.workcell.grid, self.learner.config
        return {"learner": config.to_dict(),
                "workspace": {"grid_shape": list(grid.shape), "resolution_m": grid.resolution,
                              "eq7_margin": self.eq7_margin, "obstacle_aoi_cells": config.effective_obstacle_aoi},
                "motion": dataclasses.asdict(self.scenario.motion)}

    def _scene(self) -> None:
        with self.timings("scene"):
            self.scenario = load_scenario(self.source)
            self.workcell = make_workcell(self.scenario, resolution=self.options.resolution)
            task = self.scenario.task
            self.goal = check_goal(self.workcell, task.goal if self.options.goal is None else self.options.goal)
            if self.options.demonstrations_file is not None:
                self.demonstrations = load_demonstrations(self.options.demonstrations_file)
                if self.demonstrations.frame == "base" and self.demonstrations.X_WB is None:
                    self.demonstrations.X_WB = self.workcell.scene.X_WB

    def _reach(self) -> None:
        if not self.options.check_reach:
            return
        try:
            with self.timings("reach"):
                check_reach(self.workcell.controller, self.workcell.scene.q_home, self.goal)
        except GoalOutOfReach as error:
            write_json(self.options.out / self.options.record, self.rejected(error))
            raise

    def _teach(self) -> None:
        label = self.options.label
        if self.demonstrations is not None:
            how = "read"
        elif self.options.taught is not None:
            self.taught, how = self.options.taught, "reused an earlier run's teaching:"
        else:
            self.say(f"{label}teaching {len(self.scenario.task.demonstrations)} demonstrations by simulated "
                     "kinesthetic teaching ...")
            with self.timings("teach"):
                self.taught = teach_task(self.workcell)
            how = "taught"
        if self.taught is not None:
            self.demonstrations = self.taught.demonstrations
        points = [len(d) for d in self.demonstrations.in_world()]
        took = f" in {self.timings['teach']:.1f} s" if "teach" in self.timings else ""
        self.say(f"  {how} {len(points)} demonstrations ({', '.join(map(str, points))} points){took}")
        self.files["demonstrations"] = str(save_demonstrations(self.options.out / "demonstrations.csv",
                                                               self.demonstrations))

    def _learn(self) -> None:
        grid = self.workcell.grid
        self.say(f"{self.options.label}learning them with FML on the {'x'.join(map(str, grid.shape))} grid "
                 f"({grid.resolution * 100:g} cm cells) ...")
        with self.timings("learn"):
            self.learner = learn(self.workcell, self.demonstrations, eq7_margin=self.options.eq7_margin)
            self.after_learning()
        self.say(f"  learned in {self.timings['learn']:.1f} s")

    def _motion(self, query: Query) -> None:
        self.say(f"{self.options.label}planning, checking the whole arm and executing{query.label} ...")
        if self.meshcat is not None:
            self.meshcat.Delete()  # a run records its own motion only
        started = time.perf_counter()
        with self.timings("plan_check_execute"):
            run = plan_checked_motion(self.workcell, self.learner, goal=self.goal if query.goal is None else query.goal,
                                      start=query.start, policy=self.options.policy, meshcat=self.meshcat,
                                      seed=query.seed)
        took = f", a {run.execution.duration:.2f} s motion" if run.execution is not None else ""
        self.say(f"  {run.status.value}: {len(run.plans)} plan(s){took}, in {time.perf_counter() - started:.1f} s")
        learned = None
        if self.options.auto_learn:
            with self.timings("auto_learn"):
                learned = auto_learn(run)
        motion = Motion(query=query, run=run, learned=learned)
        self.motions.append(motion)
        self.after_motion(motion)
        self._trajectory(motion)
        self._playback(motion)

    def _trajectory(self, motion: Motion) -> None:
        """The executed joints at every plant step, ``trajectory<suffix>.csv`` (kind ``trajectory<suffix>``)."""
        run = motion.run
        if run.execution is None or run.station is None:
            return
        with self.timings("trajectory_file"):
            path = write_trajectory(self.options.out / f"trajectory{motion.query.suffix}.csv",
                                    trajectory_of(run.station.scene, run.execution))
        self.files[f"trajectory{motion.query.suffix}"] = str(path)

    def _playback(self, motion: Motion) -> None:
        """The motion's playback files, now: the next motion replaces its meshcat recording."""
        run, query = motion.run, motion.query
        if run.execution is None or run.final_plan is None:
            return
        shown = self.learner if motion.learned is None else motion.learned.learner
        started = time.perf_counter()
        with self.timings("playback"):
            written = write_playback(self.options.out, query.playback,
                                     playback_of(run, shown, self.demonstrations.in_world()), meshcat=self.meshcat,
                                     rrd=self.options.rrd, application_id=query.application_id, title=query.title,
                                     view_direction=query.view_direction)
        self.files.update({f"{kind}{query.suffix}": path for kind, path in written.items()})
        if written:
            self.say(f"  playback written in {time.perf_counter() - started:.1f} s")

    def _write(self) -> None:
        path = self.options.out / self.options.record
        self.files[path.stem] = str(path)
        self.record.update(wall_time_s=dict(self.timings), files=self.files)
        if self.html_note:
            self.record["html_skipped"] = self.html_note
        write_json(path, self.record)
        self.write_more()
