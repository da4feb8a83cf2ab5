"""Choosing a training run's weights on rollouts from held-out starts (treespec.apps.select)."""

from __future__ import annotations

import csv

import numpy as np
from conftest import tree_from_text
from test_learn_train import DISAGREE as DISAGREE_TREE

from treespec.apps import select
from treespec.apps.rollout import rollout
from treespec.learn.demos import save_demos_npz
from treespec.tree.weights import Weights, load_weights

ATTRACTOR = """
treespec: 1
name: reach
robot: {{dof: 2}}
leaves:
  reach: {{node: root, type: attractor, goal: [0.0, 0.0], metric: 1.0, gain: {gain}}}
"""
STARTS = 0.5 * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])


def test_the_ranking_is_success_then_the_fit_then_time_to_the_goal(monkeypatch):
    """Three candidates that differ only in how fast they approach: one never gets within
    the tolerance by the horizon (gain 0.05 /s: 64 s), two do (gains 1 and 3 /s). The one
    that fails loses whatever its validation loss; between the two that succeed, the lower
    validation loss wins, and at equal loss the faster; each is scored on its own
    rollouts, in the order given."""
    policies = {e: tree_from_text(ATTRACTOR.format(gain=g)).compile()
                for e, g in ((10, 0.05), (20, 1.0), (30, 3.0))}
    monkeypatch.setattr(select, "_policy", lambda tree, w: policies[w.epoch])
    tree = tree_from_text(ATTRACTOR.format(gain=1.0))
    for order in ((10, 20, 30), (30, 10, 20)):
        candidates = [Weights({}, "", "end_to_end", {}, epoch=e) for e in order]
        history = [(10, 0.0, 0.01), (20, 0.0, 0.05), (30, 0.0, 0.1)]  # 10 fits best
        chosen, scored = select.select_by_rollout(tree, candidates, STARTS, 6.0, 0.01, 0.02,
                                                  history=history)
        assert chosen.epoch == 20  # succeeds, and fits better than 30
        tied = [(e, 0.0, 0.05) for e in order]
        assert select.select_by_rollout(tree, candidates, STARTS, 6.0, 0.01, 0.02,
                                        history=tied)[0].epoch == 30  # the faster
        by = {c.epoch: c for c in scored}
        assert [c.epoch for c in scored] == list(order)
        assert by[10].reached == 0.0 and by[10].time_to_goal == np.inf
        assert by[20].success == by[30].success == 1.0
        for e in (20, 30):  # the first time within 2 cm, from the rollout, checked every 0.1 s
            traj = rollout(policies[e], STARTS, 6.0, 0.01, "rk4")
            first = np.argmax(np.linalg.norm(traj[::10], axis=2) < 0.02, axis=0) * 0.1
            assert abs(by[e].time_to_goal - np.median(first)) < 1e-9
        assert by[30].time_to_goal < by[20].time_to_goal / 2
        assert by[20].validation == 0.05


# the tree of test_learn_train's metric-penalty test, smaller and shorter
DISAGREE = DISAGREE_TREE.replace("layers: 3, features: 30, hidden: [32, 16]",
                                 "layers: 2, features: 16, hidden: [16]").replace(
    "epochs: 60", "epochs: 30")
assert "layers: 2" in DISAGREE and "epochs: 30" in DISAGREE


def test_train_selects_on_rollouts_and_says_which(runner, tmp_path):
    """``treespec train --select-starts``: a row per candidate (the best-validation weights
    and a snapshot every 10 epochs), the chosen one the best by the ranking, and the
    written weights are the chosen candidate's."""
    from treespec.cli import cli

    t = np.linspace(0, 3, 100)
    demos = [(t, np.exp(-1.5 * t)[:, None] * 0.5 * np.array([np.cos(a), np.sin(a)]))
             for a in (0.0, 0.5)]
    save_demos_npz(tmp_path / "d.npz", ["q0", "q1"], demos)
    (tmp_path / "spec.yaml").write_text(DISAGREE)
    np.save(tmp_path / "starts.npy", 0.5 * np.array([[np.cos(a), np.sin(a)] for a in (2, 3, 4)]))
    result = runner.invoke(cli, ["train", str(tmp_path / "spec.yaml"), "--demos",
                                 str(tmp_path / "d.npz"), "-o", str(tmp_path / "out"),
                                 "--select-starts", str(tmp_path / "starts.npy"),
                                 "--select-duration", "6"])
    assert result.exit_code == 0, result.output
    assert "selected epoch" in result.output
    with open(tmp_path / "out" / "selection.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["epoch"]) for r in rows[1:]] == [10, 20, 30]
    chosen = [r for r in rows if r["chosen"] == "1"]
    assert len(chosen) >= 1  # the best-validation epoch may also be a snapshot's
    key = lambda r: (-float(r["success"]), -float(r["reached"]), float(r["validation"]),  # noqa: E731
                     float(r["time_to_goal"]))
    assert key(chosen[0]) == min(key(r) for r in rows)
    written = load_weights(tmp_path / "out" / "weights.safetensors")
    assert written.epoch == int(chosen[0]["epoch"])
