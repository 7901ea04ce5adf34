# Two Universal Robots UR5e arms, upright on a table, 0.7 m apart, facing forward (+x).
description: UR5e pair (standard D-H, 6 joints), upright, 0.7 m apart
source: >-
  Universal Robots, "DH parameters for calculations of kinematics and dynamics" (UR5e row: a, d, alpha;
  link masses); joint limits of UR's ur_description (config/ur5e/joint_limits.yaml: position ±2π,
  velocity π rad/s, effort 150 N m for joints 1-3 and 28 N m for joints 4-6). Capsule radii: our
  estimates, rounded up, of the outer diameters of the links (base and shoulder housings 0.15 m,
  upper arm 0.12 m, forearm and wrists 0.09 m).
arm:
  convention: standard
  dh:  # [a, alpha, d] per joint
    - [0.0, 1.5707963267948966, 0.1625]
    - [-0.425, 0.0, 0.0]
    - [-0.3922, 0.0, 0.0]
    - [0.0, 1.5707963267948966, 0.1333]
    - [0.0, -1.5707963267948966, 0.0997]
    - [0.0, 0.0, 0.0996]
  tool: [0.0, 0.0, 0.05]  # a short tool on the flange
  position_lower: [-6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586, -6.283185307179586]
  position_upper: [6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586, 6.283185307179586]
  velocity: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
  effort: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
  mass: [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
  radius: [0.075, 0.06, 0.045, 0.045, 0.045, 0.045]
left_base: {translation: [0.0, 0.35, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
right_base: {translation: [0.0, -0.35, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
torso: {size: [0.5, 1.2, 0.05], center: [0.0, 0.0, -0.025], mass: 30.0}  # the table top
