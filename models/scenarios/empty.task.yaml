# Teaching and planning task for empty.dmd.yaml (positions in W, metres): each demonstration
# starts at the home pose's tool position and follows its via-points; the goal is planned to.
demonstrations:
  - via_points: [[0.30, 0.90, 1.10], [0.38, 0.82, 0.98], [0.42, 0.76, 0.90]]
    speed: 0.12
  - via_points: [[0.27, 0.89, 1.08], [0.33, 0.80, 0.97], [0.35, 0.75, 0.90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.25, 0.87, 1.05], [0.30, 0.80, 0.95], [0.32, 0.77, 0.88]]
    speed: 0.16
goal: [0.40, 0.78, 0.87]
