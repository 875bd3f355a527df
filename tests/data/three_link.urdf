<?xml version="1.0"?>
<robot name="three_link">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.15" rpy="0.3 0 0"/><mass value="0.8"/>
      <inertia ixx="0.006" ixy="0.0001" ixz="0" iyy="0.005" iyz="0.0002" izz="0.0012"/></inertial>
  </link>
  <link name="l2">
    <inertial><origin xyz="0 0 0.12"/><mass value="0.5"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.0005"/></inertial>
  </link>
  <link name="marker"/>
  <link name="l3">
    <inertial><origin xyz="0 0.01 0.1"/><mass value="0.3"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0002"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="5" velocity="10"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.02 0 0.3" rpy="0.4 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-3" upper="3" effort="3" velocity="10"/>
  </joint>
  <joint name="j2_marker" type="fixed">
    <parent link="l2"/><child link="marker"/><origin xyz="0 0 0.25"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="marker"/><child link="l3"/>
    <origin xyz="0.01 0 0" rpy="3.14159265358979 0 0"/><axis xyz="1 0 0"/>
    <dynamics damping="0.01" friction="0.05"/>
  </joint>
</robot>
