<?xml version="1.0"?>
<!-- A lab acrobot: a passive shoulder bearing on a wall bracket, a geared motor at the elbow.
     Link 1: 0.20 m aluminium bar (0.10 kg) carrying the elbow motor (0.15 kg) at its end;
     link 2: 0.25 m bar (0.08 kg). Both hang along -z at q = 0; the joints turn about y. -->
<robot name="acrobot_lab">
  <link name="world"/>
  <link name="bracket"><visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual></link>
  <joint name="bracket_fixed" type="fixed">
    <parent link="world"/><child link="bracket"/>
    <origin xyz="0 0 0.6" rpy="0 0 0"/>
  </joint>
  <link name="upper">
    <!-- bar and motor together: COM 0.16 m below the shoulder, inertia about the COM -->
    <inertial><origin xyz="0 0 -0.16"/><mass value="0.25"/>
      <inertia ixx="9.4e-4" ixy="0" ixz="0" iyy="9.4e-4" iyz="0" izz="2e-5"/></inertial>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="bracket"/><child link="upper"/>
    <axis xyz="0 1 0"/>
    <dynamics damping="0.0005"/>
  </joint>
  <link name="lower">
    <inertial><origin xyz="0 0 -0.125"/><mass value="0.08"/>
      <inertia ixx="4.17e-4" ixy="0" ixz="0" iyy="4.17e-4" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="lower"/>
    <origin xyz="0 0 -0.2"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.6" velocity="30"/>
    <dynamics damping="0.001"/>
  </joint>
  <transmission name="t_elbow">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m_elbow"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>
