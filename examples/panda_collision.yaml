# yaml-language-server: $schema=../schemas/treespec.schema.json
# A Panda reaches past a shelf while every link keeps off the scene: one
# collision leaf over the spheres `treespec spheres` fitted to its collision
# meshes (bodies/panda.yaml) and four objects, one of each shape. The table's
# position and the pipe's angles are runtime parameters: they move without
# recompiling. The hand is also kept off the upper arm (a self-collision pair).
treespec: 1
name: panda_collision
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
  target: [0.5, 0.15, 0.4]
  table_at: [0.55, 0.0, 0.2]
  pipe_rpy: [1.5708, 0.0, 0.0]
scene:
  table: {type: box, size: [0.4, 0.6, 0.04], position: $table_at}
  ball: {type: sphere, radius: 0.06, position: [0.35, -0.35, 0.55]}
  pipe: {type: cylinder, radius: 0.03, length: 0.5, position: [0.3, 0.35, 0.3], rpy: $pipe_rpy}
  rail: {type: capsule, radius: 0.02, length: 0.4, position: [0.6, 0.0, 0.95],
         rpy: [0.0, 1.5708, 0.0]}
root: {regularization: 0.02}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
leaves:
  reach:    {node: hand, type: attractor, goal: $target, gain: 2.0, max_speed: 0.4, metric: 10.0}
  keep_out: {type: collision, bodies: all, obstacles: all, cutoff: 0.08,
             self_collision: [[panda_hand, panda_link3]]}
  limits:   {node: root, type: joint_limits, margin: 0.05, cutoff: 0.3}
  posture:  {node: root, type: posture, rest: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785], metric: 0.02}
