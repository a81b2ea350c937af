# `fml-drake loop --scenario sweeping_arm`: the default scene's table and three moves taught from
# the home pose (as box_appears_mid_motion), and a forearm (a cylinder) that sweeps through the
# workspace above the table while the arm moves, as a person's reaching in from the table's side would.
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
# A cylinder of radius 4 cm and length 30 cm laid along x (x 0.00-0.30, y 0.71-0.79,
# z 1.21-1.29) where it appears, held above the table (gravity off) like a forearm.
- add_model:
    name: late_arm
    file: package://fml_drake_models/cylinder_r04_l30.sdf
- add_weld:
    parent: world
    child: late_arm::cylinder_link
    X_PC:
      translation: [0.0, 0.75, 1.25]
      rotation: !Rpy {deg: [0.0, 90.0, 0.0]}
task:
  teach_from: home
  teaching_time_step: 0.004
  demonstrations:
  - via_points: [[0.25, 1.05, 1.14], [0.25, 1.22, 1.06], [0.25, 1.27, 0.92]]
    speed: 0.12
  - via_points: [[0.29, 1.03, 1.16], [0.29, 1.23, 1.08], [0.30, 1.28, 0.90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.21, 1.07, 1.13], [0.20, 1.23, 1.04], [0.19, 1.29, 0.94]]
    speed: 0.16
  goal: [0.24, 1.30, 0.88]
  # The forearm is absent while teaching and when the first plan is made; it appears 1 s into the
  # motion at the table's near side and sweeps along +y at 15 cm/s through the taught moves
  # (y 1.03-1.30, 2.6-4.9 s), coming to rest over the table's far edge (y 1.45) 5.67 s into the
  # motion. The cameras see its top and sides (no support fill: it does not stand on the table).
  moving_obstacles:
  - model: late_arm
    appears_at: 1.0
    waypoints: [[0.0, 1.45, 1.25]]
    speed: 0.15
learner:             # the learner's parameters: fields of fml_drake.FmlConfig
  sat: 0.25
  aoi: 5
  kappa_threshold: 0.6
  anisotropy: 4       # direction-aware FML (FmlConfig's default, 1, is the paper's isotropic FML)
workspace:
  resolution: 0.01
  eq7_margin: core
motion:
  max_tool_speed: 0.16
  max_tool_acceleration: 0.4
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
# tells the planner and the check, for comparison). Perceived cells grow by 1 cm; the forearm does not
# stand on the table, so they are not filled down to it.
perception:
  late_obstacles: perceived
  dilation: 0.01
  support_height: null  # the forearm floats: a cell seen is not filled down to the table
