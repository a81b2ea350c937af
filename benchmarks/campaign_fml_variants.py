"""FML alone on chosen campaign scenes with a changed replanning rule (the station's ReplanPolicy).

    python benchmarks/campaign_fml_variants.py [--seed 0] [--scenes 3 7]

Runs FML on each scene with the default policy's colliding region grown from 3 to 6 cm, and with
6 replans instead of 3, and prints success, status, plans, rejected plans and DTW per scene. The
campaign itself always uses the default policy, the same for every method.
"""

from __future__ import annotations

import argparse
import dataclasses

from fml_drake.systems.campaign.evaluate import SceneJob, run_scene
from fml_drake.systems.planner.system import ReplanPolicy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenes", type=int, nargs="+", default=[3, 7])
    args = parser.parse_args()
    variants = {"colliding region 6 cm": dataclasses.replace(ReplanPolicy(), region_radius=0.06),
                "6 replans": dataclasses.replace(ReplanPolicy(), max_replans=6)}
    for name, policy in variants.items():
        for index in args.scenes:
            row = run_scene(SceneJob(seed=args.seed, index=index, methods=("fml",)), policy=policy).rows[0]
            print(f"{name}, scene {index}: success {row['success']}, {row['status']}, {row['plans']} plans, "
                  f"{row['rejected_plans']} rejected, DTW {row['dtw_mm']:.1f} mm {row['reason']}", flush=True)


if __name__ == "__main__":
    main()
