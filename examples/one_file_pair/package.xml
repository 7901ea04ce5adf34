<?xml version="1.0"?>
<package format="2">
  <name>one_file_pair</name>
  <version>0.1.0</version>
  <description>Both arms in one URDF: an example of vp-apf-dual-arm.</description>
  <maintainer email="none@example.com">vp-apf-dual-arm</maintainer>
  <license>MIT</license>
</package>
