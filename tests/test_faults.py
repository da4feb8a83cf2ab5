"""Faults around a policy: threads, concurrent and failing builds, interrupted training."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hostile import api, assert_refused, run_limited

import treespec
from treespec.backend.native import FAST_MATH_GUARD, compile_shared
from treespec.errors import NativeBuildError, TreespecWarning

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROOT / "examples" / "panda_reach.yaml"


@pytest.mark.parametrize("native", [True, False])
def test_one_policy_hammered_from_four_threads(native, rng):
    """Every answer from four threads at once equals the single-threaded one (the C path
    releases the GIL inside the call, so shared buffers would mix answers)."""
    policy = treespec.load(PANDA).compile(native=native)
    assert policy.backend == ("c" if native else "casadi")
    n = 2000 if native else 200
    Q = rng.uniform(-1, 1, (4, n, 7))
    T = rng.uniform(0.3, 0.6, (4, n, 3))
    expected = [[policy(Q[k, i], target=T[k, i]) if i % 2 else policy(Q[k, i])
                 for i in range(n)] for k in range(4)]
    results: list[list] = [[] for _ in range(4)]
    start = threading.Barrier(4)

    def work(k: int) -> None:
        start.wait()
        for i in range(n):
            results[k].append(policy(Q[k, i], target=T[k, i]) if i % 2 else policy(Q[k, i]))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wrong = sum(not np.array_equal(a, b) for k in range(4)
                for a, b in zip(results[k], expected[k], strict=True))
    assert wrong == 0


def test_concurrent_compiles_share_one_cache(tmp_path):
    """Three processes compile the same spec into one empty cache at once: all succeed and
    agree, and the cache holds one library per source, no half-written files."""
    code = ("import sys, numpy as np, treespec; p = treespec.load(sys.argv[1]).compile(); "
            "assert p.backend == 'c'; print(repr(p(np.full(7, 0.1)).tolist()))")
    env = dict(os.environ, TREESPEC_CACHE=str(tmp_path / "cache"))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(PANDA)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    assert len({o[0] for o in outs}) == 1
    files = sorted(f.name for f in (tmp_path / "cache").iterdir())
    # one library and the record of its size and hash that is checked before it is loaded
    assert len(files) == 2 and files[0].endswith(".so"), files
    assert files[1] == files[0] + ".sha256", files


@pytest.mark.parametrize("cc", ["/bin/false", "/nonexistent/cc", "none"])
def test_no_or_failing_compiler_is_reported_and_falls_back(cc, tmp_path, monkeypatch):
    monkeypatch.setenv("TREESPEC_CACHE", str(tmp_path / "cache"))
    if cc == "none":
        monkeypatch.delenv("CC", raising=False)
        monkeypatch.setenv("PATH", str(tmp_path))  # no cc, no gcc
    else:
        monkeypatch.setenv("CC", cc)
    with pytest.warns(TreespecWarning, match="CasADi's virtual machine") as record:
        policy = treespec.load(PANDA).compile()
    message = str(record[0].message)
    assert ("no C compiler found" in message) if cc == "none" else (cc in message)
    assert policy.backend == "casadi" and policy.native_message == message
    monkeypatch.undo()
    reference = treespec.load(PANDA).compile()
    assert reference.backend == "c"
    q = np.full(7, 0.2)
    assert np.abs(policy(q) - reference(q)).max() <= 1e-12


def test_compiler_with_arguments_and_a_temporary_folder_elsewhere(tmp_path, monkeypatch):
    """CC may carry arguments (``ccache gcc``, ``gcc -O0``); the temporary folder may be on
    another filesystem than the cache (the build runs inside the cache)."""
    monkeypatch.setenv("TREESPEC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", f"{shutil.which('gcc') or shutil.which('cc')} -O0 -g0")
    if Path("/dev/shm").is_dir():
        monkeypatch.setenv("TMPDIR", "/dev/shm")
    with warnings.catch_warnings():
        warnings.simplefilter("error", TreespecWarning)
        policy = treespec.load(PANDA).compile()
    assert policy.backend == "c"


def test_a_failing_build_names_the_compiler_and_its_error(tmp_path, monkeypatch):
    monkeypatch.setenv("TREESPEC_CACHE", str(tmp_path / "cache"))
    with pytest.raises(NativeBuildError, match="failed to build broken.*error"):
        compile_shared("broken", "int f(void) { return }\n", ("-O2",))
    assert not list((tmp_path / "cache").glob("*.so"))
    assert not list((tmp_path / "cache").glob(".build-*"))  # the build folder is removed


@pytest.mark.parametrize("flag", ["-ffast-math", "-ffinite-math-only"])
def test_generated_c_refuses_fast_math(flag, tmp_path):
    policy = treespec.load(ROOT / "examples" / "planar_reach.yaml").compile(native=False)
    result = policy.export_c(tmp_path / "c", build=False)
    c_file = next(f for f in result.files if f.name == "planar_reach.c")
    assert c_file.read_text().startswith(FAST_MATH_GUARD)
    proc = subprocess.run(["cc", flag, "-c", "-o", str(tmp_path / "x.o"), str(c_file)],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "without -ffast-math" in proc.stderr
    ok = subprocess.run(["cc", "-O2", "-c", "-o", str(tmp_path / "x.o"), str(c_file)],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr


# ------------------------------------------------------------------ training
SPEC = """treespec: 1
name: faults
robot: {dof: 2}
leaves:
  f: {node: root, type: learned, goal: [0.0, 0.0], layers: 2, features: 16, hidden: [16]}
  hold: {node: root, type: posture, rest: [0.0, 0.0], metric: 0.01}
