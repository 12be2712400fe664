<?xml version="1.0"?>
<!--
  Test model: a 7-DoF arm loosely after a KUKA LBR iiwa (not its real data), used to show that the slave
  kinematics and configuration control work on another robot by configuration alone. It differs from
  teleop/models/slave_srs7.urdf on purpose:
  - axis pattern z, y, z, -y, z, y, z; joint and frame names a1..a7, s_centre, elbow_pt, w_centre, ft_sensor,
    probe_tip;
  - the base is yawed by 0.4 rad on its mounting; joint origins do not coincide with the shoulder and wrist
    centres (a1 and a3 sit on their axes away from S, a5 away from W);
  - the elbow axis is offset 0.015 m from the upper-arm and forearm axes (as in a Barrett WAM), so the arm
    never stretches onto the line S-W exactly and the elbow range includes 0;
  - the shoulder frame hangs on a moving link (a2), not on the base;
  - the probe tip is offset sideways and tilted with respect to the flange;
  - masses: 17.0 kg in total.
  Lengths [m]: base to S 0.36, S to elbow 0.42 (+0.015 offset), elbow to W 0.40, W to sensor 0.126,
  sensor to probe tip 0.15.
-->
<robot name="iiwa_like7">
  <link name="iiwa_base"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0 -0.03 0.12" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.03028" ixy="0" ixz="0" iyy="0.03028" iyz="0" izz="0.009562"/>
    </inertial>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0003 0.059 0.042" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.02249" ixy="0" ixz="0" iyy="0.02249" iyz="0" izz="0.009562"/>
    </inertial>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0.03 0.13" rpy="0 0 0"/>
      <mass value="3.2"/>
      <inertia ixx="0.02792" ixy="0" ixz="0" iyy="0.02792" iyz="0" izz="0.00784"/>
    </inertial>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0 0.067 0.034" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.01691" ixy="0" ixz="0" iyy="0.01691" iyz="0" izz="0.005704"/>
    </inertial>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0001 0.021 0.076" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.01038" ixy="0" ixz="0" iyy="0.01038" iyz="0" izz="0.00306"/>
    </inertial>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0.0006 0.0004" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.003521" ixy="0" ixz="0" iyy="0.003521" iyz="0" izz="0.002723"/>
    </inertial>
  </link>
  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001744" ixy="0" ixz="0" iyy="0.0001744" iyz="0" izz="0.0003037"/>
    </inertial>
  </link>
  <link name="s_centre"/>
  <link name="elbow_pt"/>
  <link name="w_centre"/>
  <link name="ft_sensor">
    <inertial>
      <origin xyz="0 0 -0.0165" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001791" ixy="0" ixz="0" iyy="0.0001791" iyz="0" izz="0.0003037"/>
    </inertial>
  </link>
  <link name="probe_tip">
    <inertial>
      <origin xyz="0 0 -0.075" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00038" ixy="0" ixz="0" iyy="0.00038" iyz="0" izz="1e-05"/>
    </inertial>
  </link>

  <joint name="a1" type="revolute">
    <parent link="iiwa_base"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="176" velocity="1.7"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0.2025" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="176" velocity="1.7"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="110" velocity="1.7"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.015 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" effort="110" velocity="2.2"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="-0.015 0 0.1845" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="110" velocity="2.2"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="40" velocity="3.1"/>
  </joint>
  <joint name="a7" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0 0 0.081" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="40" velocity="3.1"/>
  </joint>

  <joint name="s_centre_mount" type="fixed">
    <parent link="link_2"/>
    <child link="s_centre"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="elbow_pt_mount" type="fixed">
    <parent link="link_4"/>
    <child link="elbow_pt"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="w_centre_mount" type="fixed">
    <parent link="link_6"/>
    <child link="w_centre"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="ft_sensor_mount" type="fixed">
    <parent link="link_7"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <joint name="probe_tip_mount" type="fixed">
    <parent link="ft_sensor"/>
    <child link="probe_tip"/>
    <origin xyz="0.02 0 0.15" rpy="0 0.3 0.2"/>
  </joint>
</robot>
