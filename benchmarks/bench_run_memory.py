"""Resident memory of one process running a scenario's checked motion K times.

Each run is what ``fml-drake loop`` does after teaching and learning (taught and learned once, up
front): the scenario's workcell built anew, then
:func:`~fml_drake.systems.runs.pipeline.plan_checked_motion`. With ``--moving`` each run is
instead a moving-obstacle campaign's scene (:func:`~fml_drake.systems.campaign.moving.run_moving_scene`
of seed 0, scenes 0 to K - 1, as a campaign's worker runs it without a child process).

After each run the run is dropped and ``gc.collect()`` called (then glibc's ``malloc_trim(0)``
with ``--malloc-trim``); the script prints the process's resident set (``/proc/self/statm``)
before and after, whether the run's station diagram is still alive (a weak reference to it; not
with ``--moving``) and how many objects the garbage collector tracks whose type derives from a
``pydrake`` one (pydrake's own instances are mostly untracked; the Python systems, e.g. the
planner, are). A run that frees what it made keeps the resident set about flat from the second
run on (the first one loads libraries, shaders and caches).

Run (the figures in docs/moving_obstacles.md, Limits)::

    python3 benchmarks/bench_run_memory.py                          # box_slides_across, 4 runs, brisk
    python3 benchmarks/bench_run_memory.py --scenario default --runs 4
    python3 benchmarks/bench_run_memory.py --full-speed             # the scenario's own motion limits
    python3 benchmarks/bench_run_memory.py --malloc-trim            # the heap glibc keeps given back
    python3 benchmarks/bench_run_memory.py --moving --runs 3        # moving campaign scenes 0-2 of seed 0
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import gc
import logging
import os
import time
import weakref

from fml_drake.systems.runs.pipeline import learn, plan_checked_motion
from fml_drake.systems.scenario.schema import MotionConfig, load_scenario
from fml_drake.systems.station.diagram import make_workcell
from fml_drake.systems.teaching.kinesthetic import teach_task

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mib() -> float:
    """This process's resident set, MiB (the second field of /proc/self/statm, in pages)."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * PAGE / 2**20


def malloc_trim() -> None:
    """Ask glibc to give the freed heap back to the system (``malloc_trim(0)``): what the resident
    set keeps after it is memory still in use, not the allocator's free lists."""
    ctypes.CDLL("libc.so.6").malloc_trim(0)


def tracked_drake_objects() -> int:
    """Objects the garbage collector tracks whose type is or derives from a ``pydrake`` type."""
    return sum(1 for o in gc.get_objects()
               if any(str(getattr(t, "__module__", "")).startswith("pydrake") for t in type(o).__mro__))


def brisk(scenario):
    """The scenario with motions twice as fast as the loop's and a short settle (as the tests run)."""
    return dataclasses.replace(scenario, motion=MotionConfig(max_tool_speed=0.25, max_tool_acceleration=0.5,
                                                             settle_time=0.2))


def station_runs(scenario_name: str, full_speed: bool):
    """A function of the run's number: one checked motion of the scenario (status, a weak
    reference to its station's diagram)."""
    scenario = load_scenario(scenario_name)
    if not full_speed:
        scenario = brisk(scenario)
    workcell = make_workcell(scenario)
    learner = learn(workcell, teach_task(workcell).demonstrations)

    def one(k):
        run = plan_checked_motion(make_workcell(scenario), learner)
        return run.status.value, None if run.station is None else weakref.ref(run.station.diagram)

    return one


def moving_runs(base: str):
    """A function of the run's number k: moving scene k of seed 0 on ``base`` (status, None)."""
    from fml_drake.systems.campaign.moving import MovingJob, run_moving_scene

    def one(k):
        return run_moving_scene(MovingJob(0, k, base)).row["status"], None

    return one


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="box_slides_across", help="a shipped scenario name or a scenario file "
                        "(with --moving: the campaign's base scenario)")
    parser.add_argument("--runs", type=int, default=4, help="runs in this process")
    parser.add_argument("--full-speed", action="store_true", help="the scenario's own motion limits (not brisk)")
    parser.add_argument("--moving", action="store_true", help="moving-obstacle campaign scenes 0.. of seed 0")
    parser.add_argument("--malloc-trim", action="store_true", help="call glibc's malloc_trim(0) after each run's "
                        "gc.collect(), before the resident set is read")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, not {args.runs}")
    logging.getLogger("drake").setLevel(logging.WARNING)
    what = "moving scenes of seed 0 on" if args.moving else ("full speed" if args.full_speed else "brisk")
    what += ", malloc_trim after each run" if args.malloc_trim else ""
    print(f"scenario {args.scenario} ({what}), {args.runs} runs; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"rss at start {rss_mib():.0f} MiB")
    one = moving_runs(args.scenario) if args.moving else station_runs(args.scenario, args.full_speed)
    gc.collect()
    if not args.moving:
        print(f"rss after teaching and learning {rss_mib():.0f} MiB")
    print(f"{'run':>3} {'status':>24} {'wall s':>7} {'rss before':>10} {'rss after':>10} {'growth':>7} "
          f"{'diagram alive':>13} {'tracked pydrake':>15}")
    first = after = None
    for k in range(args.runs):
        before = rss_mib()
        started = time.perf_counter()
        status, diagram = one(k)
        wall = time.perf_counter() - started
        gc.collect()
        if args.malloc_trim:
            malloc_trim()
        after = rss_mib()
        first = after if first is None else first
        alive = "-" if diagram is None else ("yes" if diagram() is not None else "no")
        print(f"{k:>3} {status:>24} {wall:>7.1f} {before:>10.0f} {after:>10.0f} {after - before:>+7.0f} "
              f"{alive:>13} {tracked_drake_objects():>15}", flush=True)
    if args.runs > 1:
        print(f"growth per run after the first: {(after - first) / (args.runs - 1):+.0f} MiB")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
