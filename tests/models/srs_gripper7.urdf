<?xml version="1.0"?>
<!--
  Test model: "the new user's arm", a 7-DoF S-R-S arm with a parallel gripper as a public description
  package would ship it (xacro-expanded): plain link origins, no shoulder, elbow, wrist, sensor or tool
  frames, and two movable finger joints besides the seven arm joints. Not any real robot's data.
  Geometry: base to shoulder 0.35 m (arm_joint_1 at 0.15, arm_joint_2 0.20 above it), shoulder to elbow
  0.40 m, elbow to wrist centre 0.39 m, wrist centre to flange 0.08 m; axes z, y, z, y, z, y, z; the axes of
  joints 1-3 meet at the origin of arm_link_2, those of joints 5-7 at the origin of arm_link_6. At the middle
  of every joint range the arm stands straight up (singular: the trap a default home pose falls into).
  Inertias are solid cylinders along each link; masses 14.4 kg for the arm, 0.6 kg for the gripper.
-->
<robot name="srs_gripper7">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="arm_base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="arm_base_link">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.0193" ixy="0" ixz="0" iyy="0.0193" iyz="0" izz="0.0225"/>
    </inertial>
  </link>
  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.0156633" ixy="0" ixz="0" iyy="0.0156633" iyz="0" izz="0.00666"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="3.1"/>
      <inertia ixx="0.0131233" ixy="0" ixz="0" iyy="0.0131233" iyz="0" izz="0.00558"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="arm_link_3">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.0106329" ixy="0" ixz="0" iyy="0.0106329" iyz="0" izz="0.0039325"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="arm_link_4">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.00870833" ixy="0" ixz="0" iyy="0.00870833" iyz="0" izz="0.00275"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </visual>
  </link>
  <link name="arm_link_5">
    <inertial>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="0.00492042" ixy="0" ixz="0" iyy="0.00492042" iyz="0" izz="0.0014175"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.19"/></geometry>
    </visual>
  </link>
  <link name="arm_link_6">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.0007" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
    </visual>
  </link>
  <link name="arm_link_7">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000173333" ixy="0" ixz="0" iyy="0.000173333" iyz="0" izz="0.00032"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.02"/></geometry>
    </visual>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="arm_base_link"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="120" velocity="1.6"/>
  </joint>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="120" velocity="1.6"/>
  </joint>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="70" velocity="2.0"/>
  </joint>
  <joint name="arm_joint_4" type="revolute">
    <parent link="arm_link_3"/>
    <child link="arm_link_4"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3" upper="2.3" effort="70" velocity="2.0"/>
  </joint>
  <joint name="arm_joint_5" type="revolute">
    <parent link="arm_link_4"/>
    <child link="arm_link_5"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="20" velocity="2.8"/>
  </joint>
  <joint name="arm_joint_6" type="revolute">
    <parent link="arm_link_5"/>
    <child link="arm_link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="20" velocity="2.8"/>
  </joint>
  <joint name="arm_joint_7" type="revolute">
    <parent link="arm_link_6"/>
    <child link="arm_link_7"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="10" velocity="3.2"/>
  </joint>
  <joint name="arm_flange_joint" type="fixed">
    <parent link="arm_link_7"/>
    <child link="arm_flange"/>
    <origin xyz="0 0 0.02" rpy="0 0 0"/>
  </joint>
  <link name="arm_flange"/>
  <joint name="gripper_mount" type="fixed">
    <parent link="arm_flange"/>
    <child link="gripper_base_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>
  <link name="gripper_base_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.00036" ixy="0" ixz="0" iyy="0.00036" iyz="0" izz="0.00032"/>
    </inertial>
  </link>
  <joint name="gripper_finger_left_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_finger_left"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.1"/>
  </joint>
  <link name="gripper_finger_left">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.2e-05" ixy="0" ixz="0" iyy="2.2e-05" iyz="0" izz="2e-06"/>
    </inertial>
  </link>
  <joint name="gripper_finger_right_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="gripper_finger_right"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="20" velocity="0.1"/>
  </joint>
  <link name="gripper_finger_right">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.2e-05" ixy="0" ixz="0" iyy="2.2e-05" iyz="0" izz="2e-06"/>
    </inertial>
  </link>
</robot>
