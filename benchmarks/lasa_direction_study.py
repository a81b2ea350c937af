"""How the direction-aware FML variant's settings are chosen: a study on the five
development shapes only (the sweep's Angle, CShape, GShape, Sine, WShape), never on
the other 25, so the full benchmark stays a held-out test.

Prints mean SEA (mm², the benchmark's protocol) over the five shapes for each setting.

    python benchmarks/lasa_direction_study.py
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from fml_drake import metrics as M
from fml_drake.bench.data import load_shapes
from fml_drake.bench.methods import FmlMethod, FmlVariant
from fml_drake.bench.protocol import SWEEP_SHAPES

GRID = {
    "resolution": (0.5, 0.25),
    "anisotropy": (10.0, 25.0),
    "aoi_cells": (0, 1, 2),
    "tangent_neighbours": (8, 16),
}


def mean_sea(shapes, resolution, anisotropy, aoi_cells, tangent_neighbours):
    variant = FmlVariant.in_mm("study", aoi_mm=aoi_cells * resolution, resolution_mm=resolution, sat=0.005,
                               depth_scale="max", anisotropy=anisotropy, tangent_neighbours=tangent_neighbours)
    method = FmlMethod(variant)
    values = []
    for shape in shapes:
        reproductions = method.reproduce(shape)
        values.append(np.mean([M.sea(d.positions, r.positions) for d, r in zip(shape.demonstrations, reproductions)]))
    return float(np.mean(values)), values


def main():
    shapes = load_shapes(SWEEP_SHAPES)
    print("resolution anisotropy aoi_cells k | mean SEA | " + " ".join(s.name for s in shapes))
    for combo in itertools.product(*GRID.values()):
        begin = time.perf_counter()
        mean, per_shape = mean_sea(shapes, *combo)
        print(f"{combo[0]:>10} {combo[1]:>10} {combo[2]:>9} {combo[3]:>2} | {mean:8.1f} | "
              + " ".join(f"{v:6.1f}" for v in per_shape) + f"  ({time.perf_counter() - begin:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
