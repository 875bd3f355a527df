<?xml version="1.0"?>
<robot name="furuta">
  <link name="base"/>
  <link name="arm">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.17"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0016"/></inertial>
  </link>
  <link name="pendulum">
    <inertial><origin xyz="0 0 -0.0865" rpy="0 0.2 0"/><mass value="0.03"/>
      <inertia ixx="0.0002" ixy="0" ixz="0.00001" iyy="0.0002" iyz="0" izz="0.00001"/></inertial>
  </link>
  <link name="weight">
    <inertial><origin xyz="0 0.01 -0.02"/><mass value="0.01"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="2e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="motor" type="continuous">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit effort="0.5" velocity="30"/>
  </joint>
  <joint name="pivot" type="revolute">
    <parent link="arm"/><child link="pendulum"/>
    <origin xyz="0.15 0 0.01" rpy="0 0 0.1"/><axis xyz="0.96 0.28 0"/>
    <limit lower="-10" upper="10" effort="0" velocity="30"/>
  </joint>
  <joint name="weight_fixed" type="fixed">
    <parent link="pendulum"/><child link="weight"/>
    <origin xyz="0 0 -0.1" rpy="0.1 0.2 0.3"/>
  </joint>
  <transmission name="t">
    <joint name="motor"/>
    <actuator name="motor_actuator"/>
  </transmission>
</robot>
