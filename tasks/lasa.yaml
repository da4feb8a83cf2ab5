# yaml-language-server: $schema=../schemas/treespec.schema.json
# One LASA handwriting shape: a 2-D point system whose whole motion is one learned leaf
# (the paper's defaults: 10 coupling layers x 200 features), the goal at the origin where
# every preprocessed demonstration ends. benchmarks/bench_lasa.py trains one per shape.
treespec: 1
name: lasa
robot: {dof: 2}
root: {regularization: 0.0}
leaves:
  flow: {node: root, type: learned, goal: [0.0, 0.0]}
train: {epochs: 300, lr: 5.0e-3, batch_size: 256, validation: 0.1, patience: 50}
