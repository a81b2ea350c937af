# Paper section 4.2.4: segregated data (only vertical motions taught, see the task file). The paper's points
# P0 = [140, 5, 120] cm and Pf = [100, 55, 70] cm are 0.81 m apart, more than one UR3 on the
# table can span, so here the arm stands on a pedestal beside the middle of that motion, turned to face it.
# Drake model directives. World frame W = the planner's grid frame (the paper's
# 1.5 m cube spans [0, 1.5]^3 m). Table top at z = 0.80 m; UR3 base welded on it.
directives:
- add_model:
    name: pedestal
    file: package://fml_drake_models/pedestal.sdf
- add_weld:
    parent: world
    child: pedestal::pedestal_link
    X_PC:
      translation: [1.36, 0.43, 0.80]
- add_model:
    name: ur3
    file: package://fml_drake_models/ur3.urdf
    default_joint_positions:
      shoulder_pan_joint: [0.0]
      shoulder_lift_joint: [-1.5707963]
      elbow_joint: [1.5707963]
      wrist_1_joint: [-1.5707963]
      wrist_2_joint: [-1.5707963]
      wrist_3_joint: [0.0]
- add_weld:
    parent: world
    child: ur3::base_link
    X_PC:
      translation: [1.36, 0.43, 0.80]
      rotation: !Rpy { deg: [0.0, 0.0, 39.0] }
