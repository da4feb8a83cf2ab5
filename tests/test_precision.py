"""train.precision: a training that computes in float32 and keeps its weights, its checks
and its rollout error in float64."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import tree_from_text
from safetensors.numpy import load_file
from test_learn_train import PANDA, SPIRAL, panda_demos, spiral_demos
from test_rollout_phase import _window_loss_of

from treespec.cli import cli
from treespec.learn import train
from treespec.learn.data import build_training_data
from treespec.learn.demos import load_spec_demos
from treespec.learn.rollout_phase import demonstration_windows, windows
from treespec.learn.train import TrainConfig
from treespec.tree.weights import load_weights

# the module (treespec.learn's ``train`` is the function)
train_module = importlib.import_module("treespec.learn.train")


def _config(tree, **kw):
    return TrainConfig.from_spec(tree.source.spec, progress=False, **kw)


def test_float32_follows_float64_closely_and_saves_float64_weights(tmp_path):
    """The same training in both types: the losses agree to float32's accuracy and are not
    the same numbers (the float32 run did compute in float32); the weights file holds
    float64 tensors and the rollout error is the float64 policy's."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    runs = {p: train(tree, path, tmp_path / p, _config(tree, epochs=4, precision=p))
            for p in ("float64", "float32")}
    h64, h32 = (np.array(runs[p].history)[:, 1:] for p in ("float64", "float32"))
    assert np.allclose(h32, h64, rtol=1e-3)
    assert not np.array_equal(h32, h64)
    tensors = load_file(str(runs["float32"].weights))
    assert tensors and all(a.dtype == np.float64 for a in tensors.values())
    data = build_training_data(tree, load_spec_demos(tree, path))
    policy = tree.compile(weights=runs["float32"].weights)
    expected = _window_loss_of(policy, demonstration_windows(data))
    assert runs["float32"].rollout_error == pytest.approx(expected, rel=1e-8)


def test_the_float32_rollout_phase_reports_the_saved_policys_loss(tmp_path):
    """The phase's window losses are float32 sums; the saved weights' loss through the
    float64 compiled policy is the best of them to float32's accuracy."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    result = train(tree, path, tmp_path / "out", _config(
        tree, epochs=10, rollout_iterations=6, rollout_horizon=0.2, precision="float32"))
    data = build_training_data(tree, load_spec_demos(tree, path))
    best = min(v for _, v in result.rollout_history)
    w = windows(data, 0.2)
    assert _window_loss_of(tree.compile(weights=result.weights), w) == \
        pytest.approx(best, rel=1e-4)


def test_a_resumed_float32_run_equals_an_uninterrupted_one(tmp_path, monkeypatch):
    """Interrupted after its first checkpoint and resumed, a float32 run ends with the same
    weights as one that ran through: Adam's state goes to the checkpoint in float64 and
    comes back in the training's type."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)

    def config():
        c = _config(tree, epochs=6, precision="float32")
        c.checkpoint_every = 3
        return c

    whole = load_weights(train(tree, path, tmp_path / "whole", config()).weights)
    original = train_module._checkpoint
    calls = []

    def interrupt_after_the_first(*args):
        original(*args)
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "_checkpoint", interrupt_after_the_first)
    with pytest.raises(KeyboardInterrupt):
        train(tree, path, tmp_path / "cut", config())
    assert calls == [1, 1] and (tmp_path / "cut" / "checkpoint.safetensors").is_file()
    monkeypatch.setattr(train_module, "_checkpoint", original)
    resumed = load_weights(train(tree, path, tmp_path / "cut", config(), resume=True).weights)
    assert resumed.arrays.keys() == whole.arrays.keys()
    for k, a in whole.arrays.items():
        assert np.array_equal(resumed.arrays[k], a), k


def test_float32_trains_a_tree_with_hand_designed_leaves(tmp_path):
    """The Panda tree (an attractor and joint limits beside the learned leaf): its fixed
    leaves' metrics and forces, computed in float64 by CasADi, train in float32 too."""
    path, _ = panda_demos(tmp_path / "demos.npz")
    tree = tree_from_text(PANDA)
    result = train(tree, path, tmp_path / "out", _config(tree, epochs=3, precision="float32"))
    assert np.isfinite(result.best_validation)
    assert result.best_validation < result.initial_loss


@pytest.mark.parametrize("where", ["spec", "cli"])
def test_an_unknown_precision_is_a_located_error(tmp_path, where):
    spec = tmp_path / "s.yaml"
    text = SPIRAL if where == "cli" else SPIRAL.replace(
        "patience: 200}", "patience: 200, precision: float16}")
    spec.write_text(text)
    args = ["validate", str(spec)] if where == "spec" else \
        ["train", str(spec), "-o", str(tmp_path / "o"), "--precision", "float16"]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 2 and "precision" in res.output, res.output
    assert "Traceback" not in res.output
