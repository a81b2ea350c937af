# Teaching and planning task for incorrect_data.dmd.yaml (positions in W, metres): each demonstration
# starts at the home pose's tool position and follows its via-points; the goal is planned to.
demonstrations:
  - via_points: [[0.30, 1.10, 1.15], [0.20, 1.15, 1.00], [0.32, 1.22, 1.12], [0.22, 1.28, 0.98]]
    speed: 0.12
  - via_points: [[0.20, 0.90, 1.15], [0.28, 0.82, 1.02], [0.18, 0.76, 1.10], [0.26, 0.70, 0.96]]
    speed: 0.10
    tremor: 0.003
  - via_points: [[0.35, 0.98, 1.00], [0.30, 1.05, 1.14], [0.38, 1.12, 0.95]]
    speed: 0.15
goal: [0.40, 0.78, 0.87]
