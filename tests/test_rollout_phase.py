"""The rollout-matching phase: its windows, the trees it accepts, its policy against the
compiled one, and that it lowers the window loss it reports."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import tree_from_text
from test_learn_train import SPIRAL, spiral_demos

from treespec import TreespecError
from treespec.learn import train
from treespec.learn.data import TrainingData, build_training_data
from treespec.learn.demos import Demo, load_spec_demos
from treespec.learn.modules import LearnedLeafModule
from treespec.learn.rollout_phase import (
    check_tree,
    demonstration_windows,
    rollout_error,
    velocity_function,
    windows,
)
from treespec.learn.train import TrainConfig


def _data(lengths, dt):
    """States 0, 1, 2, ... (both coordinates) of demonstrations of ``lengths`` samples."""
    q, t, index = [], [], []
    for i, n in enumerate(lengths):
        q.append(np.stack([np.arange(n), 10 * i + np.arange(n)], 1).astype(float))
        t.append(dt * np.arange(n))
        index.append(np.full(n, i))
    Q = torch.as_tensor(np.concatenate(q))
    N = len(Q)
    zero = torch.zeros(N, 2, dtype=torch.float64)
    return TrainingData(Q, zero, torch.zeros(N, 2, 2, dtype=torch.float64), zero, {}, {}, {},
                        np.concatenate(index), np.concatenate(t))


def test_windows_start_every_half_window_and_hold_the_end():
    data = _data([9, 5], dt=0.1)
    w = windows(data, horizon=0.4)  # 4 steps of 0.1 s, a start every 2 samples
    assert w.target.shape[1] == 4 and len(w) == 6
    assert w.start.shape == (6, 2) and w.target.shape == (6, 4, 2)
    np.testing.assert_allclose(w.weight.numpy(), [1 / 6] * 6)
    # demonstration 0: starts 0, 2, 4, 6; demonstration 1: starts 0, 2
    np.testing.assert_array_equal(w.start[:6, 0].numpy(), [0, 2, 4, 6, 0, 2])
    np.testing.assert_array_equal(w.start[4:6, 1].numpy(), [10, 12])
    np.testing.assert_array_equal(w.target[0, :, 0].numpy(), [1, 2, 3, 4])
    # the window from sample 6 of 9 runs past the end: held at the last state (8)
    np.testing.assert_array_equal(w.target[3, :, 0].numpy(), [7, 8, 8, 8])
    np.testing.assert_array_equal(w.target[5, :, 1].numpy(), [13, 14, 14, 14])
    np.testing.assert_allclose(w.dt.numpy(), 0.1)


def test_demonstration_windows_are_the_whole_demonstrations():
    """One window per demonstration from its first state, as long as the longest, the
    shorter held at its last state."""
    data = _data([6, 4], dt=0.1)
    w = demonstration_windows(data)
    assert len(w) == 2 and w.target.shape == (2, 5, 2)
    np.testing.assert_array_equal(w.start.numpy(), [[0, 0], [0, 10]])
    np.testing.assert_array_equal(w.target[0, :, 0].numpy(), [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(w.target[1, :, 1].numpy(), [11, 12, 13, 13, 13])
    np.testing.assert_allclose(w.weight.numpy(), [0.5, 0.5])
    np.testing.assert_allclose(w.dt.numpy(), 0.1)
    untimed = TrainingData(data.q, data.qd, data.M_fixed, data.p_fixed, {}, {}, {},
                           data.demo_index, None)
    with pytest.raises(TreespecError, match="times"):
        demonstration_windows(untimed)


def test_windows_are_at_most_a_demonstration_long():
    w = windows(_data([6], dt=0.5), horizon=1e9)
    assert w.target.shape[1] == 5  # the longest demonstration has 5 steps


def test_windows_of_a_number_of_steps():
    """rollout_steps sets H in the demonstrations' own steps, whatever their size: the
    same windows as the horizon that gives those steps, at most a demonstration long."""
    data = _data([9, 5], dt=0.1)
    by_steps, by_time = windows(data, horizon=99.0, steps=4), windows(data, horizon=0.4)
    for a, b in zip((by_steps.start, by_steps.target, by_steps.dt),
                    (by_time.start, by_time.target, by_time.dt), strict=True):
        np.testing.assert_array_equal(a.numpy(), b.numpy())
    assert windows(_data([9], dt=0.03), horizon=0.4, steps=4).target.shape[1] == 4
    assert windows(_data([6], dt=0.5), horizon=0.4, steps=50).target.shape[1] == 5


def test_rollout_steps_from_the_spec_and_not_with_a_horizon():
    spec = tree_from_text(SPIRAL.replace("patience: 200}", "patience: 200, rollout_steps: 7}"))
    assert TrainConfig.from_spec(spec.source.spec).rollout_steps == 7
    assert TrainConfig.from_spec(spec.source.spec).rollout_horizon == 0.4  # default, unused
    with pytest.raises(TreespecError, match=r"train.*rollout_horizon and rollout_steps"):
        tree_from_text(SPIRAL.replace("patience: 200}",
                                      "patience: 200, rollout_steps: 7, rollout_horizon: 0.4}"))


def test_windows_need_times_and_steps():
    data = _data([4], dt=0.1)
    data.t = None
    with pytest.raises(TreespecError, match="no times"):
        windows(data, 0.4)
    with pytest.raises(TreespecError, match="no time steps"):
        windows(_data([4], dt=0.0), 0.4)


AFFINE = """
treespec: 1
name: two_leaves
robot: {dof: 2}
nodes:
  pair: {parent: root, map: {type: affine, A: [[1.0, 0.5], [0.0, 2.0]], b: [0.3, 0.0]}}
  far: {parent: root, map: {type: expression, expr: ["sin(x[0])", "x[1]"]}}
