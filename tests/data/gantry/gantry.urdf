<?xml version="1.0"?>
<!-- A Cartesian gantry for redopt's loop-timing tests: three prismatic joints along x, y and z, so
     the hand is q plus a fixed offset and its Jacobian is the identity (closed forms of the loop). -->
<robot name="gantry">
  <link name="base"/>
  <link name="slide_x">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <link name="slide_y">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <link name="slide_z">
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <joint name="x" type="prismatic">
    <parent link="base"/>
    <child link="slide_x"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" velocity="5" effort="10"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="slide_x"/>
    <child link="slide_y"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" velocity="5" effort="10"/>
  </joint>
  <joint name="z" type="prismatic">
    <parent link="slide_y"/>
    <child link="slide_z"/>
    <origin xyz="0 0 0.5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="5" effort="10"/>
  </joint>
</robot>
