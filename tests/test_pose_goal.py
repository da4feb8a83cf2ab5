"""Goals given in a runtime pose parameter: one goal moves every leaf, in Python and in C."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import PANDA_ROBOT, assert_located, tree_from_text, validate_edited
from scipy.spatial.transform import Rotation

SPEC = """
treespec: 1
name: pose
""" + PANDA_ROBOT + """parameters:
  goal: [0.5, 0.2, 0.3, 0.0, 1.0, 0.0, 0.0]
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
  left_tip: {parent: root, map: {type: frame_point, frame: panda_leftfinger, offset: [0, 0, 0.05]}}
  hand_z: {parent: root, map: {type: frame_axis, frame: panda_hand, axis: z}}
leaves:
  reach: {node: hand, type: attractor, goal: {pose: $goal}}
  point_z: {node: hand_z, type: attractor, goal: {pose: $goal, axis: [0, 0, 1]}}
  learned_left: {node: left_tip, type: learned, goal: {pose: $goal, offset: [0, 0.04, -0.05]},
                 layers: 2, features: 16, hidden: [16]}
  limits: {node: root, type: joint_limits}
"""
Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


def random_pose(rng) -> np.ndarray:
    quat = rng.normal(size=4)
    return np.concatenate([rng.uniform([0.3, -0.3, 0.2], [0.6, 0.3, 0.6]),
                           quat / np.linalg.norm(quat)])


def test_moving_the_pose_moves_every_goal(rng):
    """Each goal against scipy's rotation of the normalised quaternion (x, y, z, w order)."""
    tree = tree_from_text(SPEC)
    for _ in range(20):
        g = random_pose(rng)
        pvec = tree.params.pack({"goal": g})
        R = Rotation.from_quat([g[4], g[5], g[6], g[3]]).as_matrix()
        assert np.allclose(tree.leaves["reach"].goal.numeric(pvec), g[:3], atol=1e-12)
        assert np.allclose(tree.leaves["point_z"].goal.numeric(pvec), R[:, 2], atol=1e-12)
        assert np.allclose(tree.leaves["learned_left"].goal.numeric(pvec),
                           g[:3] + R @ [0, 0.04, -0.05], atol=1e-12)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_python_native_and_exported_c_agree_as_the_pose_moves(rng, tmp_path):
    from test_export import Exported, build_shared

    tree = tree_from_text(SPEC)
    reference, native = tree.compile(native=False), tree.compile()
    assert native.backend == "c" and native.deployed_c().native  # the learned leaf's own C
    native.export_c(tmp_path)
    c = Exported(build_shared(tmp_path, "pose"), "pose", 7)
    moved = []
    for _ in range(20):
        g = random_pose(rng)
        want = reference(Q, goal=g)
        rc, got_c = c(Q, tree.params.pack({"goal": g}))
        assert rc == 0
        for got in (native(Q, goal=g), got_c):
            assert np.abs(got - want).max() <= 1e-9 * max(1.0, np.abs(want).max())
        moved.append(want)
    assert np.ptp(np.array(moved), axis=0).max() > 0.1  # the goal moved the policy


BAD = {  # the change, the text the error points at, the message
    "non_unit": (("0.0, 1.0, 0.0, 0.0]", "0.0, 1.1, 0.0, 0.0]"), "[0.5, 0.2, 0.3,",
                 "is not of unit length"),
    "length": (("0.5, 0.2, 0.3, 0.0, 1.0, 0.0, 0.0]", "0.5, 0.2, 0.3, 0.0, 1.0, 0.0]"),
               "[0.5, 0.2, 0.3,", "7 numbers"),
    "nan": (("0.0, 1.0, 0.0, 0.0]", "0.0, .nan, 0.0, 0.0]"), ".nan", "finite number"),
    "both": (("{pose: $goal, axis: [0, 0, 1]}", "{pose: $goal, axis: [0, 0, 1], offset: [0, 0, "
              "0]}"), "{pose: $goal, axis", "not both"),
    "unknown": (("goal: {pose: $goal}", "goal: {pose: $gaol}"), "$gaol",
                "did you mean 'goal'?"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_goal_pose_is_located(case, runner, tmp_path):
    (old, new), needle, message = BAD[case]
    result, text, spec = validate_edited(runner, tmp_path, SPEC, old, new)
    assert_located(result, text, needle, spec, message)


RUNTIME_BAD = {"non_unit": [0.5, 0.2, 0.3, 0.0, 1.1, 0.0, 0.0],
               "zero": [0.5, 0.2, 0.3, 0.0, 0.0, 0.0, 0.0],
               "nan": [0.5, 0.2, 0.3, 0.0, float("nan"), 0.0, 0.0],
               "length": [0.5, 0.2, 0.3, 0.0, 1.0, 0.0]}


@pytest.mark.parametrize("case", sorted(RUNTIME_BAD))
def test_a_bad_runtime_goal_pose_is_refused(case, runner, tmp_path):
    """At call time (the policy) and on the command line (exit 2, naming --param)."""
    from treespec.cli import cli
    from treespec.errors import TreespecError

    policy = tree_from_text(SPEC).compile(native=False)
    bad = RUNTIME_BAD[case]
    with pytest.raises(TreespecError, match="goal"):
        policy(Q, goal=bad)
    good = [0.5, 0.2, 0.3, 0.0, 0.0, 1.0, 0.0]
    assert np.isfinite(policy(Q, goal=good)).all()
    if len(bad) == 7:  # per state in a batch: every row is checked
        with pytest.raises(TreespecError, match="goal"):
            policy.batch(np.tile(Q, (3, 1)), goal=np.array([good, bad, good]))
    spec = tmp_path / "pose.yaml"
    spec.write_text(SPEC)
    value = ",".join(str(x) for x in bad)
    result = runner.invoke(cli, ["rollout", str(spec), "--q0", ",".join(map(str, Q)),
                                 "--duration", "0.02", "--param", f"goal={value}",
                                 "-o", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert "--param" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "rollout.npz").exists()
