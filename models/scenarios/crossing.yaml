# The arms must pass each other: the end-effectors swap depths side by side (d = 0.1 m).
# The end-effectors swap depths side by side, 0.08 m apart in y (less than two capsule radii): the
# left one goes from near (x = 0.35) to far (x = 0.75), the right one from far to near, both at
# z = -0.2. Both goal configurations hold together with margin (0.25 m apart at the IK goal
# configuration, 0.27 m at the start), but the straight paths pass too close: the collision-blind
# quintic move collides, and two laws pushing straight at each other can deadlock.
# Start angles: IK of the start points, rounded.
# Goals are in the robot frame R (= world): origin between the shoulders, x forward, y left, z up.
description: crossing
q0_left: [-0.6739, -0.1032, 1.6818, -0.6883, -0.8204, 0.2519]
q0_right: [1.1868, 0.3537, -0.7778, -0.2406, 0.3718, 0.0684]
goal_left: [0.75, 0.04, -0.2]
goal_right: [0.35, -0.04, -0.2]
safety_distance: 0.1
control_period: 0.005
duration: 10.0
