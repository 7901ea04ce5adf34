# A UR5e pair's free task: both goals reachable, the straight joint path keeps d.
# The benchmark's free task 0 of seed 0 on the ur5e_pair (`bench --robot ur5e_pair`), rounded;
# start clearance 0.359 m. Goals are in the robot frame (= world), the table top at z = 0.
description: ur5e_free
robot: ur5e_pair
q0_left: [-5.8508, 6.1202, 3.9884, -4.7287, 4.3727, -3.0394]
q0_right: [-3.1757, 3.4258, 3.2341, 4.3474, -4.5660, 3.1113]
goal_left: [0.0282, 0.2038, 0.0225]
goal_right: [0.0571, -0.3691, 0.4261]
safety_distance: 0.05
duration: 10.0
