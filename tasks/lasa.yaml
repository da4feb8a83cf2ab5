# yaml-language-server: $schema=../schemas/treespec.schema.json
# One LASA handwriting shape: a 2-D point system whose whole motion is one learned leaf
# (the paper's defaults: 10 coupling layers x 200 features), the goal at the origin where
# every preprocessed demonstration ends. benchmarks/bench_lasa.py trains one per shape.
# The soft latent potential keeps the speed up to the goal, as the recorded handwriting
# does (the paper's quadratic one slows down all the way in; docs/learning.md). Its length
# starts at 0.5, about the size of the shapes: 0.05 let the rollouts of two shapes run away
# from the demonstrations (docs/results-lasa.md).
# The latent metric is a multiple of the identity at the goal (goal_isotropic): the
# rollouts then close in on the goal at one rate from every side instead of passing it
# and coming back late (docs/learning.md#metric-form).
# Training: small batches (the number of Adam steps matters more than their size here),
# the learning rate decaying from 5e-3 to 1e-5 over 150 epochs, and torch.compile
# (about 3x faster epochs on CPU; see docs/results-lasa.md); then 80 steps of rollout
# matching on windows of 40 time steps of the data (its rate warmed up over the first
# quarter, the default), which take the rollouts closer to the
# shapes than more epochs do (docs/learning.md#rollout-matching). Windows in steps, not
# seconds: LASA's shapes are recorded at three rates (0.01-0.03 s a step in the reference
# protocol), and with windows of 0.4 s or 0.8 s 40 steps was the better length at each
# rate; a window's cost grows with its steps, so every shape now trains in about the same
# time. Two seeds, side by side on two cores, and the one whose rollouts from the
# demonstrations' starts stay closest to them kept: one seed in three let the rollouts of
# Leaf_2 and PShape drift off the shape with as good a velocity fit (docs/learning.md#seeds).
# In float32 (precision), whose steps take about half as long on CPU; the weights, the
# seed's choice and the compiled policy stay float64 (docs/learning.md#precision).
treespec: 1
name: lasa
robot: {dof: 2}
root: {regularization: 0.0}
leaves:
  flow: {node: root, type: learned, goal: [0.0, 0.0], potential: soft, potential_length: 0.5,
         metric_form: goal_isotropic}
train:
  epochs: 150
  lr: 5.0e-3
  lr_schedule: cosine
  lr_final: 1.0e-5
  batch_size: 128
  validation: 0.1
  patience: 100
  compile: true
  rollout_iterations: 80
  rollout_steps: 40
  rollout_lr: 1.0e-3
  seeds: 2
  precision: float32
