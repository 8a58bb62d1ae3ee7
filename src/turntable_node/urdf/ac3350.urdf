<?xml version="1.0"?>
<!--
  The AC3350 three-axis motion simulator as labtwin models it (labtwin/kinematics.py, Figure 8
  of the paper): l = local level ENU (REP-103: x East, y North, z Up), t0 = table base,
  t3 = outer gimbal (about z), t2 = middle gimbal (about x_t3), t1 = inner gimbal (about z_t2),
  uut = the unit under test (frame_id of /imu/data). Joint names as in /joint_states.
  Every gimbal frame has its origin at the centre of rotation, where the three axes meet.

  The uut_mount origin is identity here; recorder_node writes the scenario's mount
  (uut.mount_rpy_deg, uut.lever_arm_m) into the copy it publishes on /robot_description.

  Visual geometry only, ASSUMED (no drawing of the AC3350 is public): boxes and cylinders of
  the right size order, the centre of rotation 1.0 m above the floor (turntable_node's
  table.center_height_m default), the 0.4 m x 0.4 m free space at the inner gimbal and a
  payload of 16 kg (paper, section 3). No inertial or collision data.
-->
<robot name="ac3350">
  <material name="base_grey"><color rgba="0.35 0.36 0.38 1.0"/></material>
  <material name="outer_blue"><color rgba="0.16 0.40 0.72 1.0"/></material>
  <material name="middle_orange"><color rgba="0.90 0.50 0.12 1.0"/></material>
  <material name="inner_green"><color rgba="0.20 0.62 0.33 1.0"/></material>
  <material name="marker_red"><color rgba="0.85 0.12 0.12 1.0"/></material>
  <material name="uut_yellow"><color rgba="0.95 0.85 0.15 1.0"/></material>

  <link name="l"/>

  <link name="t0">
    <visual>  <!-- foot plate on the floor (z = -1.0 m) -->
      <origin xyz="0 0 -0.925" rpy="0 0 0"/>
      <geometry><box size="1.4 1.0 0.15"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>  <!-- pedestal with the outer axis' bearing -->
      <origin xyz="0 0 -0.69" rpy="0 0 0"/>
      <geometry><cylinder radius="0.25" length="0.32"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <link name="t3">
    <visual>  <!-- yoke cross beam -->
      <origin xyz="0 0 -0.48" rpy="0 0 0"/>
      <geometry><box size="1.2 0.3 0.1"/></geometry>
      <material name="outer_blue"/>
    </visual>
    <visual>  <!-- yoke arm at +x, carrying the middle axis -->
      <origin xyz="0.55 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.1 0.3 0.82"/></geometry>
      <material name="outer_blue"/>
    </visual>
    <visual>  <!-- yoke arm at -x -->
      <origin xyz="-0.55 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.1 0.3 0.82"/></geometry>
      <material name="outer_blue"/>
    </visual>
  </link>

  <link name="t2">
    <visual>  <!-- ring, top bar: carries the inner axis -->
      <origin xyz="0 0 0.32" rpy="0 0 0"/>
      <geometry><box size="0.98 0.12 0.08"/></geometry>
      <material name="middle_orange"/>
    </visual>
    <visual>  <!-- ring, bottom bar -->
      <origin xyz="0 0 -0.32" rpy="0 0 0"/>
      <geometry><box size="0.98 0.12 0.08"/></geometry>
      <material name="middle_orange"/>
    </visual>
    <visual>  <!-- ring, side bar at +x -->
      <origin xyz="0.45 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.12 0.56"/></geometry>
      <material name="middle_orange"/>
    </visual>
    <visual>  <!-- ring, side bar at -x -->
      <origin xyz="-0.45 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.12 0.56"/></geometry>
      <material name="middle_orange"/>
    </visual>
    <visual>  <!-- middle axis stub at +x (a cylinder's axis is z: turned onto x) -->
      <origin xyz="0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.06"/></geometry>
      <material name="middle_orange"/>
    </visual>
    <visual>  <!-- middle axis stub at -x -->
      <origin xyz="-0.5 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.06"/></geometry>
      <material name="middle_orange"/>
    </visual>
  </link>

  <link name="t1">
    <visual>  <!-- mounting plate of the 0.4 m free space -->
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.03"/></geometry>
      <material name="inner_green"/>
    </visual>
    <visual>  <!-- lower shaft into the middle ring -->
      <origin xyz="0 0 -0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.21"/></geometry>
      <material name="inner_green"/>
    </visual>
    <visual>  <!-- upper shaft into the middle ring -->
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="inner_green"/>
    </visual>
    <visual>  <!-- marker on +x_t1: shows the inner axis turning -->
      <origin xyz="0.16 0 -0.035" rpy="0 0 0"/>
      <geometry><box size="0.08 0.03 0.02"/></geometry>
      <material name="marker_red"/>
    </visual>
  </link>

  <link name="uut">
    <visual>  <!-- an IMU of ~1 kg -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.1 0.08"/></geometry>
      <material name="uut_yellow"/>
    </visual>
  </link>

  <joint name="base_mount" type="fixed">
    <parent link="l"/>
    <child link="t0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <joint name="outer" type="continuous">
    <parent link="t0"/>
    <child link="t3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <joint name="middle" type="continuous">
    <parent link="t3"/>
    <child link="t2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
  </joint>

  <joint name="inner" type="continuous">
    <parent link="t2"/>
    <child link="t1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <joint name="uut_mount" type="fixed">
    <parent link="t1"/>
    <child link="uut"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
