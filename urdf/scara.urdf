<?xml version="1.0"?>
<!--
  The flexible-joint SCARA of the paper (IBM 7545, Table 1; config/robot.yaml holds the
  values the nodes use, test/test_launch_and_urdf.py checks this file against it).
  Planar: both joints turn about z of base_link. Link lengths and masses are Table 1's,
  centres of mass at com_distances_m along each link; the inertias are those of a thin
  rod of the link's mass (Table 1 gives none). The spindle (1.34 kg) sits at the end of
  link 2. The joint elasticity (K, gear ratios) is not a URDF notion: see robot.yaml.
  Joint limits: Table 1 gives none; +-pi (the model has no stops), velocity 5 rad/s
  (the observer's speed bound M_s), effort 0 (not modelled). tool0 is the tool centre
  point at the end of link 2 (docs/interfaces.md, "The tool frame").
-->
<robot name="scara">
  <link name="base_link"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="5.0" effort="0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.153 0 0" rpy="0 0 0"/>
      <mass value="12.70"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.16933" iyz="0" izz="0.16933"/>
    </inertial>
    <visual>
      <origin xyz="0.20 0 0" rpy="0 1.5708 0"/>
      <geometry><box size="0.05 0.05 0.40"/></geometry>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="5.0" effort="0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.084 0 0" rpy="0 0 0"/>
      <mass value="4.35"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.02266" iyz="0" izz="0.02266"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 1.5708 0"/>
      <geometry><box size="0.04 0.04 0.25"/></geometry>
    </visual>
  </link>

  <joint name="spindle_mount" type="fixed">
    <parent link="link2"/>
    <child link="spindle"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <link name="spindle">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.34"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>

  <joint name="tool0_joint" type="fixed">
    <parent link="spindle"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
