"""Training: losses fall, trained policies converge and stay stable, files and errors."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch
from conftest import PANDA_ROBOT, ROOT, tree_from_text

from treespec import TreespecError, load
from treespec.apps.rollout import rollout
from treespec.errors import WeightsError
from treespec.learn import train
from treespec.learn.data import build_training_data
from treespec.learn.demos import Demo, DemoError, load_demos, save_demos_npz
from treespec.learn.joint_space import load_joint_space
from treespec.learn.modules import LearnedLeafModule
from treespec.learn.objectives import policy_velocity
from treespec.learn.train import TrainConfig
from treespec.tree.weights import apply_weights, load_weights, weights_key

SPIRAL = """
treespec: 1
name: spiral
robot: {dof: 2}
root: {regularization: 0.0}
leaves:
  flow: {node: root, type: learned, goal: [0.0, 0.0], layers: 4, features: 40, hidden: [32, 16]}
train: {epochs: 150, lr: 5.0e-3, batch_size: 64, patience: 200}
"""

PANDA = """
treespec: 1
name: panda_learn
""" + PANDA_ROBOT + """parameters: {target: [0.45, 0.4, 0.3]}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
leaves:
  learned_hand: {node: hand, type: learned, goal: $target, layers: 3, features: 30,
                 hidden: [32, 16]}
  reach: {node: hand, type: attractor, goal: $target, metric: 1.0, gain: 1.0}
  limits: {node: root, type: joint_limits, margin: 0.05}
