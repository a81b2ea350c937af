# The UR3 with the manufacturer's meshes (ur3.urdf; kinematics from the UR3 DH table).
# Everything that is the arm; a scenario names it (robot: {description: ur3}) and says where it
# stands. Gains: joint PD on the plant's actuators (N m/rad, N m s/rad), shoulder to wrist 3.
model: package://fml_drake_models/ur3.urdf
name: ur3
base_frame: base_link
tool_frame: tool_tip          # the end of a 4 cm pointer on the flange (tool0)
home:
  shoulder_pan_joint: 0.0
  shoulder_lift_joint: -1.5707963
  elbow_joint: 1.5707963
  wrist_1_joint: -1.5707963
  wrist_2_joint: -1.5707963
  wrist_3_joint: 0.0
pd_stiffness: [6000.0, 6000.0, 3000.0, 800.0, 800.0, 400.0]
pd_damping: [150.0, 150.0, 75.0, 16.0, 16.0, 6.0]
# the compliant arm while it is taught (N m s/rad)
teaching_damping: [3.0, 3.0, 1.5, 0.3, 0.3, 0.1]
