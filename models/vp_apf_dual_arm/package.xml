<?xml version="1.0"?>
<package format="2">
  <name>vp_apf_dual_arm</name>
  <version>0.1.0</version>
  <description>Dual 6-DOF arm of Zhang et al. (2021), generated from its modified D-H table.</description>
  <maintainer email="none@example.com">vp-apf-dual-arm</maintainer>
  <license>MIT</license>
</package>
