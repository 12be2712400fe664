<?xml version="1.0"?>
<!--
  7-DoF anthropomorphic S-R-S slave arm: a RECONSTRUCTION, not the manufacturer's model.
  Sources: Stanczyk, Peer, Buss, "Development of a High Performance Haptic Telemanipulation System with
  Dissimilar Kinematics", Sec. 3 and Sec. 5 (S-R-S structure, mass approx. 13.5 kg, reach shoulder to
  force/torque sensor 0.86 m, JR3 sensor at the flange, screwdriver tool), and DESIGN.md section 5.
  The Denavit-Hartenberg parameters of the real arm (the paper's ref. [15]) were not available; the segment
  lengths, axis pattern, masses and inertias below are plausible choices that meet those figures.

  Kinematics (all joint frames parallel to base_link at q = 0, arm pointing straight up):
    shoulder_1 (z), shoulder_2 (y), shoulder_3 (z): axes intersect at the shoulder centre S
    elbow (y): 0.40 m from S along the upper arm
    wrist_1 (z), wrist_2 (y), wrist_3 (z): axes intersect at the wrist centre W, 0.39 m from the elbow
    jr3: 0.07 m beyond W on the flange axis (S to sensor 0.86 m when stretched)
    tool: tip of a screwdriver / probe, 0.12 m beyond the sensor frame on the flange axis
  Configured frames: shoulder (S, fixed in base_link), elbow (E: the elbow joint's own frame, on the elbow
  axis; a link of the same name would make the name ambiguous, which Pinocchio refuses), wrist (W, fixed in
  the forearm), jr3, tool.
  Singularities inside the joint ranges: shoulder_2 = 0 (axes of shoulder_1 and shoulder_3 aligned),
  wrist_2 = 0 (axes of wrist_1 and wrist_3 aligned); the stretched arm (elbow = 0) is outside the elbow range.

  Mounting: base_link is the top plate of a pedestal standing at the edge of the work table, level with the
  table surface (z = 0), x pointing forward over the table, z up. The shoulder centre S is 0.50 m above it,
  at (0, 0, 0.50) m. With the tool pointing down, the tool tip reaches the table surface for a horizontal
  distance from the shoulder of about 0.1 m to 0.7 m.

  Masses [kg]: shoulder housings 2.6 + 2.2, upper arm 2.8, forearm 2.3, wrist 1.3 + 1.0 + 0.5, JR3 0.45,
  tool 0.35: total 13.5. Inertias are those of solid cylinders along each link (valid by construction).
-->
<robot name="slave_srs7">
  <link name="base_link"/>

  <link name="shoulder_1_link">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.008732" ixy="0" ixz="0" iyy="0.008732" iyz="0" izz="0.00637"/>
    </inertial>
  </link>
  <link name="shoulder_2_link">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.005917" ixy="0" ixz="0" iyy="0.005917" iyz="0" izz="0.004648"/>
    </inertial>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.03945" ixy="0" ixz="0" iyy="0.03945" iyz="0" izz="0.004235"/>
    </inertial>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.03059" ixy="0" ixz="0" iyy="0.03059" iyz="0" izz="0.002875"/>
    </inertial>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.001741" ixy="0" ixz="0" iyy="0.001741" iyz="0" izz="0.001316"/>
    </inertial>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0009333" ixy="0" ixz="0" iyy="0.0009333" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000251" ixy="0" ixz="0" iyy="0.000251" iyz="0" izz="0.0004"/>
    </inertial>
  </link>

  <!-- configured frames -->
  <link name="shoulder"/>
  <link name="wrist"/>
  <link name="jr3">
    <!-- the sensor body lies between the flange face and the sensor frame -->
    <inertial>
      <origin xyz="0 0 -0.0175" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.0003272" ixy="0" ixz="0" iyy="0.0003272" iyz="0" izz="0.0005625"/>
    </inertial>
  </link>
  <link name="tool">
    <!-- screwdriver / probe shaft behind its tip -->
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.0004397" ixy="0" ixz="0" iyy="0.0004397" iyz="0" izz="3.937e-05"/>
    </inertial>
  </link>

  <joint name="shoulder_1" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_1_link"/>
    <origin xyz="0 0 0.50" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="110" velocity="2.0"/>
  </joint>
  <joint name="shoulder_2" type="revolute">
    <parent link="shoulder_1_link"/>
    <child link="shoulder_2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="110" velocity="2.0"/>
  </joint>
  <joint name="shoulder_3" type="revolute">
    <parent link="shoulder_2_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="60" velocity="2.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.05" upper="2.6" effort="60" velocity="2.5"/>
  </joint>
  <joint name="wrist_1" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="15" velocity="3.0"/>
  </joint>
  <joint name="wrist_2" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="15" velocity="3.0"/>
  </joint>
  <joint name="wrist_3" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="8" velocity="3.5"/>
  </joint>

  <joint name="shoulder_frame" type="fixed">
    <parent link="base_link"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0.50" rpy="0 0 0"/>
  </joint>
  <joint name="wrist_frame" type="fixed">
    <parent link="forearm_link"/>
    <child link="wrist"/>
    <origin xyz="0 0 0.39" rpy="0 0 0"/>
  </joint>
  <joint name="jr3_frame" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="jr3"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
  </joint>
  <joint name="tool_frame" type="fixed">
    <parent link="jr3"/>
    <child link="tool"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
</robot>
