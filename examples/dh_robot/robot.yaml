# A robot file to start from: two 6-joint arms from a standard D-H table, facing each other across a
# table (the right arm's base turned by 180 degrees). Round numbers, no real robot: replace the table,
# limits, masses and radii by your robot's. Schema: docs/robots.md.
description: example pair (standard D-H, 6 joints), facing each other 1.0 m apart
source: none (an example)
arm:
  convention: standard
  dh:  # [a, alpha, d] or [a, alpha, d, theta] per joint
    - [0.0, 1.5707963267948966, 0.3]
    - [0.4, 0.0, 0.0]
    - [0.05, 1.5707963267948966, 0.0]
    - [0.0, -1.5707963267948966, 0.35]
    - [0.0, 1.5707963267948966, 0.0]
    - [0.0, 0.0, 0.1]
  tool: [0.0, 0.0, 0.05]
  position_lower: [-3.0, -2.0, -2.5, -3.0, -2.0, -3.0]
  position_upper: [3.0, 2.0, 2.5, 3.0, 2.0, 3.0]
  velocity: [2.0, 2.0, 2.0, 3.0, 3.0, 3.0]
  effort: [150.0, 150.0, 80.0, 30.0, 30.0, 20.0]
  mass: [4.0, 6.0, 3.0, 2.0, 1.0, 0.5]
  radius: [0.06, 0.05, 0.05, 0.045, 0.04, 0.04]
left_base: {translation: [-0.5, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}
right_base: {translation: [0.5, 0.0, 0.0], rpy_deg: [0.0, 0.0, 180.0]}
torso: {size: [1.4, 0.6, 0.05], center: [0.0, 0.0, -0.025], mass: 30.0}
