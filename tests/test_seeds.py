"""train.seeds: several seeds, side by side, and the one whose rollouts do best kept."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import tree_from_text
from test_learn_train import SPIRAL, spiral_demos

from treespec import TreespecError
from treespec.cli import cli
from treespec.learn import train
from treespec.learn.train import TrainConfig
from treespec.tree.weights import load_weights


def _config(tree, **kw):
    return TrainConfig.from_spec(tree.source.spec, progress=False, epochs=6, **kw)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("workers", [1, 2])
def test_the_kept_seed_has_the_lowest_rollout_error(tmp_path, workers):
    """Three seeds (in this process, or with a worker process beside it): seeds.csv lists
    each, the kept one has the lowest rollout error, and out/ holds its weights, the same
    arrays a training of that seed alone writes."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    result = train(tree, path, tmp_path / "out", _config(tree, seeds=3, workers=workers))
    rows = _rows(tmp_path / "out" / "seeds.csv")
    assert [int(r["seed"]) for r in rows] == [0, 1, 2]
    errors = [float(r["rollout_error"]) for r in rows]
    assert len(set(errors)) == 3  # the seeds train differently
    kept = int(np.argmin(errors))
    assert [int(r["chosen"]) for r in rows] == [int(i == kept) for i in range(3)]
    assert result.seed == kept and result.rollout_error == errors[kept]
    assert [c[0] for c in result.candidates] == [0, 1, 2]
    assert result.weights == tmp_path / "out" / "weights.safetensors"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        ".treespec-output", "loss.csv", "loss.png", "run.json", "seeds.csv", "weights.safetensors"]
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, threads // workers))  # as the candidates trained
    try:
        alone = train(tree, path, tmp_path / "alone", _config(tree, seed=kept))
    finally:
        torch.set_num_threads(threads)
    assert alone.rollout_error == pytest.approx(errors[kept], rel=1e-9)
    got, want = load_weights(result.weights).arrays, load_weights(alone.weights).arrays
    assert got.keys() == want.keys()
    for k in got:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-9, atol=1e-12)


def test_trees_without_a_torch_rollout_keep_the_best_validation(tmp_path):
    """A tree with a hand-designed leaf has no rollout error: the lowest validation loss."""
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL.replace(
        "train:", "  pull: {node: root, type: attractor, goal: [0.0, 0.0], metric: 0.1}\ntrain:"))
    result = train(tree, path, tmp_path / "out", _config(tree, seeds=2, workers=1))
    rows = _rows(tmp_path / "out" / "seeds.csv")
    assert [r["rollout_error"] for r in rows] == ["", ""]
    validation = [float(r["best_validation"]) for r in rows]
    assert validation[0] != validation[1]
    assert result.seed == int(np.argmin(validation)) and result.rollout_error is None


def test_seeds_refuse_resume_and_snapshot_selection(tmp_path):
    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    with pytest.raises(TreespecError, match="set seeds: 1 to resume"):
        train(tree, path, tmp_path / "out", _config(tree, seeds=2), resume=True)
    config = _config(tree, seeds=2)
    config.snapshot_every = 10
    with pytest.raises(TreespecError, match="trains one seed"):
        train(tree, path, tmp_path / "out", config)


@pytest.mark.parametrize("value", ["0", "65"])
def test_a_bad_number_of_seeds_is_a_located_error(tmp_path, value):
    spec = tmp_path / "s.yaml"
    spec.write_text(SPIRAL.replace("patience: 200}", f"patience: 200, seeds: {value}}}"))
    res = CliRunner().invoke(cli, ["validate", str(spec)])
    assert res.exit_code == 2 and "seeds" in res.output and "Traceback" not in res.output
    res = CliRunner().invoke(cli, ["train", str(tmp_path / "none.yaml"), "-o",
                                   str(tmp_path / "o"), "--seeds", "0"])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_the_goal_latent_given_or_computed_is_the_same():
    """LearnedLeafModule with its goal latent passed in (a rollout's steps) and computed
    per call give the same outputs, for both metric forms."""
    import torch

    from treespec.learn.modules import LearnedLeafModule

    for form in ("goal_isotropic", "cholesky"):
        tree = tree_from_text(SPIRAL.replace("hidden: [32, 16]}",
                                             f"hidden: [32, 16], metric_form: {form}}}"))
        leaf = tree.leaves["flow"]
        module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
        z = torch.as_tensor(np.random.default_rng(3).normal(size=(9, 2)))
        goal = torch.tensor([0.1, -0.2], dtype=torch.float64)
        latent = module.goal_latent(goal)
        assert (latent[1] is None) == (form == "cholesky")
        for a, b in zip(module(z, goal), module(z, goal, latent), strict=True):
            np.testing.assert_array_equal(a.detach().numpy(), b.detach().numpy())


def test_a_seed_that_fails_is_listed_and_every_failure_is_an_error(tmp_path):
    """A diverging seed does not end the run while another finishes; all diverging is one
    located error."""
    from treespec.learn import seeds as seeds_module

    path, _ = spiral_demos(tmp_path / "demos.npz")
    tree = tree_from_text(SPIRAL)
    real = seeds_module._train_one

    def flaky(train, tree, data, out, config):
        if config.seed == 0:
            raise TreespecError("training diverged at epoch 1 (loss nan)")
        return real(train, tree, data, out, config)

    seeds_module._train_one = flaky
    try:
        result = train(tree, path, tmp_path / "out", _config(tree, seeds=2, workers=1))
    finally:
        seeds_module._train_one = real
    rows = _rows(tmp_path / "out" / "seeds.csv")
    assert rows[0]["failed"].startswith("training diverged") and rows[0]["chosen"] == "0"
    assert rows[1]["chosen"] == "1" and result.seed == 1
    assert [c[0] for c in result.candidates] == [1]
    with pytest.raises(TreespecError, match="every seed failed"):
        train(tree, path, tmp_path / "bad", _config(tree, seeds=2, workers=1, lr=1e6))
