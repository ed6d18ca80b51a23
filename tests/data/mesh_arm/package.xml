<?xml version="1.0"?>
<!-- The mesh test arm as a ROS package: its meshes (../meshes, package://mesh_arm/...) are its own. -->
<package format="2">
  <name>mesh_arm</name>
  <version>0.0.1</version>
  <description>redopt's test arm with visual meshes</description>
  <maintainer email="redopt@example.invalid">redopt</maintainer>
  <license>MIT</license>
</package>
