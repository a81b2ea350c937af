# Teaching and planning task for segregated_data.dmd.yaml (positions in W, metres): each demonstration
# starts at the home pose's tool position and follows its via-points; the goal is planned to.
demonstrations:
  - via_points: [[1.20, 0.155, 0.95], [1.20, 0.155, 0.82]]
    speed: 0.10
  - via_points: [[1.20, 0.155, 1.18], [1.22, 0.12, 1.20]]
    speed: 0.10
  - via_points: [[1.12, 0.25, 1.05], [1.12, 0.25, 0.80]]
    speed: 0.12
goal: [1.00, 0.55, 0.70]