train: {demos: demos.npz, epochs: 40, batch_size: 8, patience: 1000, validation: 0.2}
"""


@pytest.fixture
def train_dir(tmp_path):
    from treespec.learn.demos import save_demos_npz

    (tmp_path / "s.yaml").write_text(SPEC)
    t = np.linspace(0, 2, 80)
    demos = [(t, np.stack([np.exp(-t) * a, np.exp(-1.5 * t) * b], 1)) for a, b in
             ((0.5, 0.2), (-0.4, 0.3), (0.1, -0.5), (0.3, 0.3))]
    save_demos_npz(tmp_path / "demos.npz", ["q0", "q1"], demos)
    return tmp_path


def _default_sigint() -> None:
    # a test run started in the background (`make test &`) ignores SIGINT, and so would
    # the training it starts: Python turns SIGINT into KeyboardInterrupt only where it is
    # not ignored, as in the terminal where a user presses Ctrl-C
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _train(folder: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "treespec.cli", "train", "s.yaml", "-o", "out",
                             *extra], cwd=folder, text=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, preexec_fn=_default_sigint)


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() - t0 < timeout, f"{path} did not appear"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_killed_training_leaves_nothing_that_loads_as_complete(sig, train_dir):
    """An older run's weights are removed when a new run starts; a kill leaves only the
    checkpoint, which compiles with a warning naming its run, and --resume finishes it."""
    from treespec.tree.weights import load_weights

    first = _train(train_dir, "--epochs", "2")
    assert first.wait(timeout=120) == 0, first.communicate()[1][-2000:]
    old = load_weights(train_dir / "out" / "weights.safetensors")
    assert _train(train_dir).wait(timeout=120) == 2  # an earlier run's folder: --force
    proc = _train(train_dir, "--force")
    _wait_for(train_dir / "out" / "checkpoint.safetensors", proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and "continue with --resume" in err, err[-2000:]
        assert "Traceback" not in err
    assert not (train_dir / "out" / "weights.safetensors").exists()
    ckpt = load_weights(train_dir / "out" / "checkpoint.safetensors")
    assert not ckpt.complete and ckpt.run != old.run and ckpt.epoch >= 10
    tree = treespec.load(train_dir / "s.yaml")
    with pytest.warns(TreespecWarning, match=f"run {ckpt.run} .* had not finished"):
        tree.compile(weights=train_dir / "out" / "checkpoint.safetensors", native=False)
    resumed = _train(train_dir, "--resume")
    assert resumed.wait(timeout=300) == 0, resumed.communicate()[1][-2000:]
    final = load_weights(train_dir / "out" / "weights.safetensors")
    assert final.complete and final.run == ckpt.run
    assert not (train_dir / "out" / "checkpoint.safetensors").exists()
    assert (train_dir / "out" / "loss.csv").read_text().splitlines()[-1].endswith(ckpt.run)


def test_resumed_training_equals_an_uninterrupted_one(train_dir):
    """Resuming restores the weights, Adam's moments, the schedule and the random state:
    the result is the uninterrupted run's, to the last bit."""
    from treespec.learn.train import TrainConfig, train
    from treespec.tree.weights import load_weights

    tree = treespec.load(train_dir / "s.yaml")
    config = TrainConfig.from_spec(tree.source.spec, epochs=25, lr_schedule="cosine")
    config.progress, config.checkpoint_every = False, 10
    whole = train(tree, train_dir / "demos.npz", train_dir / "whole", config)
    interrupted = _interrupt_at(tree, train_dir, train_dir / "cut", config, 20)
    resumed = train(tree, train_dir / "demos.npz", interrupted, config, resume=True)
    a = load_weights(whole.weights).arrays
    b = load_weights(resumed.weights).arrays
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    assert resumed.history == whole.history


