# The default task of `fml-drake loop` for the UR5: the same table, box, taught moves and goal,
# the arm placed on the table so that its home tool sits above the UR3's (it stands turned
# half a turn: its base frame's x axis points away from the box).
robot:
  description: ur5
  X_PB:
    translation: [0.74, 1.05, 0.8]
    rotation: !Rpy { deg: [0.0, 0.0, 180.0] }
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
    file: package://fml_drake_models/box_10x10x20.sdf
- add_weld:
    parent: world
    child: box::box_link
    X_PC:
      translation: [0.3, 1.1, 0.8]
task:
  teach_from: home
  teaching_time_step: 0.002
  demonstrations:
  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06], [0.25, 1.27, 0.92]]
    speed: 0.12
  - via_points: [[0.29, 1.03, 1.16], [0.29, 1.23, 1.08], [0.30, 1.28, 0.90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.21, 1.07, 1.13], [0.20, 1.23, 1.04], [0.19, 1.29, 0.94]]
    speed: 0.16
  goal: [0.24, 1.30, 0.88]
learner:             # the learner's parameters: fields of fml_drake.FmlConfig
  sat: 0.25
  aoi: 5
  kappa_threshold: 0.6
  anisotropy: 4       # direction-aware FML (FmlConfig's default, 1, is the paper's isotropic FML)
workspace:
  resolution: 0.01
  eq7_margin: core
motion:
  max_tool_speed: 0.12
  max_tool_acceleration: 0.25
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
