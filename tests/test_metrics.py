"""Metrics on hand-made trajectories, collision checks, and rollouts batched vs single."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, tree_from_text

from treespec import load
from treespec.apps.metrics import (
    frame_poses,
    orientation_error,
    position_error,
    quaternions,
    within_limits,
)
from treespec.apps.rollout import rollout
from treespec.apps.scene import CollisionChecker
from treespec.cli import cli


def rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_position_error_known_offset():
    t = np.linspace(0, 1, 50)
    p = np.stack([t, t**2, np.zeros_like(t)], 1)
    shifted = p + np.array([0.03, -0.04, 0.0])  # 0.05 m at every sample
    assert position_error(p, shifted) == pytest.approx(0.05, abs=1e-15)
    ramp = p + np.stack([np.zeros_like(t), np.zeros_like(t), 0.1 * t], 1)
    assert position_error(p, ramp) == pytest.approx(0.05, abs=1e-12)  # mean of 0.1 t


def test_orientation_error_known_angles_and_sign():
    angles = np.linspace(0, 1.0, 21)
    q_ref = quaternions(np.stack([rot_z(0.0)] * 21))
    q_rot = quaternions(np.stack([rot_z(a) for a in angles]))
    # arccos(|<q1, q2>|) is half the rotation angle between the frames
    assert orientation_error(q_ref, q_rot) == pytest.approx(np.mean(angles) / 2, abs=1e-12)
    assert orientation_error(q_rot, -q_rot) == pytest.approx(0.0, abs=1e-7)
    flipped = q_rot * np.where(np.arange(21) % 2, -1, 1)[:, None]
    assert orientation_error(q_ref, flipped) == pytest.approx(np.mean(angles) / 2, abs=1e-12)
    assert orientation_error(q_ref, 3.0 * q_rot) == pytest.approx(np.mean(angles) / 2, abs=1e-12)


def test_frame_poses_match_the_compiled_task():
    tree = load(ROOT / "examples" / "panda_reach.yaml")
    policy = tree.compile(native=False)
    rng = np.random.default_rng(0)
    Q = rng.uniform(tree.robot.lower, tree.robot.upper, size=(5, 7))
    P, quats = frame_poses(tree.robot, "panda_hand", Q)
    for q, p, o in zip(Q, P, quats, strict=True):
        z, _ = policy.task("hand", q)  # the hand point is 0.1 m along the hand's z axis
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(o).as_matrix()
        assert np.allclose(p + R @ [0, 0, 0.1], z, atol=1e-12)
    assert within_limits(tree.robot, Q)
    assert not within_limits(tree.robot, Q + np.array([0, 0, 0, 5.0, 0, 0, 0]))


SCENE = """
treespec: 1
name: scene
robot: {urdf: panda, joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
        panda_joint5, panda_joint6, panda_joint7]}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
leaves:
  r: {node: hand, type: attractor, goal: [0.5, 0.0, 0.3]}
scene:
  table: {type: box, size: [1.0, 1.0, 0.1], position: [0.3, 0.0, -0.05]}
  ball: {type: sphere, radius: 0.05, position: [0.6, 0.0, 0.5]}
