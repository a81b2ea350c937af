<?xml version="1.0"?>
<!--
  The light UR3 of fml_drake (ur3.urdf, the default, has the manufacturer's meshes and is
  generated from this file's kinematics by models/tools/make_ur3_meshes.py), written from Universal Robots' published UR3 standard
  Denavit-Hartenberg parameters (metres, radians):

    joint   d        a          alpha
    1       0.1519   0          pi/2
    2       0       -0.24365    0
    3       0       -0.21325    0
    4       0.11235  0          pi/2
    5       0.08535  0         -pi/2
    6       0.0819   0          0

  Standard DH: X_{i-1,i} = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i). Each link frame below
  is the frame right after its joint's rotation Rz(q_i), so the joint *after* link i
  sits at origin xyz=(a_i, 0, d_i), rpy=(alpha_i, 0, 0) and rotates about its z axis.
  With all q = 0 the model equals the DH product exactly (no offsets, no sign changes).
  Frame "tool0" is DH frame 6 (the flange); "tool_tip" is the end of a 4 cm pointer
  along the flange's z axis. The planner and the recorder use tool_tip.

  Geometry: cylinders, kept clear of each other between non-adjacent links and
  clear of the mounting surface (the base cylinder starts 4 mm above z = 0).
  The upper arm and the forearm sit at the real arm's offsets along the joint
  axes (0.12 m and 0.027 m); those offsets only place geometry and do not
  change the kinematics. Masses are the published link masses; inertias are
  those of solid cylinders.
-->
<robot name="ur3">
  <material name="ur_grey"><color rgba="0.75 0.76 0.78 1"/></material>
  <material name="ur_blue"><color rgba="0.33 0.55 0.78 1"/></material>
  <material name="tool_orange"><color rgba="0.95 0.55 0.15 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00316867" ixy="0" ixz="0" iyy="0.00316867" iyz="0" izz="0.004096"/>
    </inertial>
    <visual name="base_visual">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.064" length="0.082"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="base_collision">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.064" length="0.082"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00291667" ixy="0" ixz="0" iyy="0.00291667" iyz="0" izz="0.0025"/>
    </inertial>
    <visual name="shoulder_column_visual">
      <origin xyz="0 0 0.142" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.096"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="shoulder_column_collision">
      <origin xyz="0 0 0.142" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.096"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.121825 0 0.12" rpy="0 0 0"/>
      <mass value="3.42"/>
      <inertia ixx="0.002736" ixy="0" ixz="0" iyy="0.0183358" iyz="0" izz="0.0183358"/>
    </inertial>
    <visual name="shoulder_housing_visual">
      <origin xyz="0 0 0.117" rpy="0 0 0"/>
      <geometry><cylinder radius="0.052" length="0.11"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="shoulder_housing_collision">
      <origin xyz="0 0 0.117" rpy="0 0 0"/>
      <geometry><cylinder radius="0.052" length="0.11"/></geometry>
    </collision>
    <visual name="upper_arm_tube_visual">
      <origin xyz="-0.121825 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.038" length="0.15365"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="upper_arm_tube_collision">
      <origin xyz="-0.121825 0 0.12" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.038" length="0.15365"/></geometry>
    </collision>
    <visual name="elbow_housing_visual">
      <origin xyz="-0.24365 0 0.1185" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.093"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="elbow_housing_collision">
      <origin xyz="-0.24365 0 0.1185" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.093"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.106625 0 0.0273" rpy="0 0 0"/>
      <mass value="1.26"/>
      <inertia ixx="0.00064512" ixy="0" ixz="0" iyy="0.00508631" iyz="0" izz="0.00508631"/>
    </inertial>
    <visual name="forearm_tube_visual">
      <origin xyz="-0.109125 0 0.0273" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.032" length="0.14825"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="forearm_tube_collision">
      <origin xyz="-0.109125 0 0.0273" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.032" length="0.14825"/></geometry>
    </collision>
    <visual name="elbow_inner_visual">
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.074"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="elbow_inner_collision">
      <origin xyz="0 0 0.029" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.074"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000871467" ixy="0" ixz="0" iyy="0.000871467" iyz="0" izz="0.0004096"/>
    </inertial>
    <visual name="wrist_1_housing_visual">
      <origin xyz="0 0 0.069175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.14635"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="wrist_1_housing_collision">
      <origin xyz="0 0 0.069175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.14635"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000631467" ixy="0" ixz="0" iyy="0.000631467" iyz="0" izz="0.0004096"/>
    </inertial>
    <visual name="wrist_2_housing_visual">
      <origin xyz="0 0 0.075675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.07935"/></geometry>
      <material name="ur_blue"/>
    </visual>
    <collision name="wrist_2_housing_collision">
      <origin xyz="0 0 0.075675" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.07935"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000162517" ixy="0" ixz="0" iyy="0.000162517" iyz="0" izz="0.0001792"/>
    </inertial>
    <visual name="wrist_3_housing_visual">
      <origin xyz="0 0 0.05795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.0439"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision name="wrist_3_housing_collision">
      <origin xyz="0 0 0.05795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.032" length="0.0439"/></geometry>
    </collision>
    <visual name="tool_pointer_visual">
      <origin xyz="0 0 0.0999" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.036"/></geometry>
      <material name="tool_orange"/>
    </visual>
    <collision name="tool_pointer_collision">
      <origin xyz="0 0 0.0999" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.036"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.14"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1519" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.14"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.24365 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.14"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.21325 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.11235" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.08535" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28"/>
  </joint>
  <link name="tool0"/>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0819" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip"/>
  <joint name="tool_tip_joint" type="fixed">
    <parent link="tool0"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
  </joint>
  <transmission type="SimpleTransmission">
    <joint name="shoulder_pan_joint"/>
    <actuator name="shoulder_pan_joint_motor"/>
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="shoulder_lift_joint"/>
    <actuator name="shoulder_lift_joint_motor"/>
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="elbow_joint"/>
    <actuator name="elbow_joint_motor"/>
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_1_joint"/>
    <actuator name="wrist_1_joint_motor"/>
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_2_joint"/>
    <actuator name="wrist_2_joint_motor"/>
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_3_joint"/>
    <actuator name="wrist_3_joint_motor"/>
  </transmission>
</robot>
