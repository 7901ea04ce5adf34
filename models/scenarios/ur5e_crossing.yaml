# A UR5e pair must pass each other: the straight joint path to the goals collides.
# The benchmark's crossing task 0 of seed 0 on the ur5e_pair (`bench --robot ur5e_pair`), rounded;
# start clearance 0.425 m. Goals are in the robot frame (= world), the table top at z = 0.
description: ur5e_crossing
robot: ur5e_pair
q0_left: [-0.5387, 2.4320, 2.8901, -0.4732, -2.1925, 5.9915]
q0_right: [-6.1489, 1.9113, 2.9953, 0.3930, -2.7476, 3.4629]
goal_left: [0.1323, -0.0749, 0.4480]
goal_right: [0.1539, 0.2634, 0.2576]
safety_distance: 0.05
duration: 10.0
