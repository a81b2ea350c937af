# The UR5 with the manufacturer's meshes (ur5.urdf, ros-industrial's kinematics and limits).
model: package://fml_drake_models/ur5.urdf
name: ur5
base_frame: base_link
tool_frame: tool0             # the flange; the tool point is the end of the 4 cm pointer on it
tool_offset: [0.0, 0.0, 0.04]
home:
  shoulder_pan_joint: 0.0
  shoulder_lift_joint: -1.5707963
  elbow_joint: 1.5707963
  wrist_1_joint: -1.5707963
  wrist_2_joint: -1.5707963
  wrist_3_joint: 0.0
# about 2.5x the UR3's: the UR5's links are longer and heavier (N m/rad, N m s/rad)
pd_stiffness: [15000.0, 15000.0, 7500.0, 1500.0, 1500.0, 800.0]
pd_damping: [380.0, 380.0, 190.0, 30.0, 30.0, 12.0]
teaching_damping: [7.5, 7.5, 3.75, 0.6, 0.6, 0.2]
