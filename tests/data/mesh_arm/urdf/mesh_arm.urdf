<?xml version="1.0"?>
<!-- A made-up 4-joint arm with visual geometry, for redopt's URDF and viewer tests: OBJ meshes
     (package:// and relative names, scaled; one with a material of its own), primitives, a
     named and an inline URDF material, a visual on a fixed link (the hand) and a visual origin. -->
<robot name="mesh_arm">
  <material name="dark"><color rgba="0.25 0.25 0.3 1"/></material>
  <link name="world"/>
  <link name="base">
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><box size="0.16 0.16 0.1"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>
  <link name="link1">
    <visual>
      <geometry><mesh filename="package://mesh_arm/meshes/prism.obj" scale="1 1 0.3"/></geometry>
      <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.15"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="1.5" effort="10"/>
  </joint>
  <link name="link2">
    <visual>
      <geometry><mesh filename="../meshes/prism.obj" scale="1 1 0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.15"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="10"/>
  </joint>
  <link name="link3">
    <visual>
      <geometry><mesh filename="package://mesh_arm/meshes/prism_blue.obj" scale="0.8 0.8 0.25"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.125"/>
      <geometry><cylinder radius="0.04" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="2" effort="10"/>
  </joint>
  <link name="link4">
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.03" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.03" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.25"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" velocity="2" effort="10"/>
  </joint>
  <link name="hand">
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0.5"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="white"><color rgba="0.9 0.9 0.9 1"/></material>
    </visual>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="link4"/>
    <child link="hand"/>
    <origin xyz="0 0 0.1" rpy="0.3 0 0"/>
  </joint>
</robot>
