<?xml version="1.0"?>
<!--
  The UR3 with the manufacturer's meshes on the kinematics, limits, tool frames and
  transmissions of ur3_cylinders.urdf (the UR3 DH table: edit that, then regenerate): GENERATED
  by models/tools/make_arm_models.py; see meshes/ur3/SOURCE.md.
-->
<robot name="ur3" xmlns:drake="http://drake.mit.edu">
  <material name="ur_grey">
    <color rgba="0.75 0.76 0.78 1" />
  </material>
  <material name="ur_blue">
    <color rgba="0.33 0.55 0.78 1" />
  </material>
  <material name="tool_orange">
    <color rgba="0.95 0.55 0.15 1" />
  </material>
  <link name="base_link">
    <inertial>
      <origin xyz="-5.32023049e-05 -0.000412784386 0.0403574739" rpy="0 0 0" />
      <mass value="2" />
      <inertia ixx="0.00312096034" ixy="6.17389246e-06" ixz="-3.70659788e-06" iyy="0.00291547846" iyz="-1.10516553e-05" izz="0.00380895343" />
    </inertial>
    <visual name="base_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/base_0.obj" />
      </geometry>
      <material>
        <color rgba="0 0 0 1" />
      </material>
    </visual>
    <visual name="base_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/base_1.obj" />
      </geometry>
      <material>
        <color rgba="0.55694798 0.55694798 0.55694798 1" />
      </material>
    </visual>
    <collision name="base_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_1.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_2.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_3">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_3.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_4">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_4.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_5">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_5.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_6">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_6.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="base_collision_7">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/base_7.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 -1.2246468e-18 0.1319" rpy="0 0 0" />
      <mass value="2" />
      <inertia ixx="0.0035764329" ixy="7.24316858e-06" ixz="4.26418912e-05" iyy="0.00338510031" iyz="0.000138592292" izz="0.00245774699" />
    </inertial>
    <visual name="shoulder_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/shoulder_0.obj" />
      </geometry>
      <material>
        <color rgba="0.218649117 0.218649117 0.218649117 1" />
      </material>
    </visual>
    <visual name="shoulder_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/shoulder_1.obj" />
      </geometry>
      <material>
        <color rgba="0.371441914 0.371441914 0.371441914 1" />
      </material>
    </visual>
    <visual name="shoulder_visual_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/shoulder_2.obj" />
      </geometry>
      <material>
        <color rgba="0.484529204 0.564277113 0.609217663 1" />
      </material>
    </visual>
    <collision name="shoulder_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_1.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_2.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_3">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_3.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_4">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_4.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_5">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_5.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_6">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_6.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="shoulder_collision_7">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/shoulder_7.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.11365 0 0.1157" rpy="0 0 0" />
      <mass value="3.42" />
      <inertia ixx="0.004638802" ixy="7.71353263e-06" ixz="0.00122761062" iyy="0.038448837" iyz="1.7303247e-06" izz="0.0370704112" />
    </inertial>
    <visual name="upperarm_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/upperarm_0.obj" />
      </geometry>
      <material>
        <color rgba="0.411645154 0.411645154 0.411645154 1" />
      </material>
    </visual>
    <visual name="upperarm_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/upperarm_1.obj" />
      </geometry>
      <material>
        <color rgba="0.538065108 0.625413968 0.671035644 1" />
      </material>
    </visual>
    <visual name="upperarm_visual_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/upperarm_2.obj" />
      </geometry>
      <material>
        <color rgba="0.61576193 0.61576193 0.61576193 1" />
      </material>
    </visual>
    <collision name="upperarm_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_1.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_2.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_3">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_3.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_4">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_4.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_5">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_5.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_6">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_6.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="upperarm_collision_7">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/upperarm_7.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.16325 0 0.0238" rpy="0 0 0" />
      <mass value="1.26" />
      <inertia ixx="0.00096423458" ixy="3.47242463e-07" ixz="-0.000787999614" iyy="0.00983294559" iyz="-3.1771686e-08" izz="0.00958085559" />
    </inertial>
    <visual name="forearm_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/forearm_0.obj" />
      </geometry>
      <material>
        <color rgba="0.411645154 0.411645154 0.411645154 1" />
      </material>
    </visual>
    <visual name="forearm_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/forearm_1.obj" />
      </geometry>
      <material>
        <color rgba="0.538065108 0.625413968 0.671035644 1" />
      </material>
    </visual>
    <visual name="forearm_visual_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/forearm_2.obj" />
      </geometry>
      <material>
        <color rgba="0.61576193 0.61576193 0.61576193 1" />
      </material>
    </visual>
    <collision name="forearm_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="forearm_collision_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_1.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="forearm_collision_2">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_2.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="forearm_collision_3">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_3.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="forearm_collision_4">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_4.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
    <collision name="forearm_collision_5">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/forearm_5.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 -0.01 0.11235" rpy="0 0 0" />
      <mass value="0.8" />
      <inertia ixx="0.000752930864" ixy="1.68105157e-07" ixz="7.24315467e-09" iyy="0.000531467406" iyz="-1.28933678e-07" izz="0.000667213634" />
    </inertial>
    <visual name="wrist1_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist1_0.obj" />
      </geometry>
      <material>
        <color rgba="0.411645154 0.411645154 0.411645154 1" />
      </material>
    </visual>
    <visual name="wrist1_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist1_1.obj" />
      </geometry>
      <material>
        <color rgba="0.538065108 0.625413968 0.671035644 1" />
      </material>
    </visual>
    <collision name="wrist1_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/wrist1_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0.01 0.08535" rpy="0 0 0" />
      <mass value="0.8" />
      <inertia ixx="0.000753432156" ixy="-4.73200043e-09" ixz="2.86511085e-08" iyy="0.000531514521" iyz="-6.09922669e-08" izz="0.00066689086" />
    </inertial>
    <visual name="wrist2_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist2_0.obj" />
      </geometry>
      <material>
        <color rgba="0.411645154 0.411645154 0.411645154 1" />
      </material>
    </visual>
    <visual name="wrist2_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist2_1.obj" />
      </geometry>
      <material>
        <color rgba="0.538065108 0.625413968 0.671035644 1" />
      </material>
    </visual>
    <collision name="wrist2_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/wrist2_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <visual name="tool_pointer_visual">
      <origin xyz="0 0 0.0999" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.012" length="0.036" />
      </geometry>
      <material name="tool_orange" />
    </visual>
    <collision name="tool_pointer_collision">
      <origin xyz="0 0 0.0999" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.012" length="0.036" />
      </geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.0619" rpy="0 0 0" />
      <mass value="0.35" />
      <inertia ixx="0.000138512055" ixy="9.11456225e-08" ixz="-4.85034742e-08" iyy="0.000130535115" iyz="3.77999035e-07" izz="0.000178125685" />
    </inertial>
    <visual name="wrist3_visual_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist3_0.obj" />
      </geometry>
      <material>
        <color rgba="0.411645154 0.411645154 0.411645154 1" />
      </material>
    </visual>
    <visual name="wrist3_visual_1">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/visual/wrist3_1.obj" />
      </geometry>
      <material>
        <color rgba="0.61576193 0.61576193 0.61576193 1" />
      </material>
    </visual>
    <collision name="wrist3_collision_0">
      <geometry>
        <mesh filename="package://fml_drake_models/meshes/ur3/collision/wrist3_0.obj">
          <drake:declare_convex />
        </mesh>
      </geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link" />
    <child link="shoulder_link" />
    <origin xyz="0 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.14" />
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link" />
    <child link="upper_arm_link" />
    <origin xyz="0 0 0.1519" rpy="1.5707963267948966 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.14" />
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link" />
    <child link="forearm_link" />
    <origin xyz="-0.24365 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.14" />
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link" />
    <child link="wrist_1_link" />
    <origin xyz="-0.21325 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28" />
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link" />
    <child link="wrist_2_link" />
    <origin xyz="0 0 0.11235" rpy="1.5707963267948966 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28" />
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link" />
    <child link="wrist_3_link" />
    <origin xyz="0 0 0.08535" rpy="-1.5707963267948966 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="12" velocity="6.28" />
  </joint>
  <link name="tool0" />
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link" />
    <child link="tool0" />
    <origin xyz="0 0 0.0819" rpy="0 0 0" />
  </joint>
  <link name="tool_tip" />
  <joint name="tool_tip_joint" type="fixed">
    <parent link="tool0" />
    <child link="tool_tip" />
    <origin xyz="0 0 0.04" rpy="0 0 0" />
  </joint>
  <transmission type="SimpleTransmission">
    <joint name="shoulder_pan_joint" />
    <actuator name="shoulder_pan_joint_motor" />
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="shoulder_lift_joint" />
    <actuator name="shoulder_lift_joint_motor" />
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="elbow_joint" />
    <actuator name="elbow_joint_motor" />
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_1_joint" />
    <actuator name="wrist_1_joint_motor" />
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_2_joint" />
    <actuator name="wrist_2_joint_motor" />
  </transmission>
  <transmission type="SimpleTransmission">
    <joint name="wrist_3_joint" />
    <actuator name="wrist_3_joint_motor" />
  </transmission>
</robot>
