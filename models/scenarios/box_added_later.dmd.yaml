# Paper section 4.2.3: taught without the box; the box (late_ prefix) appears after learning
# and lies across the learned paths ("learned data goes through the box", paper Fig. 26).
# Experiment 1's three moves from behind the arm (y ~1.3 m) to its front (y ~0.8 m) cross
# the plane y = 1.05 m at x 0.25-0.31 m, z 0.93-1.00 m; the box (x 0.18-0.34, y 1.00-1.10,
# z 0.80-1.05 m) stands on the table across that corridor, between P0 = [0.28, 1.30, 1.00]
# and Pf = [0.25, 0.87, 0.89], so every one of those moves goes through it. Its side nearest
# the arm is 21 cm from the base axis. (Experiment 1's fourth move is on the arm's other side.)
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
    name: late_box
    file: package://fml_drake_models/box_16x10x25.sdf
- add_weld:
    parent: world
    child: late_box::box_link
    X_PC:
      translation: [0.26, 1.05, 0.8]
