<?xml version="1.0"?>
<!--
  ViSHaRD10, the 10-DoF hyper-redundant haptic device (master): a RECONSTRUCTION.

  Sources: Table 1 of Stanczyk, Peer, Buss, "Development of a High Performance Haptic Telemanipulation System
  with Dissimilar Kinematics" (link lengths, 24 kg moving parts) and DESIGN.md section 5 (the concrete
  geometry that satisfies the inverse function (4)-(6) exactly). The paper gives no full geometry and no
  inertial data: every mass and inertia below is a plausible estimate, each link a single box or cylinder
  (its <visual>) whose inertia is that of a solid of the link's mass. Mass and size are not the real device's.

  Geometry (all joint frames parallel to the base frame at q = 0):
    q1..q5  axes z; joint 1 at the base origin; links 1-4 along x, l1 = l2 = l3 = l4 = 0.25 m (SCARA).
    q6..q8  axes y; joint 6 at (0, l5h, -l5v) in body 5, l5h = 0.47 m, l5v = 0.71 m;
            links 6 and 7 along z, l6 = l7 = 0.212 m.
    q9      axis x at (0, -l8, 0) in body 8, l8 = 0.47 m = l5h: the handle centre P lies on the axis of q5.
    q10     axis z at the same point (gimbal with arm radii l9 = l10 = 0.15 m).
    handle  fixed frame at the q10 body origin: the handle centre P.
    jr3     fixed frame of the JR3 force-torque sensor, at P too (its measurement reference point is set to
            the handle centre); the sensor body sits on top of the grip.
  Then P = (x, y, z - l5v) with (4)-(6), and R_handle = Rz(q5*) Ry(q8*) Rx(q9) Rz(q10).
  The SCARA links are drawn in one plane for simplicity (the real ones are stacked); the dynamics about the
  vertical axes do not depend on that.
  Joint limits, efforts [N m] and velocities [rad/s] are those of config/master.toml.
-->
<robot name="vishard10">
  <link name="base_link"/>

  <!-- SCARA link 1 (carries the motor of q2) -->
  <link name="link1">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.006833333333" ixy="0" ixz="0" iyy="0.02870833333" iyz="0" izz="0.03020833333"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.1 0.08"/></geometry>
    </visual>
  </link>

  <joint name="q1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="1.2" upper="5.1" effort="90" velocity="3"/>
  </joint>

  <!-- SCARA link 2 (motor of q3) -->
  <link name="link2">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.004875" ixy="0" ixz="0" iyy="0.025275" iyz="0" izz="0.026475"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.09 0.07"/></geometry>
    </visual>
  </link>

  <joint name="q2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.1" upper="-0.2" effort="90" velocity="3"/>
  </joint>

  <!-- SCARA link 3 (motor of q4) -->
  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.002916666667" ixy="0" ixz="0" iyy="0.01927916667" iyz="0" izz="0.02009583333"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.08 0.06"/></geometry>
    </visual>
  </link>

  <joint name="q3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="5.1" effort="60" velocity="3"/>
  </joint>

  <!-- SCARA link 4 (motor of q5) -->
  <link name="link4">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.00185" ixy="0" ixz="0" iyy="0.01625" iyz="0" izz="0.01685"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.07 0.05"/></geometry>
    </visual>
  </link>

  <joint name="q4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.1" upper="-0.2" effort="60" velocity="3"/>
  </joint>

  <!-- body 5, horizontal arm l5h along y (motor of q6) -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0.235 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.03788333333" ixy="0" ixz="0" iyy="0.002133333333" iyz="0" izz="0.03788333333"/>
    </inertial>
    <visual>
      <origin xyz="0 0.235 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.47 0.08"/></geometry>
    </visual>
  </link>

  <joint name="q5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-9.5" upper="9.5" effort="20" velocity="4"/>
  </joint>

  <!-- body 5, vertical column l5v down to joint 6 -->
  <link name="link5_column">
    <inertial>
      <origin xyz="0 0 -0.355" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.1060208333" ixy="0" ixz="0" iyy="0.1060208333" iyz="0" izz="0.002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.355" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.71"/></geometry>
    </visual>
  </link>

  <joint name="link5_column_joint" type="fixed">
    <parent link="link5"/>
    <child link="link5_column"/>
    <origin xyz="0 0.47 0" rpy="0 0 0"/>
  </joint>

  <!-- link 6 along z (motor of q7) -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.106" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.0048544" ixy="0" ixz="0" iyy="0.0048544" iyz="0" izz="0.00072"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.106" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 0.212"/></geometry>
    </visual>
  </link>

  <joint name="q6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0.47 -0.71" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="-0.25" effort="90" velocity="3"/>
  </joint>

  <!-- link 7 along z (motor of q8) -->
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.106" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.003953666667" ixy="0" ixz="0" iyy="0.003953666667" iyz="0" izz="0.0004166666667"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.106" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.212"/></geometry>
    </visual>
  </link>

  <joint name="q7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.212" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.5" upper="5.8" effort="90" velocity="3"/>
  </joint>

  <!-- body 8, arm l8 along -y back to the axis of q5 -->
  <link name="link8">
    <inertial>
      <origin xyz="0 -0.235 0" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.01303166667" ixy="0" ixz="0" iyy="0.0002916666667" iyz="0" izz="0.01303166667"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.235 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.47 0.05"/></geometry>
    </visual>
  </link>

  <joint name="q8" type="revolute">
    <parent link="link7"/>
    <child link="link8"/>
    <origin xyz="0 0 0.212" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.3" upper="6.3" effort="20" velocity="4"/>
  </joint>

  <!-- gimbal arm l9 (light), from P up to the bearing of q10 -->
  <link name="link9">
    <inertial>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00039" ixy="0" ixz="0" iyy="0.00039" iyz="0" izz="3e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.15"/></geometry>
    </visual>
  </link>

  <joint name="q9" type="revolute">
    <parent link="link8"/>
    <child link="link9"/>
    <origin xyz="0 -0.47 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/>
  </joint>

  <!-- gimbal arm l10: the handle grip, centred on P -->
  <link name="link10">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000395" ixy="0" ixz="0" iyy="0.000395" iyz="0" izz="4e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.15"/></geometry>
    </visual>
  </link>

  <joint name="q10" type="revolute">
    <parent link="link9"/>
    <child link="link10"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-9.5" upper="9.5" effort="10" velocity="5"/>
  </joint>

  <!-- the handle centre P -->
  <link name="handle"/>

  <joint name="handle_joint" type="fixed">
    <parent link="link10"/>
    <child link="handle"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- JR3 sensor body on top of the grip; the frame itself is at P -->
  <link name="jr3">
    <inertial>
      <origin xyz="0 0 0.0925" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="9.072916667e-05" ixy="0" ixz="0" iyy="9.072916667e-05" iyz="0" izz="0.000140625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0375" length="0.035"/></geometry>
    </visual>
  </link>

  <joint name="jr3_joint" type="fixed">
    <parent link="link10"/>
    <child link="jr3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
