<?xml version="1.0"?>
<!-- Both arms in one URDF, as bimanual robots ship: the paper's arm twice on a chest that a waist
     joint turns, a prismatic finger on each arm's link 6, no transmissions. Each arm is given by its
     base and end-effector frames (task.yaml); the waist and the fingers are held. -->
<robot name="both">
  <link name="base"/>
  <link name="chest"><inertial><mass value="10"/><inertia ixx="0.5" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/></inertial></link>
  <joint name="waist" type="revolute"><parent link="base"/><child link="chest"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="200"/></joint>
<link name="left_link0">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
  <link name="left_link1">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="4.18"/><inertia ixx="0.0463" ixy="0" ixz="0" iyy="0.0406" iyz="0" izz="0.0303"/></inertial>
    <visual name="left_link1_visual"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="left_link1_capsule"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry></collision>
  </link>
  <link name="left_link2">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.29"/><inertia ixx="0.0392" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0247"/></inertial>
  </link>
  <link name="left_link3">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="7.67"/><inertia ixx="0.0654" ixy="0" ixz="0" iyy="0.0634" iyz="0" izz="0.0352"/></inertial>
    <visual name="left_link3_visual"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="left_link3_capsule"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry></collision>
  </link>
  <link name="left_link4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.29"/><inertia ixx="0.0392" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0247"/></inertial>
  </link>
  <link name="left_link5">
    <inertial><origin xyz="0.125 0 0" rpy="0 0 0"/><mass value="7.67"/><inertia ixx="0.0654" ixy="0" ixz="0" iyy="0.0634" iyz="0" izz="0.0352"/></inertial>
    <visual name="left_link5_visual"><origin xyz="0.125 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.25"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="left_link5_capsule"><origin xyz="0.125 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.25"/></geometry></collision>
  </link>
  <link name="left_link6">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    <visual name="left_link6_visual"><origin xyz="0.05 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.1"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="left_link6_capsule"><origin xyz="0.05 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.1"/></geometry></collision>
  </link>
  <joint name="left_joint1" type="revolute">
    <parent link="left_link0"/><child link="left_link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="300"/>
  </joint>
    <joint name="left_joint2" type="revolute">
    <parent link="left_link1"/><child link="left_link2"/>
    <origin xyz="0.3 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="300"/>
  </joint>
    <joint name="left_joint3" type="revolute">
    <parent link="left_link2"/><child link="left_link3"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="200"/>
  </joint>
    <joint name="left_joint4" type="revolute">
    <parent link="left_link3"/><child link="left_link4"/>
    <origin xyz="0.3 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="200"/>
  </joint>
    <joint name="left_joint5" type="revolute">
    <parent link="left_link4"/><child link="left_link5"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="100"/>
  </joint>
    <joint name="left_joint6" type="revolute">
    <parent link="left_link5"/><child link="left_link6"/>
    <origin xyz="0.25 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="100"/>
  </joint>
    <link name="left_link7">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
  <joint name="left_tool" type="fixed">
    <parent link="left_link6"/><child link="left_link7"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="left_mount" type="fixed"><parent link="chest"/><child link="left_link0"/><origin xyz="0.0 0.3 0.0" rpy="0 0 1.5707963267948966"/></joint>
  <link name="left_finger"><inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="left_finger_joint" type="prismatic"><parent link="left_link6"/><child link="left_finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" velocity="0.1" effort="20"/></joint>
<link name="right_link0">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.1"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
  <link name="right_link1">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="4.18"/><inertia ixx="0.0463" ixy="0" ixz="0" iyy="0.0406" iyz="0" izz="0.0303"/></inertial>
    <visual name="right_link1_visual"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="right_link1_capsule"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry></collision>
  </link>
  <link name="right_link2">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.29"/><inertia ixx="0.0392" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0247"/></inertial>
  </link>
  <link name="right_link3">
    <inertial><origin xyz="0.15 0 0" rpy="0 0 0"/><mass value="7.67"/><inertia ixx="0.0654" ixy="0" ixz="0" iyy="0.0634" iyz="0" izz="0.0352"/></inertial>
    <visual name="right_link3_visual"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="right_link3_capsule"><origin xyz="0.15 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.3"/></geometry></collision>
  </link>
  <link name="right_link4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="3.29"/><inertia ixx="0.0392" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0247"/></inertial>
  </link>
  <link name="right_link5">
    <inertial><origin xyz="0.125 0 0" rpy="0 0 0"/><mass value="7.67"/><inertia ixx="0.0654" ixy="0" ixz="0" iyy="0.0634" iyz="0" izz="0.0352"/></inertial>
    <visual name="right_link5_visual"><origin xyz="0.125 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.25"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="right_link5_capsule"><origin xyz="0.125 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.25"/></geometry></collision>
  </link>
  <link name="right_link6">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.004"/></inertial>
    <visual name="right_link6_visual"><origin xyz="0.05 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.1"/></geometry><material name="arm"><color rgba="0.85 0.45 0.15 1"/></material></visual>
    <collision name="right_link6_capsule"><origin xyz="0.05 0 0" rpy="0 1.57079632679 0"/><geometry><capsule radius="0.05" length="0.1"/></geometry></collision>
  </link>
  <joint name="right_joint1" type="revolute">
    <parent link="right_link0"/><child link="right_link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="300"/>
  </joint>
    <joint name="right_joint2" type="revolute">
    <parent link="right_link1"/><child link="right_link2"/>
    <origin xyz="0.3 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="300"/>
  </joint>
    <joint name="right_joint3" type="revolute">
    <parent link="right_link2"/><child link="right_link3"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="200"/>
  </joint>
    <joint name="right_joint4" type="revolute">
    <parent link="right_link3"/><child link="right_link4"/>
    <origin xyz="0.3 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="200"/>
  </joint>
    <joint name="right_joint5" type="revolute">
    <parent link="right_link4"/><child link="right_link5"/>
    <origin xyz="0 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="100"/>
  </joint>
    <joint name="right_joint6" type="revolute">
    <parent link="right_link5"/><child link="right_link6"/>
    <origin xyz="0.25 0 0" rpy="-1.57079632679 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="2" effort="100"/>
  </joint>
    <link name="right_link7">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.01"/><inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/></inertial>
  </link>
  <joint name="right_tool" type="fixed">
    <parent link="right_link6"/><child link="right_link7"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="right_mount" type="fixed"><parent link="chest"/><child link="right_link0"/><origin xyz="0.0 -0.3 0.0" rpy="0 0 -1.5707963267948966"/></joint>
  <link name="right_finger"><inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
  <joint name="right_finger_joint" type="prismatic"><parent link="right_link6"/><child link="right_finger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" velocity="0.1" effort="20"/></joint>
</robot>
