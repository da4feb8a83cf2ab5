# yaml-language-server: $schema=../schemas/treespec.schema.json
# A planar 3-link arm reaches a goal past a round obstacle: the tip and the
# elbow keep clear of it while joint limits and a weak posture hold the rest.
treespec: 1
name: planar_reach
robot:
  urdf: planar3.urdf
parameters:
  goal: [0.35, 0.45, 0.0]
  obstacle: [0.45, 0.15, 0.0]
root: {regularization: 0.02}
nodes:
  tip:    {parent: root, map: {type: frame_point, frame: tip}}
  elbow:  {parent: root, map: {type: frame_point, frame: link3}}
  tip_clear:   {parent: tip, map: {type: sphere_distance, center: $obstacle, radius: 0.08}}
  elbow_clear: {parent: elbow, map: {type: sphere_distance, center: $obstacle, radius: 0.08}}
leaves:
  reach:       {node: tip, type: attractor, goal: $goal, gain: 2.0, max_speed: 0.3, metric: 10.0}
  avoid_tip:   {node: tip_clear, type: obstacle, gain: 1.0e-3, cutoff: 0.1, metric: 10.0}
  avoid_elbow: {node: elbow_clear, type: obstacle, gain: 1.0e-3, cutoff: 0.1, metric: 10.0}
  limits:      {node: root, type: joint_limits}
  posture:     {node: root, type: posture, metric: 0.01}
