# The example D-H pair must pass each other: the benchmark's crossing task 0 of seed 0 on it.
# The benchmark's crossing task 0 of seed 0 on this pair (`bench --robot examples/dh_robot/robot.yaml`), rounded;
# start clearance 0.504 m. Goals are in the robot frame (= world), the table top at z = 0.
description: dh_robot_crossing
robot: robot.yaml
q0_left: [-0.0026, -0.7537, -2.3804, 0.3506, 1.5951, 0.2157]
q0_right: [-0.7270, -1.1536, -1.9245, -0.5957, -1.1060, -1.0536]
goal_left: [-0.3432, 0.2629, 0.3036]
goal_right: [-0.3691, 0.1056, 0.2062]
safety_distance: 0.05
duration: 10.0
