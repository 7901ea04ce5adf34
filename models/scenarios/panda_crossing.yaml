# A Panda pair must pass each other (7 joints): the straight joint path collides.
# The benchmark's crossing task 0 of seed 0 on the panda_pair (`bench --robot panda_pair`), rounded;
# start clearance 0.543 m. Goals are in the robot frame (= world), the table top at z = 0.
description: panda_crossing
robot: panda_pair
q0_left: [-1.9883, 0.3079, -1.1753, -0.9092, -0.1076, 0.5063, -1.0186]
q0_right: [1.4372, -1.5523, 2.0634, -2.7384, 0.7946, 0.4442, -0.3984]
goal_left: [-0.1332, -0.0081, 0.5012]
goal_right: [0.3082, 0.0223, 0.7412]
safety_distance: 0.05
duration: 10.0