leaves:
  flow: {node: pair, type: learned, goal: [0.0, 0.0], layers: 2, features: 10, hidden: [8]}
"""


def test_only_all_learned_trees_on_affine_nodes_are_accepted():
    demos = [Demo("d", np.linspace(0, 1, 20), np.random.default_rng(0).normal(size=(20, 2)),
                  np.zeros((20, 2)))]
    tree = tree_from_text(AFFINE)
    nodes = check_tree(tree, build_training_data(tree, demos), ["flow"])
    np.testing.assert_allclose(nodes["flow"].A.numpy(), [[1.0, 0.5], [0.0, 2.0]])
    np.testing.assert_allclose(nodes["flow"].c.numpy(), [0.3, 0.0], atol=1e-12)

    curved = tree_from_text(AFFINE.replace("node: pair", "node: far"))
    with pytest.raises(TreespecError, match="'flow' sits on node 'far', which is not affine"):
        check_tree(curved, build_training_data(curved, demos), ["flow"])

    mixed = tree_from_text(AFFINE + "  pull: {node: pair, type: attractor, goal: [0, 0]}\n")
    with pytest.raises(TreespecError, match=r"hand-designed leaves \(pull\)"):
        check_tree(mixed, build_training_data(mixed, demos), ["flow"])


def test_a_tree_it_refuses_is_refused_before_training(tmp_path):
    from conftest import PANDA_ROBOT

    tree = tree_from_text("""
treespec: 1
name: refused
""" + PANDA_ROBOT + """nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand}}
leaves:
  learned_hand: {node: hand, type: learned, goal: [0.4, 0.0, 0.4], layers: 2, features: 10,
                 hidden: [8]}
