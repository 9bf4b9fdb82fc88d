<?xml version="1.0"?>
<robot name="pa10">
  <link name="base_link">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="S1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.089232776" upper="3.089232776" effort="100" velocity="1.000000000"/>
  </joint>
  <link name="link1">
    <visual><origin xyz="0 0 0.158500" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.317000"/></geometry></visual>
    <collision><origin xyz="0 0 0.158500" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.317000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="S2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.317000" rpy="-1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.640609497" upper="1.640609497" effort="100" velocity="1.000000000"/>
  </joint>
  <link name="link2">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="S3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.000000" rpy="1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.036872898" upper="3.036872898" effort="100" velocity="2.000000000"/>
  </joint>
  <link name="link3">
    <visual><origin xyz="0 0 0.225000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.450000"/></geometry></visual>
    <collision><origin xyz="0 0 0.225000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.450000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="E1" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.450000" rpy="1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.391101075" upper="2.391101075" effort="100" velocity="2.000000000"/>
  </joint>
  <link name="link4">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="E2" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.000000" rpy="-1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.450589593" upper="4.450589593" effort="100" velocity="6.283185307"/>
  </joint>
  <link name="link5">
    <visual><origin xyz="0 0 0.240000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.480000"/></geometry></visual>
    <collision><origin xyz="0 0 0.240000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.480000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="W1" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.480000" rpy="-1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.879793266" upper="2.879793266" effort="100" velocity="6.283185307"/>
  </joint>
  <link name="link6">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="W2" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.000000" rpy="1.570796326795 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.450589593" upper="4.450589593" effort="100" velocity="6.283185307"/>
  </joint>
  <link name="link7">
    <visual><origin xyz="0 0 0.035000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.070000"/></geometry></visual>
    <collision><origin xyz="0 0 0.035000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.070000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="flange_joint" type="fixed">
    <parent link="link7"/><child link="flange"/>
    <origin xyz="0 0 0.070000" rpy="0 0 0"/>
  </joint>
  <link name="flange">
    <visual><origin xyz="0 0 0.045000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.090000"/></geometry></visual>
    <collision><origin xyz="0 0 0.045000" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.090000"/></geometry></collision>
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/><child link="tool"/>
    <origin xyz="0 0 0.090000" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <inertial><mass value="1.0"/><origin xyz="0 0 0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
</robot>
