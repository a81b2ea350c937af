"""What the whole-arm check pays to hold N perceived boxes: Drake's collision checker adding shapes.

The check's world (``fml_drake.systems.check.PerceivedWorld``) holds the perceived cells as
boxes added to a ``SceneGraphCollisionChecker`` of the scene as taught; a perception that
forgets (moving obstacles) makes the boxes anew whenever cells are dropped. This script takes
the station's checker of the shipped ``box_slides_across`` scene and, for each N, removes the
added shapes and adds N 1 cm boxes (a grid of them in free space, away from the arm) one call
at a time (``AddCollisionShapeToFrame``, as the check does) and in one call
(``AddCollisionShapes``), then times one ``CheckConfigCollisionFree`` at home. Wall clock, one
run per N.

    python benchmarks/bench_checker_shapes.py [--boxes 50 100 200 400]
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, nargs="+", default=[50, 100, 200, 400], help="box counts to time")
    args = parser.parse_args(argv)
    if any(n < 1 for n in args.boxes):
        parser.error("every box count must be >= 1")

    from pydrake.geometry import Box
    from pydrake.math import RigidTransform
    from pydrake.planning import BodyShapeDescription

    from fml_drake.systems.station.diagram import make_workcell

    workcell = make_workcell("box_slides_across")
    checker = workcell.perceived_world().checker
    world = checker.plant().world_frame()
    group = "bench_boxes"

    def place(k):  # 1 cm boxes 2 cm apart in a 30-wide sheet at y 0.5, clear of the arm
        return RigidTransform([0.1 + 0.02 * (k % 30), 0.5, 0.9 + 0.02 * (k // 30)])

    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    print("| boxes | one call each (s) | one call for all (s) | check at home (ms) |")
    print("|---|---|---|---|")
    for n in args.boxes:
        checker.RemoveAllAddedCollisionShapes(group)
        started = time.perf_counter()
        for k in range(n):
            checker.AddCollisionShapeToFrame(group, world, Box(0.01, 0.01, 0.01), place(k))
        each = time.perf_counter() - started
        checker.RemoveAllAddedCollisionShapes(group)
        shapes = [BodyShapeDescription(Box(0.01, 0.01, 0.01), place(k), "WorldModelInstance", "world")
                  for k in range(n)]
        started = time.perf_counter()
        checker.AddCollisionShapes(group, shapes)
        batch = time.perf_counter() - started
        started = time.perf_counter()
        checker.CheckConfigCollisionFree(workcell.scene.q_home)
        check = (time.perf_counter() - started) * 1000
        print(f"| {n} | {each:.3f} | {batch:.3f} | {check:.2f} |", flush=True)
    checker.RemoveAllAddedCollisionShapes(group)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
