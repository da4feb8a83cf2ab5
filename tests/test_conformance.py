"""One learned leaf, three back ends: the torch module training uses, the CasADi MX
graph of the compiled policy and the hand-written C of the deployed one evaluate the
same trained weights to the same (p, M, Phi) on random inputs."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from conftest import tree_from_text

from treespec.backend.learned_c import fast_leaves
from treespec.learn.demos import save_demos_npz
from treespec.learn.modules import DTYPE, LearnedLeafModule
from treespec.learn.train import TrainConfig, train
from treespec.tree.weights import apply_weights, load_weights

SPEC = """
treespec: 1
name: conform
robot: {dof: 3}
parameters: {g: [0.1, -0.2, 0.05]}
leaves:
  reach: {node: root, type: attractor, goal: $g, metric: 1.0}
  flow: {node: root, type: learned, goal: $g, layers: 3, features: 24, hidden: [16, 8]}
  soft: {node: root, type: learned, goal: [0.0, 0.0, 0.0], layers: 2, features: 16,
         hidden: [8], potential: soft, potential_length: 0.3}
train: {epochs: 5, lr: 5.0e-3, batch_size: 64}
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_torch_casadi_and_c_agree_on_trained_weights(tmp_path):
    tree = tree_from_text(SPEC)
    t = np.linspace(0, 2, 80)
    demos = [(t, np.exp(-t)[:, None] * np.array(a)) for a in
             ((0.5, 0.2, -0.3), (-0.4, 0.3, 0.2), (0.1, -0.5, 0.4))]
    save_demos_npz(tmp_path / "d.npz", ["q0", "q1", "q2"], demos)
    config = TrainConfig.from_spec(tree.source.spec, progress=False)
    result = train(tree, tmp_path / "d.npz", tmp_path / "out", config)
    weights = load_weights(result.weights)
    trained = tree.copy()
    apply_weights(trained, weights, result.weights)
    for name in ("flow", "soft"):  # training moved the weights off their initial values
        assert any(not np.array_equal(trained.leaves[name].weights[k],
                                      tree.leaves[name].weights[k])
                   for k in trained.leaves[name].weights)
    c_functions, _ = fast_leaves(trained)
    rng = np.random.default_rng(3)
    P0 = trained.params.defaults
    for name in ("flow", "soft"):
        leaf = trained.leaves[name]
        module = LearnedLeafModule(leaf.spec, leaf.dim, weights.leaf(name))
        mx = leaf._function(len(P0))
        c = c_functions[name]
        Z = rng.normal(scale=1.5, size=(40, leaf.dim))
        P = P0 + rng.normal(scale=0.2, size=(40, len(P0)))
        goals = np.array([leaf.goal.numeric(p) for p in P])
        with torch.no_grad():
            p_t, M_t, phi_t = (x.numpy() for x in module(torch.as_tensor(Z, dtype=DTYPE),
                                                          torch.as_tensor(goals, dtype=DTYPE)))
        for i in range(len(Z)):
            outs = {"torch": (p_t[i], M_t[i], phi_t[i])}
            for label, f in (("casadi", mx), ("c", c)):
                p, M, phi = (np.asarray(x) for x in f(Z[i], P[i]))
                outs[label] = (p.ravel(), M, phi.item())
            for label in ("casadi", "c"):
                for got, want in zip(outs[label], outs["torch"], strict=True):
                    scale = max(1.0, float(np.abs(want).max()))
                    assert np.abs(np.asarray(got) - want).max() <= 1e-10 * scale, (name, label)
