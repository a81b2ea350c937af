# Paper section 4.2.3 (experiment 3): experiment 1's demonstrations, taught without the box; the
# box (late_ prefix) appears after learning, before the first plan, across the learned paths
# ("learned data goes through the box", paper Fig. 26). Experiment 1's three moves from behind
# the arm (y ~1.3 m) to its front (y ~0.8 m) cross the plane y = 1.05 m at x 0.25-0.31 m,
# z 0.93-1.00 m; the box (x 0.18-0.34, y 1.00-1.10, z 0.80-1.05 m) stands on the table across that
# corridor, between P0 = [0.28, 1.30, 1.00] and Pf = [0.25, 0.87, 0.89], so every one of those
# moves goes through it. Its side nearest the arm is 21 cm from the base axis. (Experiment 1's
# fourth move is on the arm's other side.)
# World frame W = the planner's grid frame (the paper's 1.5 m cube spans [0, 1.5]^3 m); table top at
# z = 0.80 m. Positions in metres, times in seconds (see fml_drake.systems.scenario for the schema).
robot:
  description: ur3
  X_PB:
    translation: [0.55, 1.05, 0.8]
directives:
- add_model:
    name: table
    file: package://fml_drake_models/table.sdf
- add_weld:
    parent: world
    child: table::table_link
    X_PC:
      translation: [0.50, 1.00, 0.80]
- add_model:
    name: late_box
    file: package://fml_drake_models/box_16x10x25.sdf
- add_weld:
    parent: world
    child: late_box::box_link
    X_PC:
      translation: [0.26, 1.05, 0.8]
task:
  teach_from: first_via_point
  teaching_time_step: 0.004
  demonstrations:
  # three moves from behind the arm (y ~1.3 m) round its left side to its front (y ~0.8 m) ...
  - via_points: [[0.30, 1.31, 1.09], [0.27, 1.16, 0.99], [0.29, 0.98, 0.92], [0.36, 0.84, 0.88], [0.41, 0.78, 0.87]]
    speed: 0.15
  - via_points: [[0.27, 1.29, 1.01], [0.25, 1.10, 0.94], [0.25, 0.95, 0.90], [0.26, 0.86, 0.89]]
    speed: 0.12
    tremor: 0.002
  - via_points: [[0.33, 1.33, 1.13], [0.28, 1.12, 1.02], [0.33, 0.93, 0.95], [0.44, 0.80, 0.90]]
    speed: 0.18
  # ... and one on the arm's right
  - via_points: [[0.70, 0.80, 0.95], [0.80, 0.95, 1.00], [0.78, 1.22, 0.95]]
    speed: 0.15
  start: [0.28, 1.30, 1.00]
  goal: [0.25, 0.87, 0.89]
  late_obstacles:
  - model: late_box
    appears_at: 0.0
learner:             # the learner's parameters: fields of fml_drake.FmlConfig
  sat: 0.25
  aoi: 5
  kappa_threshold: 0.6
  anisotropy: 4       # direction-aware FML (FmlConfig's default, 1, is the paper's isotropic FML)
workspace:
  resolution: 0.01
  eq7_margin: paper
motion:
  max_tool_speed: 0.25
  max_tool_acceleration: 0.5
  settle_time: 0.5

# Two RGB-D cameras over opposite corners of the table, 1.05 m from its centre and 42 degrees
# above it, looking at (0.50, 1.00, 0.80): Drake CameraConfig blocks, rendered headless.
cameras:
- name: camera_front_left
  width: 640
  height: 480
  focal: !FovDegrees {y: 60.0}
  z_near: 0.1
  z_far: 3.0
  fps: 15.0
  X_PB:
    translation: [-0.05, 0.45, 1.50]
    rotation: !Rpy {deg: [-131.9857590221241, 0.0, -45.0]}
- name: camera_back_right
  width: 640
  height: 480
  focal: !FovDegrees {y: 60.0}
  z_near: 0.1
  z_far: 3.0
  fps: 15.0
  X_PB:
    translation: [1.05, 1.55, 1.50]
    rotation: !Rpy {deg: [-131.9857590221241, 0.0, 135.0]}

# How the station learns of the late_ obstacles: the cameras see them (announced: the scenario
# tells the planner and the check, for comparison). Perceived cells grow by 1 cm and fill their
# column down to the table top.
perception:
  late_obstacles: perceived
  dilation: 0.01
  support_height: 0.80