def _interrupt_at(tree, train_dir, out, config, epoch: int) -> Path:
    """Train into ``out`` and stop with KeyboardInterrupt right after ``epoch``'s checkpoint."""
    train_module = sys.modules["treespec.learn.train"]
    original = train_module._checkpoint

    def stop(out_dir, best, state, *args):
        original(out_dir, best, state, *args)
        if state.epoch == epoch:
            raise KeyboardInterrupt

    train_module._checkpoint = stop
    try:
        with pytest.raises(KeyboardInterrupt):
            train_module.train(tree, train_dir / "demos.npz", out, config)
    finally:
        train_module._checkpoint = original
    return out


def test_weights_survive_harmless_edits_of_the_spec(train_dir):
    """Comments and hand-designed leaves may change; the learned leaf may not."""
    proc = _train(train_dir, "--epochs", "2")
    assert proc.wait(timeout=120) == 0
    weights = train_dir / "out" / "weights.safetensors"
    edited = train_dir / "edited.yaml"
    edited.write_text("# a comment\n" + SPEC.replace("metric: 0.01", "metric: 0.02"))
    treespec.load(edited).compile(weights=weights, native=False)
    changed = train_dir / "changed.yaml"
    changed.write_text(SPEC.replace("features: 16", "features: 17"))
    assert_refused(api(f"treespec.load({str(changed)!r}).compile(weights={str(weights)!r})",
                       train_dir), "--no-check-spec")
    goal = train_dir / "goal.yaml"
    goal.write_text(SPEC.replace("goal: [0.0, 0.0]", "goal: [0.1, 0.0]"))
    assert_refused(api(f"treespec.load({str(goal)!r}).compile(weights={str(weights)!r})",
                       train_dir), "trained for other learned leaves")
    forced = run_limited([sys.executable, "-m", "treespec.cli", "compile", str(goal),
                          "--weights", str(weights), "--no-check-spec", "-o", "c"], train_dir)
    assert forced.returncode == 0, forced.stderr[-2000:]


def test_the_cache_check_sees_only_what_the_tests_wrote(tmp_path):
    """The suite's home is its own: a write by another process into its user's cache is
    not seen, one that escaped the suite's redirection is (then removed again)."""
    import conftest

    assert Path.home() == conftest.SESSION_HOME
    before = conftest._user_cache_state()
    other = dict(os.environ, HOME=str(tmp_path), TREESPEC_CACHE="")  # another user process
    subprocess.run([sys.executable, "-c", "from pathlib import Path; p = Path.home() / "
                    "'.cache' / 'treespec'; p.mkdir(parents=True); (p / 'lib.so').write_text('x')"],
                   env=other, check=True)
    assert (tmp_path / ".cache" / "treespec" / "lib.so").exists()
    assert conftest._user_cache_state() == before
    escaped = conftest.SESSION_HOME / ".cache" / "treespec" / "escaped.so"
    escaped.parent.mkdir(parents=True, exist_ok=True)
    escaped.write_text("x")
    try:
        assert any("escaped.so" in f for f in conftest._user_cache_state() - before)
    finally:
        escaped.unlink()
