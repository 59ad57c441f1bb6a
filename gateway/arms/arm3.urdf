<?xml version="1.0"?>
<!-- canjoint's example arm: a turret that turns about the vertical (no gravity torque), a
     shoulder and an elbow that lift against gravity, and a tool flange welded to the forearm.
     At q = 0 the upper arm and forearm point along +x, level with the ground. Masses and
     inertias are those of aluminium tubes with the motors at the joints. -->
<robot name="canjoint_arm3">
  <link name="base"/>

  <link name="turret">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="1.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.003"/>
    </inertial>
  </link>
  <joint name="base_yaw" type="revolute">
    <origin xyz="0 0 0.05"/>
    <parent link="base"/>
    <child link="turret"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="40" velocity="4"/>
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0.15 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.010" iyz="0" izz="0.010"/>
    </inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <origin xyz="0 0 0.1"/>
    <parent link="turret"/>
    <child link="upper_arm"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.6" upper="1.6" effort="40" velocity="4"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.12 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <origin xyz="0.3 0 0"/>
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="4"/>
  </joint>

  <link name="tool">
    <inertial>
      <origin xyz="0.02 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
  <joint name="tool_flange" type="fixed">
    <origin xyz="0.25 0 0"/>
    <parent link="forearm"/>
    <child link="tool"/>
  </joint>
</robot>
