# Section 4.1 of Zhang et al. (2021): the two goals collide at the goal point (Figure 6).
# Goals are in the robot frame R (= world): origin between the shoulders, x forward, y left, z up.
description: paper
q0_left: [0, 0, 0, 0, 0, 0]
q0_right: [0, 0, 0, 0, 0, 0]
goal_left: [0.168, -0.0427, -0.354]
goal_right: [0.618, 0.0427, -0.354]
safety_distance: 0.4
control_period: 0.005
duration: 10.0
