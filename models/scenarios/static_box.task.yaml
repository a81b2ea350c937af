# Teaching and planning task for static_box.dmd.yaml (positions in W, metres): each demonstration
# starts at the home pose's tool position and follows its via-points; the goal is planned to.
demonstrations:
  - via_points: [[0.31, 0.90, 1.12], [0.39, 0.81, 1.00], [0.41, 0.76, 0.90]]
    speed: 0.10
  - via_points: [[0.28, 0.88, 1.13], [0.35, 0.80, 1.01], [0.36, 0.75, 0.90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.26, 0.86, 1.10], [0.31, 0.79, 0.98], [0.33, 0.74, 0.91]]
    speed: 0.14
goal: [0.40, 0.78, 0.87]
