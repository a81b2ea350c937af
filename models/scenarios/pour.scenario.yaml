# Pouring over a box (fml_drake's orientation experiment, `fml-drake experiment pour`): the tool
# carries a cup from in front of the arm over a 10 x 10 x 20 cm box, turns it 70-80 degrees about
# the horizontal axis across its way to pour into the box, and turns it back before it goes on.
# Taught three times with small variations (via-points, turn, speed, tremor); the motions reproduce
# the taught orientations (task.orientation: learned). Tool orientations are roll, pitch, yaw in
# degrees of R_WE in W: [180, 0, 90] is the home pose's tool, pointing down; a pitch of p turns it
# p degrees about -x, the pointer's tip towards -y (back along the way the tool moves).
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
    file: package://fml_drake_models/box_10x10x20.sdf
- add_weld:
    parent: world
    child: box::box_link
    X_PC:
      translation: [0.28, 1.06, 0.8]
task:
  teach_from: first_via_point
  orientation: learned
  teaching_time_step: 0.002
  demonstrations:
  - via_points: [[0.28, 0.86, 1.10], [0.28, 0.97, 1.13], [0.28, 1.04, 1.14], [0.28, 1.10, 1.14], [0.28, 1.18, 1.12], [0.28, 1.27, 1.08]]
    via_rpy_deg: [[180, 0, 90], [180, 0, 90], [180, 75, 90], [180, 75, 90], [180, 0, 90], [180, 0, 90]]
    speed: 0.10
  - via_points: [[0.29, 0.87, 1.11], [0.29, 0.98, 1.14], [0.29, 1.05, 1.15], [0.29, 1.11, 1.15], [0.29, 1.19, 1.12], [0.29, 1.28, 1.08]]
    via_rpy_deg: [[180, 0, 90], [180, 0, 90], [180, 80, 90], [180, 80, 90], [180, 0, 90], [180, 0, 90]]
    speed: 0.08
    tremor: 0.002
  - via_points: [[0.27, 0.85, 1.09], [0.27, 0.96, 1.12], [0.27, 1.03, 1.13], [0.27, 1.09, 1.13], [0.27, 1.17, 1.11], [0.27, 1.26, 1.07]]
    via_rpy_deg: [[180, 0, 90], [180, 0, 90], [180, 70, 90], [180, 70, 90], [180, 0, 90], [180, 0, 90]]
    speed: 0.12
  start: [0.28, 0.86, 1.10]
  goal: [0.28, 1.27, 1.08]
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
