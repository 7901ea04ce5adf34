# Both arms in one file (both_arms.urdf): each arm from its base to its end-effector frame; the
# waist and the fingers are held by their PIDs. A free task, d = 0.1 m.
description: one_file_pair
robot: both_arms.dmd.yaml
left_model: both
right_model: both
left_base_frame: left_link0
right_base_frame: right_link0
left_ee_frame: left_link7
right_ee_frame: right_link7
q0_left: [0, 0, 0, 0, 0, 0]
q0_right: [0, 0, 0, 0, 0, 0]
goal_left: [0.5, 0.35, -0.3]
goal_right: [0.5, -0.35, -0.3]
safety_distance: 0.1
duration: 4.0
