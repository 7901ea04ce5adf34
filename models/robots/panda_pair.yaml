# Two Franka Emika Panda arms (7 joints), upright, 0.7 m apart, facing forward (+x).
description: Franka Panda pair (modified D-H, 7 joints), upright, 0.7 m apart
source: >-
  Franka Emika, "Robot and interface specifications" (FCI documentation): the modified (Craig) D-H
  table with the 0.107 m flange, joint position, velocity, acceleration, jerk and torque limits. Link
  masses: the dynamic identification of C. Gaz et al., "Dynamic identification of the Franka Emika
  Panda robot with retrieval of feasible parameters using penalty-based optimization", IEEE RA-L
  4(4), 2019. Capsule radii: our estimates, rounded up, of the outer diameters of the links (0.13 m
  for links 1-4, 0.11 m for link 5, 0.09 m for the wrist).
arm:
  convention: modified
  dh:  # [a_{i-1}, alpha_{i-1}, d_i] per joint
    - [0.0, 0.0, 0.333]
    - [0.0, -1.5707963267948966, 0.0]
    - [0.0, 1.5707963267948966, 0.316]
    - [0.0825, 1.5707963267948966, 0.0]
    - [-0.0825, -1.5707963267948966, 0.384]
    - [0.0, 1.5707963267948966, 0.0]
    - [0.088, 1.5707963267948966, 0.0]
  tool: [0.0, 0.0, 0.107]  # the flange
  position_lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
  position_upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
  velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
  effort: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
  acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
  jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
  mass: [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]
  radius: [0.065, 0.065, 0.065, 0.065, 0.055, 0.045, 0.045]
left_base: {translation: [0.0, 0.35, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
right_base: {translation: [0.0, -0.35, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
torso: {size: [0.5, 1.2, 0.05], center: [0.0, 0.0, -0.025], mass: 30.0}  # the table top
