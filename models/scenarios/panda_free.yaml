# A Panda pair's free task (7 joints): the straight joint path keeps d.
# The benchmark's free task 1 of seed 0 on the panda_pair (`bench --robot panda_pair`), rounded;
# start clearance 0.130 m. Goals are in the robot frame (= world), the table top at z = 0.
description: panda_free
robot: panda_pair
q0_left: [-1.8102, 1.5952, 2.0094, -2.2665, -1.1565, 3.0866, -1.4227]
q0_right: [0.7412, 1.7155, -0.8048, -2.8635, 0.8325, 0.0112, 2.5438]
goal_left: [-0.2982, -0.1367, 0.7380]
goal_right: [0.0599, -0.2958, 0.7559]
safety_distance: 0.05
duration: 10.0
