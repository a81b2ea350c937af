# Default scene of `fml-drake loop`: the UR3 on a table with one box beside it.
# Drake model directives. World frame W = the planner's grid frame (the paper's
# 1.5 m cube spans [0, 1.5]^3 m). Table top at z = 0.80 m; UR3 base welded on it.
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
      translation: [0.55, 1.05, 0.8]
- add_model:
    name: box
    file: package://fml_drake_models/box_10x10x20.sdf
- add_weld:
    parent: world
    child: box::box_link
    X_PC:
      translation: [0.3, 1.1, 0.8]