"""


def test_collision_checker_finds_contacts():
    tree = tree_from_text(SCENE)
    checker = CollisionChecker.from_tree(tree)
    assert checker.scene_names == ["table", "ball"]
    home = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    assert not checker.collides(home)  # link0 stands on the table: its pairs are left out
    assert checker.distance(home) > 0.0
    down = np.array([0.0, 1.5, 0.0, -0.5, 0.0, 1.0, 0.0])  # arm folded into the table
    assert checker.collides(down) and checker.distance(down) < 0.0
    # move the hand point onto the ball's centre: that collides with the ball
    policy = tree.compile(native=False)
    ball = tree_from_text(SCENE.replace("goal: [0.5, 0.0, 0.3]", "goal: [0.6, 0.0, 0.5]"))
    traj = rollout(ball.compile(native=False), home, 6.0, 0.02)
    assert np.linalg.norm(policy.task("hand", traj[-1])[0] - [0.6, 0, 0.5]) < 0.01
    k = checker.first_collision(traj)
    assert k is not None and checker.collides(traj[k]) and not checker.collides(traj[k - 1])


def test_batched_rollouts_equal_single_rollouts():
    tree = load(ROOT / "examples" / "panda_reach.yaml")
    policy = tree.compile()
    rng = np.random.default_rng(1)
    Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]) + rng.uniform(-0.2, 0.2, (4, 7))
    for method in ("rk4", "euler"):
        batched = rollout(policy, Q0, 1.0, 0.02, method)
        for i, q0 in enumerate(Q0):
            single = rollout(policy, q0, 1.0, 0.02, method)
            assert np.array_equal(batched[:, i], single)
    # and single steps by hand: Euler is q + dt pi(q)
    manual = [Q0[0]]
    for _ in range(50):
        manual.append(manual[-1] + 0.02 * policy(manual[-1]))
    assert np.allclose(rollout(policy, Q0[0], 1.0, 0.02, "euler"), manual, atol=1e-15)


def test_rollout_and_evaluate_commands(runner, tmp_path):
    from treespec.learn.demos import save_demos_npz

    spec = ROOT / "examples" / "panda_reach.yaml"
    tree = load(spec)
    policy = tree.compile()
    starts = np.array([[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
                       [0.2, -0.3, 0.0, -2.0, 0.0, 2.0, 0.785]])
    traj = rollout(policy, starts, 2.0, 0.02)
    t = np.arange(traj.shape[0]) * 0.02
    demos = save_demos_npz(tmp_path / "d.npz", tree.robot.joint_names,
                           [(t, traj[:, i]) for i in range(2)])
    np.save(tmp_path / "starts.npy", starts)
    result = runner.invoke(cli, ["rollout", str(spec), "--q0", str(tmp_path / "starts.npy"),
                                 "--duration", "1", "--dt", "0.02", "--demos", str(demos),
                                 "--param", "target=0.45,0.35,0.3", "-o", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    data = np.load(tmp_path / "r" / "rollout.npz")
    assert data["q"].shape == (51, 2, 7) and data["position"].shape == (51, 2, 3)
    assert data["quaternion"].shape == (51, 2, 4) and str(data["frame"]) == "panda_hand"
    assert (tmp_path / "r" / "path.png").is_file() and (tmp_path / "r" / "joints.png").is_file()
    result = runner.invoke(cli, ["evaluate", str(spec), "--demos", str(demos), "--starts",
                                 str(tmp_path / "starts.npy"), "--duration", "6",
                                 "-o", str(tmp_path / "e")])
    assert result.exit_code == 0, result.output
    import json

    report = json.loads((tmp_path / "e" / "metrics.json").read_text())
    # the policy reproduces its own rollouts: errors at integration level only
    assert report["position_error"] < 1e-6 and report["orientation_error"] < 1e-6
    assert report["success_rate"] == 1.0
    bad = runner.invoke(cli, ["rollout", str(spec), "--q0", "1,2", "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "each start needs 7 joint values" in bad.stderr
    bad = runner.invoke(cli, ["rollout", str(spec), "--q0", ",".join(["0"] * 7), "--param",
                              "tgt=1,2,3", "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "unknown parameter 'tgt'; known: target" in bad.stderr


def test_rollout_explain_writes_leaf_shares_and_goal_distances(runner, tmp_path):
    """The shares in explain.csv are each leaf's trace over the root metric's (they sum to
    one, the root metric being the sum of the leaves'), and the reach leaf's distance is
    the hand's distance to the target, both recomputed here from the rollout."""
    spec = ROOT / "examples" / "panda_reach.yaml"
    q0 = "0,-0.3,0,-2.2,0,2.0,0.785"
    result = runner.invoke(cli, ["rollout", str(spec), "--q0", q0, "--duration", "1", "--dt",
                                 "0.02", "--explain", "-o", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "r" / "explain.png").read_bytes()[:4] == b"\x89PNG"
    lines = (tmp_path / "r" / "explain.csv").read_text().splitlines()
    header = lines[0].split(",")
    table = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    tree = load(spec)
    assert header[0] == "t" and [h[6:] for h in header if h.startswith("share_")] == \
        list(tree.leaves)
    shares = table[:, [i for i, h in enumerate(header) if h.startswith("share_")]]
    assert np.allclose(shares.sum(1), 1.0, atol=1e-5)
    traj = np.load(tmp_path / "r" / "rollout.npz")["q"][:, 0]
    policy = tree.compile()
    k = header.index("distance_reach")
    for i in (0, len(table) // 2, len(table) - 1):
        hand = policy.task("hand", traj[i])[0]
        assert table[i, k] == pytest.approx(np.linalg.norm(hand - [0.45, 0.4, 0.3]), rel=1e-5)


def test_time_to_goal_is_the_first_check_within_tolerance():
    from treespec.apps.metrics import goal_errors, time_to_goal

    tree = load(ROOT / "examples" / "panda_reach.yaml")
    policy = tree.compile()
    starts = np.array([[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
                       [0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.785]])
    times = time_to_goal(policy, tree, starts, 4.0, 0.02, 0.02, every=5)
    never = time_to_goal(policy, tree, starts, 4.0, 0.02, 1e-9, every=5)
    assert np.isfinite(times).all() and np.isinf(never).all()
    traj = rollout(policy, starts, 4.0, 0.02)
    for i, t in enumerate(times):
        k = int(round(t / 0.02))
        assert k > 0 and k % 5 == 0
        assert max(goal_errors(policy, tree, traj[k, i]).values()) <= 0.02
        assert max(goal_errors(policy, tree, traj[k - 5, i]).values()) > 0.02
