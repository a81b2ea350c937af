# The Franka Panda with the manufacturer's meshes (panda.urdf: Franka's kinematics, limits and
# inertias; the fingers welded shut). Seven joints: differential IK keeps it near home.
model: package://fml_drake_models/panda.urdf
name: panda
base_frame: panda_link0
tool_frame: panda_hand_tcp    # between the fingertips
home:
  panda_joint1: 0.0
  panda_joint2: -0.7853982
  panda_joint3: 0.0
  panda_joint4: -2.3561945
  panda_joint5: 0.0
  panda_joint6: 1.5707963
  panda_joint7: 0.7853982
pd_stiffness: [6000.0, 6000.0, 6000.0, 6000.0, 800.0, 800.0, 400.0]
pd_damping: [150.0, 150.0, 150.0, 150.0, 16.0, 16.0, 6.0]
teaching_damping: [3.0, 3.0, 3.0, 3.0, 0.3, 0.3, 0.1]
# the seventh joint's freedom: differential IK pulls the arm towards home in the null space (1/s)
posture_gain: 1.0
