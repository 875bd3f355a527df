<?xml version="1.0"?>
<robot name="cartpole">
  <link name="world"/>
  <link name="rail"><visual><geometry><box size="2 0.02 0.02"/></geometry></visual></link>
  <joint name="rail_fixed" type="fixed">
    <parent link="world"/><child link="rail"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
  </joint>
  <link name="cart">
    <inertial><origin xyz="0 0 0.01"/><mass value="1.2"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial>
    <visual><geometry><box size="0.2 0.1 0.05"/></geometry></visual>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="rail"/><child link="cart"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="20" velocity="5"/>
    <dynamics damping="0.3"/>
  </joint>
  <link name="pole">
    <inertial><origin xyz="0 0 -0.25"/><mass value="0.2"/>
      <inertia ixx="0.0042" ixy="0" ixz="0" iyy="0.0042" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="cart"/><child link="pole"/>
    <origin xyz="0 0.05 0"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.002"/>
  </joint>
  <link name="tip">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <joint name="tip_fixed" type="fixed">
    <parent link="pole"/><child link="tip"/>
    <origin xyz="0 0 -0.5"/>
  </joint>
  <transmission name="t_slider">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="slider"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m_slider"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
