# Paper section 4.2.2 (experiment 2): a box present while teaching; the goal lies behind it.
# The 12 x 8 x 14 cm box (x 0.27-0.39, y 0.86-0.94, z 0.80-0.94 m) stands between the start
# P0 = [0.30, 1.30, 1.10] and the goal Pf = [0.40, 0.78, 0.87] (the straight line between them
# crosses it), 19 cm from the UR3's base axis: with the tool pointing down at P0 and at Pf the
# arm keeps 2 cm from it (at 14 cm, the shoulder housing went 3.8 cm into it at P0).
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
    name: box
    file: package://fml_drake_models/box_12x08x14.sdf
- add_weld:
    parent: world
    child: box::box_link
    X_PC:
      translation: [0.33, 0.90, 0.8]
task:
  teach_from: first_via_point
  teaching_time_step: 0.004
  demonstrations:
  # over the box, then down behind it
  - via_points: [[0.31, 1.28, 1.08], [0.33, 1.05, 1.06], [0.36, 0.93, 1.06], [0.37, 0.82, 0.97], [0.38, 0.78, 0.88]]
    speed: 0.15
  # round its left side (4 cm clear of its left edge), then along its far side
  - via_points: [[0.28, 1.31, 1.04], [0.25, 1.06, 0.98], [0.21, 0.93, 0.94], [0.24, 0.82, 0.89], [0.38, 0.77, 0.87]]
    speed: 0.12
    tremor: 0.002
  # higher over the box, ending 2 cm further right
  - via_points: [[0.32, 1.31, 1.12], [0.35, 1.08, 1.09], [0.37, 0.93, 1.07], [0.39, 0.83, 0.98], [0.40, 0.78, 0.90]]
    speed: 0.18
  - via_points: [[0.70, 0.80, 0.95], [0.80, 0.95, 1.00], [0.78, 1.22, 0.95]]
    speed: 0.15
  start: [0.30, 1.30, 1.10]
  goal: [0.40, 0.78, 0.87]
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