train: {epochs: 60, lr: 5.0e-3, batch_size: 128}
"""


def spiral_demos(path):
    """Curved approaches to the origin: q = s p0 + s (1 - s) R90 p0, s = exp(-1.5 t).

    Starts on a circle; the curves are rotations of each other and never cross
    (the radius grows monotonically with s), so one stable flow fits them all.
    """
    demos = []
    t = np.linspace(0, 3, 150)
    s = np.exp(-1.5 * t)[:, None]
    for a0 in (0.3, 1.9, 3.5, 5.0):
        p0 = 0.5 * np.array([np.cos(a0), np.sin(a0)])
        demos.append((t, s * p0 + s * (1 - s) * np.array([-p0[1], p0[0]])))
    return save_demos_npz(path, ["q0", "q1"], demos), demos


def quiet(**kw):
    return TrainConfig(progress=False, **kw)


@pytest.fixture(scope="module")
def spiral(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("spiral")
    path, demos = spiral_demos(tmp / "demos.npz")
    tree = tree_from_text(SPIRAL)
    config = TrainConfig.from_spec(tree.source.spec, progress=False)
    result = train(tree, path, tmp / "out", config)
    return tree, demos, result, tmp


def test_2d_training_lowers_loss_and_converges(spiral):
    tree, demos, result, tmp = spiral
    assert result.best_validation < result.initial_loss / 100
    assert (tmp / "out" / "loss.csv").read_text().startswith("epoch,train,validation")
    assert (tmp / "out" / "loss.png").is_file()
    policy = tree.compile(weights=result.weights)
    Q0 = np.array([d[1][0] for d in demos])
    traj = rollout(policy, Q0, 8.0, 0.01)
    assert np.linalg.norm(traj[-1], axis=1).max() < 0.01
    # the trained flow follows the curves: at the demonstrations' mid time within 0.05
    k = 75
    step = int(round(demos[0][0][k] / 0.01))
    mid = [np.linalg.norm(traj[step, i] - d[1][k]) for i, d in enumerate(demos)]
    assert max(mid) < 0.05


def test_cosine_schedule_decays_to_lr_final(tmp_path):
    tree = tree_from_text(SPIRAL)
    path, _ = spiral_demos(tmp_path / "demos.npz")
    lr, final, epochs = 1e-2, 1e-4, 6
    result = train(tree, path, tmp_path / "out", quiet(epochs=epochs, lr=lr, lr_schedule="cosine",
                                                       lr_final=final, batch_size=128))
    expected = [final + (lr - final) * (1 + np.cos(np.pi * e / epochs)) / 2 for e in range(epochs)]
    assert result.lrs == pytest.approx(expected, rel=1e-12)
    rows = (tmp_path / "out" / "loss.csv").read_text().splitlines()
    assert rows[0] == "epoch,train,validation,lr,run" and float(rows[-1].split(",")[3]) == \
        pytest.approx(expected[-1], rel=1e-12)
    constant = train(tree, path, tmp_path / "c", quiet(epochs=3, lr=lr, batch_size=128))
    assert constant.lrs == [lr] * 3


def test_gradient_clipping_limits_the_steps(tmp_path):
    tree = tree_from_text(SPIRAL)
    path, _ = spiral_demos(tmp_path / "demos.npz")
    free = train(tree, path, tmp_path / "free", quiet(epochs=3, lr=5e-3, batch_size=64,
                                                      weight_decay=0.0))
    # gradients clipped to 1e-12 are far below Adam's eps (1e-8): the weights hardly move
    # (no weight decay here: Adam adds it to the gradient after the clipping)
    held = train(tree, path, tmp_path / "held", quiet(epochs=3, lr=5e-3, batch_size=64,
                                                      clip=1e-12, weight_decay=0.0))
    assert free.best_validation < 0.5 * free.initial_loss
    assert held.best_validation > 0.99 * held.initial_loss


def test_no_validation_split_selects_by_the_training_loss(tmp_path):
    """validation 0: every state trains, the validation column is the epoch's training
    loss (no second pass) and the best epoch is the one where it is lowest."""
    tree = tree_from_text(SPIRAL)
    path, _ = spiral_demos(tmp_path / "demos.npz")
    result = train(tree, path, tmp_path / "out", quiet(epochs=4, lr=5e-3, batch_size=64,
                                                       validation=0.0))
    assert [h[1] for h in result.history] == [h[2] for h in result.history]
    train_losses = [h[1] for h in result.history]
    assert result.best_epoch == 1 + int(np.argmin(train_losses))
    split = train(tree, path, tmp_path / "split", quiet(epochs=1, batch_size=64))
    assert result.states == split.states  # the same data; only the split differs
    assert split.history[0][1] != split.history[0][2]


def test_epoch_order_tops_up_the_last_batch_when_compiled():
    from treespec.learn.train import _epoch_order

    idx = np.arange(10, 110)
    eager = _epoch_order(np.random.default_rng(0), idx, quiet(batch_size=32))
    assert sorted(eager) == list(idx)
    full = _epoch_order(np.random.default_rng(0), idx, quiet(batch_size=32, compile=True))
    assert len(full) == 128 and set(full) == set(idx)
    assert list(full[:100]) == list(eager) and list(full[100:]) == list(eager[:28])


def test_compiled_training_equals_eager(tmp_path):
    small = SPIRAL.replace("layers: 4, features: 40", "layers: 2, features: 8")
    trees = [tree_from_text(small), tree_from_text(small.replace("hidden:", "seed: 3, hidden:"))]
    path, _ = spiral_demos(tmp_path / "demos.npz")

    def run(tree, c, name):  # 600 states, 540 for training: batches of 54 need no top-up
        return train(tree, path, tmp_path / name, quiet(epochs=2, lr=5e-3, batch_size=54,
                                                        compile=c))

    # the second compiled run reuses the first one's graph with its own modules' weights
    compiled = [np.array(run(tree, True, f"c{i}").history) for i, tree in enumerate(trees)]
    eager = [np.array(run(tree, False, f"e{i}").history) for i, tree in enumerate(trees)]
    for c, e in zip(compiled, eager, strict=True):
        assert np.allclose(c, e, rtol=1e-8, atol=0)
    assert not np.allclose(eager[0], eager[1], rtol=1e-3, atol=0)  # other initial weights


def test_compiled_training_of_a_3d_leaf_equals_eager(tmp_path):
    # uneven coupling splits (1 + 2, then 2 + 1): with the earlier slice-writing Jacobian
    # assembly, torch 2.13's compiled backward aborted the process (double free) on the
    # Panda tree's 3-D leaves in benchmarks/bench_torch_compile.py
    tree = tree_from_text("""
