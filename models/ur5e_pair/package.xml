<?xml version="1.0"?>
<package format="2">
  <name>ur5e_pair</name>
  <version>0.1.0</version>
  <description>UR5e pair (standard D-H, 6 joints), upright, 0.7 m apart</description>
  <maintainer email="none@example.com">vp-apf-dual-arm</maintainer>
  <license>MIT</license>
</package>
