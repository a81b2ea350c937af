# Paper section 4.2.4 (experiment 4): segregated data, only vertical motions are taught. The
# paper's P0 = [140, 5, 120] cm and Pf = [100, 55, 70] cm are 0.81 m apart, more than one UR3 on
# the table can span, so here the arm stands on a pedestal beside the middle of that motion,
# turned to face it. P0 is at the edge of the arm's reach: the arm starts there with the tool
# tilted by the smallest angle that reaches it.
# World frame W = the planner's grid frame (the paper's 1.5 m cube spans [0, 1.5]^3 m); table top at
# z = 0.80 m. Positions in metres, times in seconds (see fml_drake.systems.scenario for the schema).
robot:
  description: ur3
  X_PB:
    translation: [1.36, 0.43, 0.80]
    rotation: !Rpy { deg: [0.0, 0.0, 39.0] }
directives:
- add_model:
    name: pedestal
    file: package://fml_drake_models/pedestal.sdf
- add_weld:
    parent: world
    child: pedestal::pedestal_link
    X_PC:
      translation: [1.36, 0.43, 0.80]
task:
  teach_from: first_via_point
  teaching_time_step: 0.004
  demonstrations:
  # raising and lowering the tool at five places round the pedestal arm
  - via_points: [[1.30, 0.12, 1.08], [1.30, 0.12, 0.78]]
    speed: 0.12
  - via_points: [[1.12, 0.22, 0.78], [1.12, 0.22, 1.08]]
    speed: 0.12
  - via_points: [[1.06, 0.42, 1.08], [1.06, 0.42, 0.78]]
    speed: 0.12
  - via_points: [[1.20, 0.64, 0.78], [1.20, 0.64, 1.08]]
    speed: 0.12
  - via_points: [[1.47, 0.22, 1.08], [1.47, 0.22, 0.78]]
    speed: 0.12
  start: [1.40, 0.05, 1.20]
  goal: [1.00, 0.55, 0.70]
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
