# Paper section 4.2.5 (experiment 5): incorrect data in an otherwise empty scene. The four taught
# moves are polylines that turn by 70-150 degrees at every via-point, drawn once from a seeded
# random generator (numpy default_rng(5): a uniform start in x 0.26-0.50, y 0.70-0.93,
# z 0.87-1.06 m, then seven 6-11 cm steps, each turning 70-150 degrees from the one before and
# staying in that box) and written here, rounded to 0.1 mm.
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
task:
  teach_from: first_via_point
  teaching_time_step: 0.004
  demonstrations:
  - via_points: [[0.4532, 0.8858, 0.9679], [0.4033, 0.8149, 1.0355], [0.422, 0.7304, 0.9698], [0.3701, 0.7223, 0.9389], [0.3314, 0.7178, 1.0251], [0.3285, 0.789, 0.9976], [0.2623, 0.7816, 0.9849], [0.2942, 0.7059, 1.0049]]
    speed: 0.10
    tremor: 0.002
  - via_points: [[0.3928, 0.7244, 1.0342], [0.3968, 0.8137, 1.0071], [0.4635, 0.7705, 1.0162], [0.3955, 0.7047, 1.0153], [0.4516, 0.7345, 1.0468], [0.3929, 0.8108, 1.0486], [0.3446, 0.758, 0.9763], [0.287, 0.8249, 1.0077]]
    speed: 0.10
    tremor: 0.002
  - via_points: [[0.3059, 0.9278, 1.0118], [0.3709, 0.912, 0.984], [0.3896, 0.9212, 1.0534], [0.3289, 0.9045, 1.0534], [0.3671, 0.8332, 1.0565], [0.2967, 0.8093, 1.0218], [0.3322, 0.7874, 0.9697], [0.3856, 0.8014, 0.9955]]
    speed: 0.10
    tremor: 0.002
  - via_points: [[0.2763, 0.9139, 1.0], [0.3269, 0.8821, 1.0563], [0.3813, 0.8796, 1.0245], [0.3085, 0.8462, 0.9866], [0.3427, 0.8511, 0.9081], [0.4176, 0.8527, 0.9564], [0.473, 0.8837, 0.8983], [0.4568, 0.8179, 0.8786]]
    speed: 0.10
    tremor: 0.002
  start: [0.40, 0.87, 0.90]
  goal: [0.40, 0.78, 0.87]
learner:             # the learner's parameters: fields of fml_drake.FmlConfig
  sat: 0.25
  aoi: 5
  kappa_threshold: 0.6
  # isotropic FML: the point of this experiment is a smooth path that ignores the bad data, and
  # direction-aware FML (a = 4, as in the other scenarios) follows the demonstrations' turns
  # (61.8 deg/cm against 15.4 deg/cm isotropic, docs/experiments.md)
  anisotropy: 1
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
