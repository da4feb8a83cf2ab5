# yaml-language-server: $schema=../schemas/treespec.schema.json
# From the table, over a wall, onto a shelf behind it, turning the hand a quarter turn.
# Demonstrations: placing2_demos.npz, made by make_demos.py (see docs/tasks.md).
treespec: 1
name: placing2
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
           panda_joint7]
  locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
  # what libfranka's joint velocity interface accepts (velocity: the URDF's, 2.175 and
  # 2.61 rad/s); the policy stays within the velocity, treespec sim's step within all three
  limits:
    acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]
    jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
include: [bodies/panda.yaml]
root: {regularization: 0.02}
parameters:
  # the goal pose: the hand point's position and the hand's orientation (w, x, y, z);
  # every goal below is given in it, so one runtime goal moves them all
  goal: [0.7000, 0.1000, 0.3000, 0.0000, 0.7071, 0.7071, 0.0000]
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
  left_tip: {parent: root, map: {type: frame_point, frame: panda_leftfinger, offset: [0, 0, 0.05]}}
  right_tip: {parent: root, map: {type: frame_point, frame: panda_rightfinger, offset: [0, 0, 0.05]}}
  hand_z: {parent: root, map: {type: frame_axis, frame: panda_hand, axis: z}}
  hand_x: {parent: root, map: {type: frame_axis, frame: panda_hand, axis: x}}
leaves:
  # the hand-designed default: pull the hand in a straight line to the goal pose (metric 10 I)
  reach: {node: hand, type: attractor, goal: {pose: $goal}, metric: 10.0}
  point_z: {node: hand_z, type: attractor, goal: {pose: $goal, axis: [0, 0, 1]}, metric: 10.0}
  point_x: {node: hand_x, type: attractor, goal: {pose: $goal, axis: [1, 0, 0]}, metric: 10.0}
  limits: {node: root, type: joint_limits, margin: 0.05}
  # keep every link off the scene: spheres fitted by `treespec spheres`, cutoffs from
  # `treespec clearance` (the demonstrations' clearance x 0.8 where it is below 0.1 m)
  keep_out: {type: collision, bodies: all, obstacles: all,
             cutoffs: {table: 0.0749, wall: 0.0354, board: 0.0523}}
  learned_hand: {node: hand, type: learned, goal: {pose: $goal}, layers: 10, features: 200}
  learned_left: {node: left_tip, type: learned, goal: {pose: $goal, offset: [0.0001, 0.0382, 0.0086]},
                 layers: 10, features: 200}
  learned_right: {node: right_tip, type: learned, goal: {pose: $goal, offset: [0.0001, -0.0418, 0.0087]},
                  layers: 10, features: 200}
train: {demos: placing2_demos.npz, trim: 0.2, epochs: 150, lr: 2.0e-3, batch_size: 256,
        patience: 20, single_link: learned_hand}
scene:
  table: {type: box, size: [1.4, 1.6, 0.05], position: [0.4, 0.0, -0.025]}
  wall: {type: box, size: [0.02, 0.8, 0.4], position: [0.5, 0.0, 0.2]}
  board: {type: box, size: [0.3, 0.6, 0.02], position: [0.75, 0.1, 0.2]}
