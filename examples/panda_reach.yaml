# yaml-language-server: $schema=../schemas/treespec.schema.json
# A Panda reaches a target with its hand while every link keeps clear of a ball
# (one collision leaf over the spheres fitted to its collision meshes,
# bodies/panda.yaml), inside its joint limits, with a weak posture leaf holding
# the null space. The target and the ball's position are runtime parameters.
treespec: 1
name: panda_reach
include: [bodies/panda.yaml]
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
scene:
  ball: {type: sphere, radius: 0.06, position: $obstacle}
root: {regularization: 0.02}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
leaves:
  reach:   {node: hand, type: attractor, goal: $target, gain: 2.0, max_speed: 0.4, metric: 10.0}
  avoid:   {type: collision, bodies: all, obstacles: [ball], cutoff: 0.04, gain: 1.0e-3}
  limits:  {node: root, type: joint_limits, margin: 0.05, cutoff: 0.3}
  posture: {node: root, type: posture, rest: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785], metric: 0.02}
