<?xml version="1.0"?>
<!-- A made-up arm for redopt's URDF tests: joint axes x, -y, oblique and not unit (0 0 2), rotated
     joint origins, a prismatic joint, a continuous joint, a fixed joint in the middle and a fixed
     tool; collision boxes, cylinders, spheres and a mesh. -->
<robot name="skew_arm">
  <link name="world"/>
  <link name="base">
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0.3"/>
      <geometry><box size="0.2 0.16 0.1"/></geometry>
    </collision>
  </link>
  <joint name="mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 -0.2 0.3"/>
  </joint>
  <link name="link1">
    <collision>
      <origin xyz="0 0 0.1"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
    </collision>
    <collision>
      <!-- inside the cylinder's capsule: dropped -->
      <origin xyz="0 0 0.2"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" velocity="1.5" effort="10"/>
  </joint>
  <link name="link2">
    <collision>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3"/></geometry>
    </collision>
    <collision>
      <!-- off the cylinder: a zero-length capsule -->
      <origin xyz="0 0.1 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2" rpy="0.3 -0.2 0.1"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" velocity="2" effort="10"/>
  </joint>
  <link name="link3">
    <collision>
      <origin xyz="0.15 0 0" rpy="0 0 0.2"/>
      <geometry><box size="0.3 0.06 0.05"/></geometry>
    </collision>
  </link>
  <joint name="j3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0.5"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.25" velocity="0.5" effort="100"/>
  </joint>
  <link name="link3_ext">
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.03" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="elbow_mount" type="fixed">
    <parent link="link3"/>
    <child link="link3_ext"/>
    <origin xyz="0 -0.05 0.05" rpy="-0.4 0.25 0"/>
  </joint>
  <link name="link4">
    <collision>
      <origin xyz="0 0 0.05" rpy="0.1 0 0"/>
      <geometry><mesh filename="package://skew_arm/meshes/tool.obj" scale="0.5 0.5 1"/></geometry>
    </collision>
  </link>
  <joint name="j4" type="revolute">
    <parent link="link3_ext"/>
    <child link="link4"/>
    <origin xyz="0 0 0.1" rpy="0.2 0.1 -0.3"/>
    <axis xyz="0.48 0.6 0.64"/>
    <limit lower="-2" upper="2" velocity="2.5" effort="10"/>
  </joint>
  <link name="link5">
    <collision>
      <origin xyz="0 0.075 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.15"/></geometry>
    </collision>
  </link>
  <joint name="j5" type="continuous">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0.15 0"/>
    <axis xyz="0 -1 0"/>
    <limit velocity="3" effort="5"/>
  </joint>
  <link name="link6">
    <collision>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.025" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.1 0 0.05" rpy="1.2 0 0.7"/>
    <axis xyz="0 0 2"/>
    <limit lower="-3" upper="3" velocity="3" effort="5"/>
  </joint>
  <link name="tool">
    <collision>
      <origin xyz="0.04 0 0.02"/>
      <geometry><sphere radius="0.02"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link6"/>
    <child link="tool"/>
    <origin xyz="0 0.02 0.12" rpy="0 0.3 0"/>
  </joint>
</robot>
