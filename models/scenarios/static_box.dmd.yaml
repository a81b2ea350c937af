# Paper section 4.2.2: a box present while teaching; the goal lies behind it.
# The 12 x 8 x 14 cm box (x 0.27-0.39, y 0.86-0.94, z 0.80-0.94 m) stands between the start
# P0 = [0.30, 1.30, 1.10] and the goal Pf = [0.40, 0.78, 0.87] (the straight line between them
# crosses it), 19 cm from the UR3's base axis: with the tool pointing down at P0 and at Pf the
# arm keeps 2 cm from it (at 14 cm, the shoulder housing went 3.8 cm into it at P0).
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
    file: package://fml_drake_models/box_12x08x14.sdf
- add_weld:
    parent: world
    child: box::box_link
    X_PC:
      translation: [0.33, 0.90, 0.8]