""")
    q = np.zeros((10, tree.robot.dof)) + np.linspace(0, 0.3, 10)[:, None]
    demos = [Demo("d", np.linspace(0, 1, 10), q, np.zeros_like(q))]
    config = TrainConfig.from_spec(tree.source.spec, progress=False, epochs=1,
                                   rollout_iterations=5)
    with pytest.raises(TreespecError, match="not affine"):
        train(tree, None, tmp_path, config, data=build_training_data(tree, demos))
    assert not (tmp_path / "weights.safetensors").exists()


def test_the_torch_policy_is_the_compiled_one():
    """velocity_function (torch, the nodes' maps from the data) against the tree's own
    CasADi policy, at states off the data."""
    tree = tree_from_text(AFFINE.replace("goal: [0.0, 0.0]", "goal: [0.2, -0.1]"))
    rng = np.random.default_rng(1)
    demos = [Demo("d", np.linspace(0, 1, 20), rng.normal(size=(20, 2)), np.zeros((20, 2)))]
    data = build_training_data(tree, demos)
    nodes = check_tree(tree, data, ["flow"])
    leaf = tree.leaves["flow"]
    module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
    v = velocity_function({"flow": module}, nodes, data.goals, tree.regularization)
    Q = rng.uniform(-1, 1, size=(30, 2))
    with torch.no_grad():
        got = v(torch.as_tensor(Q)).numpy()
    np.testing.assert_allclose(got, tree.compile().batch(Q), rtol=1e-9, atol=1e-12)


def _window_loss_of(policy, w) -> float:
    """The window loss by Euler rollouts of a compiled policy, in numpy."""
    x = w.start.numpy().copy()
    total = 0.0
    for h in range(w.target.shape[1]):
        x = x + w.dt[:, h].numpy()[:, None] * policy.batch(x)
        total += np.mean(np.sum((x - w.target[:, h].numpy()) ** 2, axis=1))
    return total / w.target.shape[1]


def test_the_phase_lowers_the_window_loss_of_the_saved_policy(tmp_path):
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    config = TrainConfig.from_spec(tree.source.spec, progress=False, epochs=20,
                                   rollout_iterations=8, rollout_horizon=0.2)
    result = train(tree, path, tmp_path / "out", config)
    data = build_training_data(tree, load_spec_demos(tree, path))
    w = windows(data, 0.2)
    first = result.rollout_history[0][1]  # the best-validation weights of the epochs
    best = min(v for _, v in result.rollout_history)
    assert len(result.rollout_history) == 9
    assert best < 0.9 * first
    # the saved weights are the best ones, and the compiled policy has their loss
    policy = tree.compile(weights=result.weights)
    assert _window_loss_of(policy, w) == pytest.approx(best, rel=1e-8)
    lines = (tmp_path / "out" / "rollout.csv").read_text().splitlines()
    assert lines[0] == "iteration,window_loss,run" and len(lines) == 10


def test_the_rollout_error_is_that_of_the_compiled_policy(tmp_path):
    """rollout_error (torch, goal latents once per rollout) against Euler rollouts of the
    CasADi policy of the saved weights, in numpy; the run reports it and run.json has it."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    config = TrainConfig.from_spec(tree.source.spec, progress=False, epochs=5)
    result = train(tree, path, tmp_path / "out", config)
    data = build_training_data(tree, load_spec_demos(tree, path))
    w = demonstration_windows(data)
    expected = _window_loss_of(tree.compile(weights=result.weights), w)
    assert expected > 0 and result.rollout_error == pytest.approx(expected, rel=1e-8)
    import json

    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["rollout_error"] == pytest.approx(expected, rel=1e-8) and run["seed"] == 0
    leaf = tree.leaves["flow"]
    module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
    v = velocity_function({"flow": module}, check_tree(tree, data, ["flow"]), data.goals,
                          tree.regularization)
    assert rollout_error(v, w) == pytest.approx(_window_loss_of(tree.compile(), w), rel=1e-8)


def test_the_phase_is_off_by_default_and_for_other_modes(tmp_path):
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    result = train(tree, path, tmp_path / "a",
                   TrainConfig.from_spec(tree.source.spec, progress=False, epochs=2))
    assert result.rollout_history == [] and not (tmp_path / "a" / "rollout.csv").exists()
    result = train(tree, path, tmp_path / "b", TrainConfig.from_spec(
        tree.source.spec, progress=False, epochs=2, mode="independent", rollout_iterations=3))
    assert result.rollout_history == []



def test_the_compiled_phase_is_one_graph_for_every_window_count():
    """torch.compile of the Euler step: the first step (a start that needs no gradient)
    and data sets with other numbers of windows reuse one graph, and the losses are the
    eager ones. (Up to 22 windows torch's CPU lowering of a small matrix product guards
    on the size, so a second graph serves those.)"""
    from torch._dynamo import config as dynamo_config

    from treespec.learn.rollout_phase import run

    tree = tree_from_text(AFFINE)
    leaf = tree.leaves["flow"]

    def losses(n, compile):  # two demonstrations of n samples 0.05 s apart
        rng = np.random.default_rng(n)
        demos = [Demo(f"d{i}", 0.05 * np.arange(n), rng.normal(size=(n, 2)), np.zeros((n, 2)))
                 for i in range(2)]
        data = build_training_data(tree, demos)
        nodes = check_tree(tree, data, ["flow"])
        module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
        v = velocity_function({"flow": module}, nodes, data.goals, tree.regularization)
        w = windows(data, 0.2)
        _, history = run(list(module.parameters()), v, w, 3, 1e-3, compile, lambda: None)
        return len(w), np.array([h for _, h in history])

    torch._dynamo.reset()
    with dynamo_config.patch(error_on_recompile=True):
        compiled = [losses(n, True) for n in (41, 61)]
    eager = [losses(n, False) for n in (41, 61)]
    assert (compiled[0][0], compiled[1][0]) == (40, 60)
    for (_, c), (_, e) in zip(compiled, eager, strict=True):
        np.testing.assert_allclose(c, e, rtol=1e-8)


def test_the_phase_warms_its_learning_rate_up(monkeypatch):
    """rollout_warmup: the rate rises linearly to rollout_lr over that fraction of the
    steps, then stays; 0 starts at the full rate."""
    from treespec.learn import rollout_phase
    from treespec.learn.rollout_phase import run

    tree = tree_from_text(AFFINE)
    leaf = tree.leaves["flow"]
    rng = np.random.default_rng(0)
    demos = [Demo("d", 0.05 * np.arange(30), rng.normal(size=(30, 2)), np.zeros((30, 2)))]
    data = build_training_data(tree, demos)
    rates: list[float] = []
    real = rollout_phase.fused_adam

    def recording(params, **options):
        opt = real(params, **options)
        step = opt.step
        opt.step = lambda: (rates.append(opt.param_groups[0]["lr"]), step())[1]
        return opt

    monkeypatch.setattr(rollout_phase, "fused_adam", recording)
    for warmup, want in ((0.5, [0.25, 0.5, 0.75, 1, 1, 1, 1, 1]), (0.0, [1] * 8)):
        rates.clear()
        module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
        v = velocity_function({"flow": module}, check_tree(tree, data, ["flow"]), data.goals,
                              tree.regularization)
        run(list(module.parameters()), v, windows(data, 0.2), 8, 2e-3, False, lambda: None,
            warmup)
        np.testing.assert_allclose(rates, 2e-3 * np.array(want), rtol=1e-12)
