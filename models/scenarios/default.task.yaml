# Teaching and planning task for default.dmd.yaml (all positions in W, metres).
# Each demonstration starts where the tool is (the home pose) and follows its via-points;
# speed in m/s, tremor amplitude in m. The goal is one no demonstration ends at.
demonstrations:
  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06], [0.25, 1.27, 0.92]]
    speed: 0.12
  - via_points: [[0.29, 1.03, 1.16], [0.29, 1.23, 1.08], [0.30, 1.28, 0.90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.21, 1.07, 1.13], [0.20, 1.23, 1.04], [0.19, 1.29, 0.94]]
    speed: 0.16
goal: [0.24, 1.30, 0.88]
