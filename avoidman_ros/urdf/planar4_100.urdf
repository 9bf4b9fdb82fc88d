<?xml version="1.0"?>
<robot name="planar4_100">
  <link name="base_link">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0.000000 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="1.0"/>
  </joint>
  <link name="link1">
    <visual><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></visual>
    <collision><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="1.000000 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="1.0"/>
  </joint>
  <link name="link2">
    <visual><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></visual>
    <collision><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="1.000000 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="1.0"/>
  </joint>
  <link name="link3">
    <visual><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></visual>
    <collision><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="1.000000 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="1.0"/>
  </joint>
  <link name="link4">
    <visual><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></visual>
    <collision><origin xyz="0.500000 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.03" length="1.000000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="link4"/><child link="hand"/>
    <origin xyz="1.000000 0 0" rpy="0 0 0"/>
  </joint>
  <link name="hand">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
</robot>
