<?xml version="1.0"?>
<!-- A 3-DoF stereo camera head (pan, tilt, roll) on the slave side, after the paper's Sec. 5 / Fig. 9.
     The paper gives no geometry or masses: this is a reconstruction of a typical pan-tilt-roll head carrying
     two CCD cameras (~0.25 kg each) 0.12 m apart. Joint axes intersect at the head's centre, so the cameras'
     orientation is Rz(pan) Ry(tilt) Rx(roll) (teleop/controllers/camera_head.py); the cameras look along x. -->
<robot name="camera_head">
  <link name="base"/>
  <joint name="pan" type="revolute">
    <parent link="base"/>
    <child link="pan_link"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" velocity="12.0" effort="20.0"/>
  </joint>
  <link name="pan_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0010"/>
    </inertial>
  </link>
  <joint name="tilt" type="revolute">
    <parent link="pan_link"/>
    <child link="tilt_link"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" velocity="12.0" effort="10.0"/>
  </joint>
  <link name="tilt_link">
    <inertial>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0008"/>
    </inertial>
  </link>
  <joint name="roll" type="revolute">
    <parent link="tilt_link"/>
    <child link="cameras"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.7" upper="0.7" velocity="12.0" effort="5.0"/>
  </joint>
  <!-- the camera bar: two cameras at y = +-0.06 m, centre of mass 1 cm before the roll axis -->
  <link name="cameras">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.0010" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0011"/>
    </inertial>
  </link>
  <joint name="cameras_fixed" type="fixed">
    <parent link="cameras"/>
    <child link="camera_centre"/>
    <origin xyz="0.03 0 0" rpy="0 0 0"/>
  </joint>
  <link name="camera_centre"/>
</robot>
