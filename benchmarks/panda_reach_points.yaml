# yaml-language-server: $schema=../schemas/treespec.schema.json
# The benchmarks' Panda: a reach with three control points (the hand and both finger
# tips) kept clear of a sphere by point barriers, joint limits and a weak posture leaf.
# It was examples/panda_reach.yaml until issue 31 (its barriers guard only those three
# points, so its rollout drives panda_link7's mesh into the sphere); the call, check,
# compile, export and collision benchmarks keep measuring it, so their numbers stay
# comparable with those recorded before.
treespec: 1
name: panda_reach
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
           panda_joint5, panda_joint6, panda_joint7]
  locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
  # what libfranka's joint velocity interface accepts (velocity: the URDF's, 2.175 and
  # 2.61 rad/s); the policy stays within the velocity, treespec sim's step within all three
  limits:
    acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]
    jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
parameters:
  target: [0.45, 0.4, 0.3]
  obstacle: [0.5, 0.2, 0.36]
  obstacle_radius: 0.06
root: {regularization: 0.02}
nodes:
  hand:       {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
  left_tip:   {parent: root, map: {type: frame_point, frame: panda_leftfinger, offset: [0, 0, 0.05]}}
  right_tip:  {parent: root, map: {type: frame_point, frame: panda_rightfinger, offset: [0, 0, 0.05]}}
  hand_clear:  {parent: hand, map: {type: sphere_distance, center: $obstacle, radius: $obstacle_radius}}
  left_clear:  {parent: left_tip, map: {type: sphere_distance, center: $obstacle, radius: $obstacle_radius}}
  right_clear: {parent: right_tip, map: {type: sphere_distance, center: $obstacle, radius: $obstacle_radius}}
leaves:
  reach:       {node: hand, type: attractor, goal: $target, gain: 2.0, max_speed: 0.4, metric: 10.0}
  avoid_hand:  {node: hand_clear, type: obstacle, gain: 1.0e-3, cutoff: 0.12}
  avoid_left:  {node: left_clear, type: obstacle, gain: 1.0e-3, cutoff: 0.12}
  avoid_right: {node: right_clear, type: obstacle, gain: 1.0e-3, cutoff: 0.12}
  limits:      {node: root, type: joint_limits, margin: 0.05, cutoff: 0.3}
  posture:     {node: root, type: posture, rest: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785], metric: 0.02}