treespec: 1
name: point3
robot: {dof: 3}
root: {regularization: 0.0}
leaves:
  flow: {node: root, type: learned, goal: [0.0, 0.0, 0.0], layers: 2, features: 8,
         hidden: [16]}
""")
    t = np.linspace(0, 2, 100)
    starts = np.array([[0.5, 0.1, -0.2], [-0.3, 0.4, 0.2], [0.1, -0.5, 0.3]])
    path = save_demos_npz(tmp_path / "d.npz", ["q0", "q1", "q2"],
                          [(t, np.exp(-2 * t)[:, None] * q0) for q0 in starts])
    # 300 states, 270 for training: batches of 54 need no top-up
    runs = [np.array(train(tree, path, tmp_path / str(c), quiet(epochs=2, lr=5e-3,
                                                                batch_size=54,
                                                                compile=c)).history)
            for c in (False, True)]
    assert np.allclose(runs[1], runs[0], rtol=1e-8, atol=0)


def test_training_leaves_the_trees_initial_weights_alone(tmp_path):
    tree = tree_from_text(SPIRAL)
    path, _ = spiral_demos(tmp_path / "demos.npz")
    before = {k: v.copy() for k, v in tree.leaves["flow"].weights.items()}
    first = train(tree, path, tmp_path / "a", quiet(epochs=2, lr=5e-3, batch_size=64))
    assert all(np.array_equal(tree.leaves["flow"].weights[k], v) for k, v in before.items())
    again = train(tree, path, tmp_path / "b", quiet(epochs=2, lr=5e-3, batch_size=64))
    assert again.history == first.history and again.initial_loss == first.initial_loss


def test_trained_potential_never_increases(spiral):
    tree, demos, result, _ = spiral
    policy = tree.compile(weights=result.weights)
    traj = rollout(policy, np.array([d[1][0] for d in demos]), 4.0, 1e-3, method="euler")
    for i in range(traj.shape[1]):
        phi = np.array([policy.potential(q) for q in traj[::10, i]])
        assert np.diff(phi).max() <= 1e-9


def panda_demos(path):
    """(the file, the starts) of five rollouts of the hand-designed point-barrier Panda
    (benchmarks/panda_reach_points.yaml, as benchmarks/bench_train.py uses)."""
    teacher = load(ROOT / "benchmarks" / "panda_reach_points.yaml").compile()
    rest = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    rng = np.random.default_rng(0)
    Q0 = rest + rng.uniform(-0.3, 0.3, size=(5, 7))
    traj = rollout(teacher, Q0, 3.0, 0.03)
    t = np.arange(traj.shape[0]) * 0.03
    return save_demos_npz(path, teacher.joint_names,
                          [(t, traj[:, i]) for i in range(5)]), Q0


@pytest.fixture(scope="module")
def panda(tmp_path_factory):
    """Demonstrations from the hand-designed Panda example, learned by another tree."""
    tmp = tmp_path_factory.mktemp("panda")
    path, Q0 = panda_demos(tmp / "demos.npz")
    tree = tree_from_text(PANDA)
    result = train(tree, path, tmp / "out", TrainConfig.from_spec(tree.source.spec,
                                                                  progress=False))
    return tree, result, Q0, tmp


def test_panda_training_lowers_loss_and_reaches_goal(panda):
    tree, result, Q0, _ = panda
    assert result.best_validation < result.initial_loss / 2
    policy = tree.compile(weights=result.weights)
    # the loss weighs the fast early motion most; near the goal the learned metric grows
    # (about 300 against the attractor's 1) and the last centimetres are slow
    traj = rollout(policy, Q0, 40.0, 0.1)
    target = tree.params.defaults
    for i in range(len(Q0)):
        dist = [np.linalg.norm(policy.task("hand", q)[0] - target) for q in traj[:, i]]
        assert dist[-1] < 0.03 and dist[-1] < 0.1 * dist[0]
        assert max(np.diff(dist[len(dist) // 2:])) <= 1e-9  # still approaching
        phi = np.array([policy.potential(q) for q in traj[:, i]])
        assert np.diff(phi).max() <= 1e-8


def test_compiled_trained_policy_equals_torch(panda):
    tree, result, _, _ = panda
    trained = tree.copy()
    apply_weights(trained, load_weights(result.weights), result.weights)
    policy = trained.compile(native=False)
    rng = np.random.default_rng(3)
    Q = rng.uniform(trained.robot.lower + 0.1, trained.robot.upper - 0.1, size=(40, 7))
    demos = [Demo("random", np.arange(40.0), Q, np.zeros_like(Q))]
    data = build_training_data(trained, demos)
    leaf = trained.leaves["learned_hand"]
    modules = {"learned_hand": LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)}
    with torch.no_grad():
        qd_torch = policy_velocity(modules, data, trained.regularization,
                                   vmax=trained.robot.velocity).numpy()
    qd = policy.batch(Q)
    assert np.abs(qd - qd_torch).max() <= 1e-10 * max(1.0, np.abs(qd).max())
    deployed = np.asarray(policy.functions["c_policy"].map(40)(Q.T, trained.params.defaults)).T
    assert np.abs(deployed - qd).max() <= 1e-10 * max(1.0, np.abs(qd).max())


def test_trained_policy_exports_to_c(panda, tmp_path):
    import ctypes
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    tree, result, Q0, _ = panda
    policy = tree.compile(weights=result.weights, native=False)
    out = policy.export_c(tmp_path)
    assert out.built
    lib = tmp_path / "lib.so"
    subprocess.run(["cc", "-O2", "-fPIC", "-shared", "-o", str(lib),
                    str(tmp_path / "panda_learn.c"), "-lm"], check=True)
    c = ctypes.CDLL(str(lib))
    ws = ctypes.create_string_buffer(c.panda_learn_workspace_size())
    for q in Q0:
        q = np.ascontiguousarray(q)
        qd = np.zeros(7)
        rc = c.panda_learn_policy(ctypes.c_void_p(q.ctypes.data), None,
                                  ctypes.c_void_p(qd.ctypes.data), ws)
        assert rc == 0
        want = np.asarray(policy.functions["c_policy"](q, tree.params.defaults)).ravel()
        assert np.abs(qd - want).max() <= 1e-12


@pytest.mark.parametrize("mode", ["independent", "single_link", "joint_space"])
def test_other_modes_train_and_load(mode, panda, tmp_path):
    tree, _, Q0, tmp = panda
    result = train(tree, tmp / "demos.npz", tmp_path, quiet(mode=mode, epochs=3, lr=1e-3))
    assert result.mode == mode and len(result.history) == 3
    if mode == "joint_space":
        policy = load_joint_space(result.weights)
        assert policy.batch(Q0).shape == (5, 7)
        assert np.allclose(policy(Q0[0]), policy.batch(Q0)[0])
        with pytest.raises(WeightsError, match="joint_space weights"):
            tree.compile(weights=result.weights)
        return
    policy = tree.compile(weights=result.weights, native=False)
    assert policy.batch(Q0).shape == (5, 7)


def test_single_link_disables_the_other_learned_leaves(tmp_path):
    text = SPIRAL.replace("leaves:\n", "nodes:\n  x: {parent: root, map: {type: joints, "
                          "joints: [q0]}}\nleaves:\n  other: {node: x, type: learned, goal: [0.0], "
                          "layers: 2, features: 10, hidden: [8]}\n")
    tree = tree_from_text(text)
    path, _ = spiral_demos(tmp_path / "d.npz")
    result = train(tree, path, tmp_path / "o", quiet(mode="single_link", single_link="flow",
                                                     epochs=2))
    weights = load_weights(result.weights)
    assert list(weights.leaves) == ["flow"] and weights.disabled == ["other"]
    policy = tree.compile(weights=result.weights, native=False)
    assert "leaf_other" not in policy.functions and "leaf_flow" in policy.functions
    assert "other" in tree.leaves  # the tree itself is unchanged


def test_weights_that_do_not_match(spiral, tmp_path):
    tree, _, result, _ = spiral
    other = tree_from_text(SPIRAL.replace("features: 40", "features: 41"))
    with pytest.raises(WeightsError, match="trained for other learned leaves"):
        other.compile(weights=result.weights)
    with pytest.raises(WeightsError, match="leaf 'flow' does not match the spec"):
        apply_weights(other.copy(), load_weights(result.weights), result.weights,
                      check_spec=False)
    renamed = tree_from_text(SPIRAL.replace("flow:", "flow2:"))
    with pytest.raises(WeightsError, match=r"in the file only \['flow'\], in the spec only "
                                           r"\['flow2'\]"):
        apply_weights(renamed.copy(), load_weights(result.weights), result.weights,
                      check_spec=False)
    # the metric's form is part of what the weights were trained for; the Cholesky form
    # by name is the form every spec without the field had, so it matches
    iso = tree_from_text(SPIRAL.replace("features: 40", "features: 40, "
                                        "metric_form: goal_isotropic"))
    with pytest.raises(WeightsError, match="trained for other learned leaves"):
        iso.compile(weights=result.weights)
    named = tree_from_text(SPIRAL.replace("features: 40", "features: 40, metric_form: cholesky"))
    assert weights_key(named) == weights_key(tree) != weights_key(iso)
    named.compile(weights=result.weights, native=False)
    bogus = tmp_path / "w.safetensors"
    bogus.write_bytes(b"not a file")
    with pytest.raises(WeightsError, match="not a safetensors file"):
        load_weights(bogus)


def test_demonstration_errors(tmp_path):
    tree = tree_from_text(SPIRAL)
    t = np.linspace(0, 1, 20)
    q = np.stack([t, t], 1)
    cases = {
        "names": (["q0", "qq1"], t, q, "no column for joint 'q1'"),
        "dims": (["q0", "q1"], t, q[:, :1], "expected (samples, 2)"),
        "time": (["q0", "q1"], t[::-1], q, "not strictly increasing at row 1"),
        "nan": (["q0", "q1"], t, np.where(t[:, None] > 0.5, np.nan, q), "not finite at row 10"),
    }
    for name, (joints, tt, qq, message) in cases.items():
        path = save_demos_npz(tmp_path / f"{name}.npz", joints, [(tt, qq)])
        with pytest.raises(DemoError, match=message.replace("(", r"\(").replace(")", r"\)")):
            load_demos(path, tree.robot)
    extra = save_demos_npz(tmp_path / "extra.npz", ["q0", "q1", "q9"],
                           [(t, np.stack([t, t, t], 1))])
    with pytest.raises(DemoError, match="unknown joint 'q9'"):
        load_demos(extra, tree.robot)


def test_csv_demos_and_savgol_velocity(tmp_path):
    tree = tree_from_text(SPIRAL)
    t = np.linspace(0, 2, 201)
    folder = tmp_path / "csv"
    folder.mkdir()
    lines = ["q1,t,q0"] + [f"{np.cos(x)},{x},{np.sin(x)}" for x in t]
    (folder / "a.csv").write_text("\n".join(lines) + "\n")
    (demo,) = load_demos(folder, tree.robot)
    assert np.allclose(demo.q[:, 0], np.sin(t)) and np.allclose(demo.q[:, 1], np.cos(t))
    inner = slice(5, -5)
    assert np.abs(demo.qd[inner, 0] - np.cos(t[inner])).max() < 1e-5
    assert np.abs(demo.qd[inner, 1] + np.sin(t[inner])).max() < 1e-5


def test_import_without_torch_says_which_extra(tmp_path):
    """Without torch: a policy without learned leaves compiles, `treespec evaluate` runs
    on it (its demonstrations read with numpy), and asking for training is a one-line
    error naming the extra."""
    code = textwrap.dedent("""
        import sys

        class NoTorch:  # torch is not installed (scipy looks into sys.modules for it)
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ImportError("No module named 'torch'")

        sys.meta_path.insert(0, NoTorch())
        import treespec
        tree = treespec.load(sys.argv[1])
        print(tree.compile(native=False).dof)
        import treespec.learn.demos, treespec.learn.checks, treespec.learn.joint_space
        try:
            from treespec.learn import train
        except treespec.TreespecError as exc:
            print("error:", exc)
        from treespec.cli import cli
        sys.argv = ["treespec", "evaluate", sys.argv[1], "--demos", sys.argv[2], "-o",
                    sys.argv[3]]
        try:
            cli()
        except SystemExit as exc:
            print("exit", exc.code)
    """)
    example = str(ROOT / "examples" / "planar_reach.yaml")
    t = np.linspace(0.0, 1.0, 20)
    q = np.stack([0.1 * t, 0.2 * t, -0.1 * t], axis=1)
    demos = save_demos_npz(tmp_path / "d.npz", ["j1", "j2", "j3"], [(t, q)])
    tree = load(example)
    assert tree.robot.dof == 3 and not any(x.learnable for x in tree.leaves.values())
    proc = subprocess.run([sys.executable, "-c", code, example, str(demos),
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[:2] == ["3", "error: learning needs torch: pip install 'treespec[learn]'"]
    assert lines[-1] == "exit 0" and (tmp_path / "out" / "metrics.json").exists(), proc.stdout


def test_cli_train_and_compile(spiral, runner, tmp_path):
    from treespec.cli import cli

    tree, _, _, tmp = spiral
    spec = tmp / "spiral.yaml"
    spec.write_text(SPIRAL)
    result = runner.invoke(cli, ["train", str(spec), "--demos", str(tmp / "demos.npz"), "-o",
                                 str(tmp_path / "w"), "--epochs", "2"])
    assert result.exit_code == 0, result.output
    assert "end_to_end: 2 epochs on 600 states" in result.output
    result = runner.invoke(cli, ["compile", str(spec), "--weights",
                                 str(tmp_path / "w" / "weights.safetensors"), "-o",
                                 str(tmp_path / "c"), "--target", "c"])
    assert result.exit_code == 0, result.output
    bad = runner.invoke(cli, ["train", str(spec), "--demos", str(tmp_path / "none.npz"), "-o",
                              str(tmp_path / "x")])
    assert bad.exit_code == 2 and "no such file or folder" in bad.stderr
    with pytest.raises(TreespecError, match="needs a leaf of type 'learned'"):
        train(load(ROOT / "examples" / "planar_reach.yaml"), tmp / "demos.npz",
              tmp_path / "planar", quiet())


def test_trim_start_drops_the_slow_beginning():
    from treespec.learn.demos import trim_start

    t = np.linspace(0, 1, 101)
    q = np.stack([t**3, np.zeros_like(t)], 1)  # speed 3 t^2, from rest
    qd = np.stack([3 * t**2, np.zeros_like(t)], 1)
    demo = trim_start(Demo("d", t, q, qd), 0.25)  # 3 t^2 >= 0.75 from t = 0.5
    assert demo.t[0] == 0.0 and np.isclose(demo.q[0, 0], 0.5**3)
    assert len(demo.t) == 51 and np.allclose(demo.t[-1], 0.5)
    assert trim_start(Demo("d", t, q, qd), 0.0).q.shape == q.shape


def test_resolve_jitters_only_the_singular_states():
    from treespec.learn.data import TrainingData

    d = 2
    M_fixed = torch.stack([torch.eye(d, dtype=torch.float64),
                           torch.tensor([[2.0, 0.0], [0.0, 0.0]], dtype=torch.float64)])
    p_fixed = torch.tensor([[1.0, -3.0], [4.0, 0.0]], dtype=torch.float64)
    data = TrainingData(torch.zeros(2, d, dtype=torch.float64), torch.zeros(2, d,
                        dtype=torch.float64), M_fixed, p_fixed, {}, {}, {}, np.zeros(2, int))
    qd = policy_velocity({}, data, 0.0)
    assert qd[0].tolist() == [1.0, -3.0]  # regular: solved as it is
    # singular (no metric on the second axis, no force there): finite, the first axis exact
    assert torch.isfinite(qd[1]).all() and float(qd[1, 0]) == pytest.approx(2.0, rel=1e-9)
    assert abs(float(qd[1, 1])) < 1e-12


def test_soft_potential_trains_its_length_and_compiles(tmp_path):
    """The soft latent potential: its length is trained, saved, and the compiled policy (C fast
    path and MX) uses the trained value; the trained policy still descends its potential."""
    tree = tree_from_text(SPIRAL.replace("hidden: [32, 16]}",
                                         "hidden: [32, 16], potential: soft}"))
    path, demos = spiral_demos(tmp_path / "demos.npz")
    result = train(tree, path, tmp_path / "out", quiet(epochs=30, lr=5e-3, batch_size=64))
    trained = tree.copy()
    apply_weights(trained, load_weights(result.weights), result.weights)
    log_length = trained.leaves["flow"].weights["potential.log_length"]
    initial = tree.leaves["flow"].weights["potential.log_length"]
    assert abs(initial[0] - np.log(tree.leaves["flow"].spec.potential_length)) < 1e-12
    assert abs(log_length[0] - initial[0]) > 1e-4  # training moved it
    leaf = trained.leaves["flow"]
    module = LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
    Q = np.random.default_rng(4).uniform(-0.6, 0.6, size=(30, 2))
    data = build_training_data(trained, [Demo("random", np.arange(30.0), Q, np.zeros_like(Q))])
    with torch.no_grad():
        qd_torch = policy_velocity({"flow": module}, data, trained.regularization).numpy()
    for native in (True, False):
        compiled = trained.compile(native=native)
        assert compiled.backend == ("c" if native else "casadi")  # the C leaf, then MX
        qd = compiled.batch(Q)
        assert np.abs(qd - qd_torch).max() <= 1e-10 * max(1.0, np.abs(qd).max())
    policy = trained.compile()
    traj = rollout(policy, np.array([d[1][0] for d in demos]), 3.0, 1e-3, method="euler")
    for i in range(traj.shape[1]):
        phi = np.array([policy.potential(q) for q in traj[::10, i]])
        assert np.diff(phi).max() <= 1e-9


DISAGREE = """
treespec: 1
name: disagree
robot: {dof: 2}
root: {regularization: 0.01}
leaves:
  reach: {node: root, type: attractor, goal: [0.0, 0.0], metric: 1.0, gain: 1.0}
  flow: {node: root, type: learned, goal: [0.0, 0.0], layers: 3, features: 30, hidden: [32, 16]}
