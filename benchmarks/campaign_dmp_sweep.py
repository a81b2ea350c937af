"""How the campaign's tuned DMP setting was chosen: the obstacle coupling term's gamma and beta.

    python benchmarks/campaign_dmp_sweep.py [--seed 99] [--scenes 12]

On scenes of a seed the campaign does not use (99 by default), the DMP of the base scenario's
demonstrations is conditioned on home and each scene's goal with one
``CouplingTermObstacleAvoidance3D`` per obstacle centre (all of them, also the one that appears
mid-motion), and its tool path scored without the station: the share of scenes whose path keeps
3 cm from every obstacle's bounding box, the median of the smallest such distance, and the
largest miss of the goal (the term also pulls the end away). Prints one line per setting.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from fml_drake.systems.campaign import methods
from fml_drake.systems.campaign.evaluate import _taught
from fml_drake.systems.campaign.scenes import base_workcell, make_scene

GAMMAS = (10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)
BETAS = (20.0 / np.pi, 3.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=99)
    parser.add_argument("--scenes", type=int, default=12)
    args = parser.parse_args()
    from movement_primitives.dmp import DMP, CouplingTermObstacleAvoidance3D  # lazy: the bench extra

    demonstrations, _ = _taught("default")
    workcell = base_workcell("default")
    start = workcell.scene.X_WE(workcell.scene.q_home).translation()
    specs = [make_scene(args.seed, i) for i in range(args.scenes)]
    dmp_planner = methods.DmpPlanner(workcell, demonstrations.in_world(), demonstrations.times)
    for gamma, beta in itertools.product(GAMMAS, BETAS):
        clearance, miss = [], []
        for spec in specs:
            dmp = DMP(n_dims=3, execution_time=dmp_planner._duration, dt=0.01, n_weights_per_dim=dmp_planner._n_weights)
            dmp.set_weights(dmp_planner._weights)
            dmp.configure(start_y=start, goal_y=np.array(spec.goal))
            terms = methods._Couplings(CouplingTermObstacleAvoidance3D(np.array(o.centre), gamma=gamma, beta=beta)
                                       for o in spec.obstacles)
            _, path = dmp.open_loop(coupling_term=terms)
            clearance.append(min(min(o.distance_to(p) for p in path[::5]) for o in spec.obstacles))
            miss.append(np.linalg.norm(path[-1] - np.array(spec.goal)))
        clearance = np.array(clearance)
        print(f"gamma {gamma:6g} beta {beta:.2f}: tool 3 cm clear of every obstacle in {np.mean(clearance >= 0.03):.0%} "
              f"of {len(specs)} scenes, median least distance {np.median(clearance) * 100:.1f} cm, "
              f"goal missed by up to {max(miss) * 1000:.1f} mm", flush=True)


if __name__ == "__main__":
    main()
