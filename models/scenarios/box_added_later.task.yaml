# Teaching and planning task for box_added_later.dmd.yaml (positions in W, metres): each demonstration
# starts at the home pose's tool position and follows its via-points; the goal is planned to.
demonstrations:
  - via_points: [[0.26, 1.02, 1.02], [0.27, 1.12, 0.97], [0.27, 1.22, 0.93], [0.26, 1.28, 0.90]]
    speed: 0.10
  - via_points: [[0.29, 1.01, 1.03], [0.30, 1.11, 0.98], [0.30, 1.21, 0.94], [0.31, 1.27, 0.91]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.23, 1.03, 1.01], [0.24, 1.13, 0.96], [0.23, 1.23, 0.92], [0.22, 1.29, 0.89]]
    speed: 0.14
goal: [0.27, 1.31, 0.92]