train: {epochs: 60, lr: 5.0e-3, batch_size: 64, patience: 200}
"""


def test_metric_penalty_keeps_the_attractor_in_charge_off_the_data(tmp_path):
    """Demonstrations that curve into the goal from one side disagree with the straight
    attractor; trained end-to-end with the metric penalty, the policy still reaches the
    goal from starts on the far side, where there are no demonstrations, and the learned
    leaf holds a smaller share of the root metric there than without the penalty."""
    demos = []
    t = np.linspace(0, 3, 150)
    s = np.exp(-1.5 * t)[:, None]
    for a0 in (0.0, 0.3, 0.6):  # one side only
        p0 = 0.5 * np.array([np.cos(a0), np.sin(a0)])
        demos.append((t, s * p0 + 1.5 * s * (1 - s) * np.array([-p0[1], p0[0]])))
    path = save_demos_npz(tmp_path / "d.npz", ["q0", "q1"], demos)
    far = 0.5 * np.array([[np.cos(a), np.sin(a)] for a in (2.4, 3.1, 3.8, 4.5)])
    shares, ends = {}, {}
    for rho in (0.0, 0.1):
        tree = tree_from_text(DISAGREE)
        config = TrainConfig.from_spec(tree.source.spec, progress=False, metric_penalty=rho)
        result = train(tree, path, tmp_path / f"o{rho}", config)
        policy = tree.compile(weights=result.weights)
        ends[rho] = np.linalg.norm(rollout(policy, far, 6.0, 0.01)[-1], axis=1).max()
        weights = load_weights(result.weights)
        module = LearnedLeafModule(tree.leaves["flow"].spec, 2, weights.leaf("flow"))
        z = torch.tensor(far * 0.5)
        _, Mk, _ = module(z, torch.zeros_like(z))
        M_fixed = np.array([policy.terms(q)[0] for q in far * 0.5]) - \
            np.array([policy.leaf("flow", q)[1] for q in far * 0.5])
        shares[rho] = float(np.mean(np.trace(Mk.detach().numpy(), axis1=1, axis2=2)
                                    / np.trace(M_fixed, axis1=1, axis2=2)))
    assert ends[0.1] < 0.02, ends
    assert shares[0.1] < shares[0.0], shares


def test_metric_penalty_is_zero_where_no_hand_designed_leaf_has_a_metric(spiral):
    """The spiral tree has only its learned leaf (and regularization 0): the penalty has
    no default to keep in charge and leaves the loss as it is, finite."""
    from treespec.learn.objectives import end_to_end_loss

    tree, demos, result, tmp = spiral
    data = build_training_data(tree, load_demos(tmp / "demos.npz", tree.robot))
    modules = {"flow": LearnedLeafModule(tree.leaves["flow"].spec, 2,
                                         load_weights(result.weights).leaf("flow"))}
    with torch.no_grad():
        plain = end_to_end_loss(modules, data, 0.0, {"flow": 1.0})
        penalised = end_to_end_loss(modules, data, 0.0, {"flow": 1.0}, metric_penalty=0.01)
    assert torch.isfinite(penalised) and float(penalised) == float(plain)


def test_hand_designed_drops_the_learned_leaves_only(tmp_path):
    """The default that learning is compared with: every leaf but the learned ones, the
    same policy as a spec written without them, saved and reloaded as itself."""
    from treespec import load_policy
    from treespec.tree import hand_designed

    tree = tree_from_text(DISAGREE)
    default = hand_designed(tree)
    assert list(default.leaves) == ["reach"] and list(tree.leaves) == ["reach", "flow"]
    bare = tree_from_text(DISAGREE.replace(DISAGREE[DISAGREE.index("  flow:"):], ""))
    Q = np.random.default_rng(1).uniform(-1, 1, size=(20, 2))
    assert np.abs(default.compile().batch(Q) - bare.compile().batch(Q)).max() < 1e-12
    default.compile().save(tmp_path / "saved")
    again = load_policy(tmp_path / "saved")
    assert np.abs(again.batch(Q) - bare.compile().batch(Q)).max() < 1e-12
    only_learned = tree_from_text(DISAGREE.replace(
        "  reach: {node: root, type: attractor, goal: [0.0, 0.0], metric: 1.0, gain: 1.0}\n", ""))
    with pytest.raises(TreespecError, match="every leaf is learned"):
        hand_designed(only_learned)


def test_training_defaults_have_one_source():
    """TrainConfig's defaults are the spec's (TrainSpec), field by field, and a spec
    without a train section gives the same configuration as TrainConfig()."""
    from dataclasses import fields

    from treespec.learn.train import SPEC_NAMES
    from treespec.spec.models import TrainSpec

    spec_defaults = TrainSpec()
    config = TrainConfig()
    shared = [f.name for f in fields(TrainConfig)
              if SPEC_NAMES.get(f.name, f.name) in TrainSpec.model_fields]
    assert len(shared) >= 15
    for name in shared:
        assert getattr(config, name) == getattr(spec_defaults, SPEC_NAMES.get(name, name)), name
    tree = tree_from_text(DISAGREE.replace(DISAGREE[DISAGREE.index("train:"):], ""))
    assert TrainConfig.from_spec(tree.source.spec) == config
    assert TrainConfig().hidden is not TrainConfig().hidden  # no shared mutable default
