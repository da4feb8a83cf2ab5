"""Saved policies: a folder of data that rebuilds the same policy anywhere."""

from __future__ import annotations

import copy
import json
import multiprocessing
import pickle
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import tree_from_text

import treespec
from treespec.learn.demos import save_demos_npz
from treespec.learn.train import TrainConfig, train
from treespec.tree.weights import load_weights

ROOT = Path(__file__).resolve().parents[1]
SPEC = """treespec: 1
name: saved_learned
robot: {dof: 2}
parameters: {goal: [0.0, 0.0]}
nodes:
  x: {parent: root, map: {type: joints, joints: [q0]}}
leaves:
  flow: {node: root, type: learned, goal: $goal, layers: 2, features: 12, hidden: [8]}
  other: {node: x, type: learned, goal: [0.0], layers: 2, features: 6, hidden: [4]}
  limits: {node: root, type: posture, metric: 0.01}
"""


def test_a_moved_saved_policy_rebuilds_the_same_policy(tmp_path, rng):
    """The planar example names its URDF by a relative path: the folder keeps a copy, so it
    loads from anywhere, and gives the compiled policy's answers bit for bit."""
    policy = treespec.load(ROOT / "examples" / "planar_reach.yaml").compile()
    policy.save(tmp_path / "a")
    shutil.move(tmp_path / "a", tmp_path / "elsewhere")
    loaded = treespec.load_policy(tmp_path / "elsewhere")
    names = sorted(p.name for p in (tmp_path / "elsewhere").iterdir())
    assert {"spec.yaml", "robot.urdf", "manifest.json", "policy.casadi"} <= set(names)
    manifest = json.loads((tmp_path / "elsewhere" / "manifest.json").read_text())
    assert set(manifest["files"]) == set(names) - {"manifest.json", ".treespec-output"}
    Q = rng.uniform(-1, 1, (50, 3))
    assert np.array_equal(policy.batch(Q), loaded.batch(Q))
    assert np.array_equal(policy(Q[0], goal=[0.3, 0.3, 0]), loaded(Q[0], goal=[0.3, 0.3, 0]))


def test_a_learned_policy_keeps_its_weights_and_its_disabled_leaves(tmp_path, rng):
    (tmp_path / "s.yaml").write_text(SPEC)
    t = np.linspace(0, 2, 40)
    demos = [(t, np.stack([np.exp(-t) * a, np.exp(-t) * b], 1)) for a, b in
             ((0.5, 0.2), (-0.4, 0.3))]
    save_demos_npz(tmp_path / "d.npz", ["q0", "q1"], demos)
    tree = treespec.load(tmp_path / "s.yaml")
    config = TrainConfig.from_spec(tree.source.spec, epochs=3, mode="single_link",
                                   single_link="flow")
    config.progress = False
    result = train(tree, tmp_path / "d.npz", tmp_path / "out", config)
    policy = tree.compile(weights=result.weights)
    assert "leaf_other" not in policy.functions
    policy.save(tmp_path / "p")
    saved = load_weights(tmp_path / "p" / "weights.safetensors")
    assert saved.disabled == ["other"] and saved.complete
    loaded = treespec.load_policy(tmp_path / "p")
    assert "leaf_other" not in loaded.functions
    Q = rng.uniform(-0.5, 0.5, (30, 2))
    assert np.array_equal(policy.batch(Q), loaded.batch(Q))
    assert np.array_equal(policy(Q[0], goal=[0.1, 0.0]), loaded(Q[0], goal=[0.1, 0.0]))
    for copied in (pickle.loads(pickle.dumps(policy)), copy.deepcopy(policy)):
        # trained weights and the disabled leaf travel with a pickled or copied policy
        assert "leaf_other" not in copied.functions
        assert np.array_equal(policy.batch(Q), copied.batch(Q))
        assert copied.manifest == policy.manifest


def _norm_of_batch(policy, Q):
    return policy.batch(Q), policy.threads, policy.backend


def test_a_policy_goes_to_a_process_pool_and_back(rng):
    """A spawned worker (nothing inherited) receives the policy pickled and answers alike."""
    policy = treespec.load(ROOT / "examples" / "planar_reach.yaml").compile()
    policy.threads = 1
    Q = rng.uniform(-1, 1, (20, 3))
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        out, threads, backend = pool.submit(_norm_of_batch, policy, Q).result(timeout=300)
    assert np.array_equal(out, policy.batch(Q))
    assert threads == 1 and backend == policy.backend
    back = pickle.loads(pickle.dumps(policy))
    assert back is not policy and np.array_equal(back.batch(Q), out)


def test_untrained_learned_leaves_are_saved_as_they_are(tmp_path):
    tree = tree_from_text(SPEC)
    policy = tree.compile(native=False)
    policy.save(tmp_path / "p")
    loaded = treespec.load_policy(tmp_path / "p", native=False)
    q = np.array([0.2, -0.1])
    assert np.array_equal(policy(q), loaded(q))


def test_untrained_learned_leaves_are_named_and_recorded(tmp_path, rng):
    """A policy built with initial weights warns once, naming the learned leaves, and says
    so in its manifest and C header; trained weights are recorded by tensor hash and run,
    also through a saved folder; a hand-designed policy says nothing."""
    import warnings

    from treespec.errors import TreespecWarning
    from treespec.tree.weights import arrays_sha256

    tree = tree_from_text(SPEC)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = tree.compile(native=False)
    untrained = [w for w in caught if issubclass(w.category, TreespecWarning)]
    assert len(untrained) == 1 and "flow, other" in str(untrained[0].message)
    assert "initial (untrained)" in str(untrained[0].message)
    assert policy.manifest["weights"] == {"state": "initial"}
    result = policy.export_c(tmp_path / "c0", build=False)
    assert " * Learned leaves' weights: initial (untrained)." in \
        (result.directory / "saved_learned.h").read_text()
    policy.save(tmp_path / "p0")
    with pytest.warns(TreespecWarning, match="flow, other hold their initial"):
        again = treespec.load_policy(tmp_path / "p0", native=False)
    assert again.manifest["weights"] == {"state": "initial"}

    (tmp_path / "s.yaml").write_text(SPEC)
    t = np.linspace(0, 2, 40)
    save_demos_npz(tmp_path / "d.npz", ["q0", "q1"],
                   [(t, np.stack([np.exp(-t) * 0.5, np.exp(-t) * 0.2], 1))])
    config = TrainConfig.from_spec(tree.source.spec, epochs=2, mode="independent")
    config.progress = False
    run = train(treespec.load(tmp_path / "s.yaml"), tmp_path / "d.npz", tmp_path / "w", config)
    weights = load_weights(run.weights)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # trained: no warning
        trained = treespec.load(tmp_path / "s.yaml").compile(weights=run.weights, native=False)
        plain = treespec.load(ROOT / "examples" / "planar_reach.yaml").compile(native=False)
    record = trained.manifest["weights"]
    assert record == {"state": "trained", "sha256": arrays_sha256(weights.arrays),
                      "run": weights.run, "epoch": weights.epoch, "complete": True}
    assert plain.manifest["weights"] is None
    header = (trained.export_c(tmp_path / "c1", build=False).directory /
              "saved_learned.h").read_text()
    assert f"trained, tensors sha256 {record['sha256']}, run {weights.run}" in header
    trained.save(tmp_path / "p1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert treespec.load_policy(tmp_path / "p1", native=False).manifest["weights"] == record
