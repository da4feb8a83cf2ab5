"""treespec sim: the policy's step in a 1 kHz loop on a MuJoCo model built from the URDF."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from conftest import ROOT

os.environ.setdefault("MUJOCO_GL", "egl")  # as treespec sim sets it, before mujoco loads
mujoco = pytest.importorskip("mujoco")

import treespec  # noqa: E402
from treespec.apps.rollout import rollout  # noqa: E402
from treespec.apps.sim import simulate, violations  # noqa: E402

PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


@pytest.fixture(scope="module")
def planar():
    tree = treespec.load(ROOT / "examples" / "planar_reach.yaml")
    return tree, tree.compile(native=False)


@pytest.fixture(scope="module")
def panda():
    tree = treespec.load(ROOT / "examples" / "panda_reach.yaml")
    return tree, tree.compile(native=False)


def test_a_stiff_servo_follows_the_kinematic_rollout(planar):
    """The planar arm (its joints about the vertical: gravity does no work on them), no
    latency, the raw policy, a stiff servo: within 1e-3 rad of the kinematic rollout at
    every tick."""
    tree, policy = planar
    q0 = np.array([0.3, 0.5, -0.4])
    run = simulate(tree, policy, q0[None], 3.0, backend="python", limited=False,
                   servo=5000.0)[0]
    kin = rollout(policy, q0[None], 3.0, 1e-3, "euler")[:len(run.t), 0]
    assert run.unstable_at is None
    assert np.abs(run.q - kin).max() < 1e-3
    assert np.abs(run.q[-1] - run.q[0]).max() > 0.1  # it moved


def test_the_c_backend_gives_the_python_backends_log(planar):
    tree, policy = planar
    q0 = np.array([0.3, 0.5, -0.4])
    c = simulate(tree, policy, q0[None], 1.0, backend="c")[0]
    py = simulate(tree, policy, q0[None], 1.0, backend="python")[0]
    for key in ("q", "qd", "qd_cmd", "tau"):
        assert np.abs(getattr(c, key) - getattr(py, key)).max() <= 1e-9, key


def test_the_rate_limiter_keeps_the_panda_within_its_limits(panda):
    """The README's example from its posture: the limited command stream breaks no limit;
    the raw one breaks acceleration and jerk on its first ticks."""
    tree, policy = panda
    limited = simulate(tree, policy, PANDA_Q0[None], 1.0)[0]
    raw = simulate(tree, policy, PANDA_Q0[None], 1.0, limited=False)[0]
    limits = policy.command_limits
    assert violations(limited.qd_cmd, limits, 1000.0) == {"velocity": 0, "acceleration": 0,
                                                          "jerk": 0}
    bad = violations(raw.qd_cmd, limits, 1000.0)
    assert bad["acceleration"] >= 1 and bad["jerk"] >= 1
    assert not limited.contacts and np.abs(limited.qd - limited.qd_cmd).max() < 0.5


def test_mujoco_reports_a_contact_with_the_scene(panda):
    """The ball moved onto the hand (a parameter): MuJoCo's contacts on the meshes name
    the hand or a finger against the ball, deeper than a millimetre."""
    tree, policy = panda
    hand = policy.task("hand", PANDA_Q0)[0]
    pvec = tree.params.pack({"obstacle": hand})
    run = simulate(tree, policy, PANDA_Q0[None], 0.05, pvec=pvec,
                   params={"obstacle": hand})[0]
    scene = [c for c in run.contacts if c["with"] == "scene"]
    assert scene and max(c["depth"] for c in scene) > 1e-3
    assert all("scene_ball" in c["bodies"] for c in scene)
    assert any(b.startswith(("panda_hand", "panda_leftfinger", "panda_rightfinger"))
               for c in scene for b in c["bodies"])


def test_sim_command_writes_the_log_and_metrics(runner, tmp_path):
    from treespec.cli import cli

    out = tmp_path / "sim"
    result = runner.invoke(cli, ["sim", str(ROOT / "examples" / "planar_reach.yaml"), "--starts",
                                 "0.3,0.5,-0.4", "--duration", "0.5", "--latency", "2",
                                 "-o", str(out)])
    assert result.exit_code == 0, result.output
    log = np.load(out / "log.npz")
    assert log["q"].shape == (500, 3) and log["t"][1] == pytest.approx(1e-3)
    assert np.all(log["qd_cmd"][:2] == 0)  # two ticks of latency
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["latency_ticks"] == 2 and metrics["runs"][0]["stable"]
    assert set(metrics["violations_per_1000_ticks"]) == {"velocity", "acceleration", "jerk"}
    assert "success" in result.output or "FAILED" in result.output
    if metrics["frames"] is None:  # no offscreen GL here: one warning, the rest written
        assert "no frames: offscreen rendering is not available" in result.stderr
    else:  # the contact sheet and the motion of the first start, rendered by MuJoCo
        assert metrics["frames"] == ["frames.png", "motion.gif"]
        assert (out / "frames.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / "motion.gif").read_bytes()[:6] == b"GIF89a"
        from PIL import Image

        sheet = np.asarray(Image.open(out / "frames.png"))
        assert sheet.shape[:2] == (240 * 3, 320 * 4) and sheet.std() > 10  # not blank


@pytest.mark.parametrize("args, message", [
    (["--starts", "9,0,0"], "start 0: j1 = 9.0 is outside its limits"),
    (["--starts", "0,0,0", "--rate", "300"], "a whole number of physics steps"),
    (["--starts", "0,0,0", "--rate", "0"], "--rate"),
    (["--starts", "0,0,0", "--latency", "-1"], "--latency"),
    (["--starts", "0,0", ], "start"),
])
def test_bad_sim_input_is_exit_2(args, message, runner, tmp_path):
    from treespec.cli import cli

    result = runner.invoke(cli, ["sim", str(ROOT / "examples" / "planar_reach.yaml"), *args,
                                 "--duration", "0.1", "-o", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


def test_without_mujoco_sim_says_what_to_install(runner, tmp_path, monkeypatch):
    import builtins

    from treespec.cli import cli

    real = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco":
            raise ImportError("No module named 'mujoco'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    result = runner.invoke(cli, ["sim", str(ROOT / "examples" / "planar_reach.yaml"), "--starts",
                                 "0,0,0", "-o", str(tmp_path / "o")])
    assert result.exit_code == 2 and "pip install 'treespec[sim]'" in result.output


def test_an_unstable_run_stops_and_keeps_its_log(planar, monkeypatch, tmp_path):
    """A command that turns NaN at tick 10 (MuJoCo then resets its state and counts a
    warning, which would otherwise go on unseen): the run stops at that tick with
    MuJoCo's warning named, the log before it is kept, the rest is NaN."""
    tree, policy = planar
    real = type(policy).step

    def broken(self, rate=1000.0, limited=True):
        inner = real(self, rate, limited)
        calls = {"n": 0}

        class Broken:
            def reset(self, qd=None):
                inner.reset(qd)

            def __call__(self, q, **params):
                calls["n"] += 1
                out = inner(q, **params)
                return out * np.nan if calls["n"] > 10 else out
        return Broken()

    monkeypatch.setattr(type(policy), "step", broken)
    monkeypatch.chdir(tmp_path)
    run = simulate(tree, policy, np.array([[0.3, 0.5, -0.4]]), 0.1, backend="python")[0]
    assert run.unstable_at == 10 and "mjWARN_BADCTRL" in run.warnings
    assert any("CTRL" in m for m in run.messages)
    assert not any(tmp_path.iterdir())  # MuJoCo's MUJOCO_LOG.TXT is not written
    assert np.isfinite(run.q[:11]).all() and np.isnan(run.q[11:]).all()


def test_mujoco_and_treespec_agree_on_contact_at_states(panda):
    """The ball placed on the hand: both MuJoCo's contacts and treespec's check (coal on
    the meshes) say so; the ball far away: neither does."""
    from treespec.apps.scene import CollisionChecker
    from treespec.apps.sim import mujoco_penetrations

    tree, policy = panda
    hand = policy.task("hand", PANDA_Q0)[0]
    for where, touching in ((hand, True), (np.array([2.0, 2.0, 2.0]), False)):
        pvec = tree.params.pack({"obstacle": where})
        depth = mujoco_penetrations(tree, PANDA_Q0[None], pvec)[0]
        assert (depth > 1e-3) == touching
        assert CollisionChecker.from_tree(tree, pvec).collides(PANDA_Q0) == touching
