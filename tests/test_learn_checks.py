"""The pre-training report of demonstration states inside or near hand-designed barriers."""

from __future__ import annotations

import numpy as np
from conftest import tree_from_text

from treespec.learn.checks import barrier_hits
from treespec.learn.demos import Demo, save_demos_npz

SPEC = """
treespec: 1
name: checks
robot: {dof: 2, lower: [-1, -1], upper: [1, 1]}
nodes:
  clear: {parent: root, map: {type: sphere_distance, center: [0.3, 0.0], radius: 0.1}}
leaves:
  avoid: {node: clear, type: obstacle, cutoff: 0.1}
  limits: {node: root, type: joint_limits, cutoff: 0.2}
  f: {node: root, type: learned, goal: [0.0, 0.0], layers: 2, features: 8, hidden: [8]}
"""


def _demo() -> Demo:
    t = np.linspace(0, 1, 101)
    q = np.stack([np.linspace(-0.95, 0.6, 101), np.zeros(101)], 1)  # through the obstacle
    return Demo("d0", t, q, np.gradient(q, t, axis=0))


def test_states_near_barriers_are_counted_with_the_worst_one():
    tree = tree_from_text(SPEC)
    demo = _demo()
    hits = {h.barrier: h for h in barrier_hits(tree, [demo])}
    d = np.abs(demo.q[:, 0] - 0.3) - 0.1  # the obstacle's distance, by hand
    avoid = hits["avoid"]
    assert avoid.near == int((d < 0.1).sum()) and avoid.inside == int((d <= 0).sum())
    assert avoid.worst == np.min(d) and avoid.where == f"d0[{int(np.argmin(d))}]"
    lim = hits["limits: q0"]
    gap = np.minimum(demo.q[:, 0] + 1, 1 - demo.q[:, 0])
    assert lim.near == int((gap < 0.2).sum()) and abs(lim.worst - 0.05) < 1e-12
    assert "limits: q1" not in hits  # q1 stays at 0, a whole metre from its limits
    assert "a cutoff of 0.04 would clear them all" in lim.describe()  # 0.8 x 0.05
    assert "would clear" not in avoid.describe()  # some states are inside: no cutoff helps
    assert list(hits)[0] == "avoid"  # the deepest first


def test_train_reports_them_before_it_starts(runner, tmp_path):
    from treespec.cli import cli

    (tmp_path / "s.yaml").write_text(SPEC)
    demo = _demo()
    save_demos_npz(tmp_path / "d.npz", ["q0", "q1"], [(demo.t, demo.q)])
    result = runner.invoke(cli, ["train", str(tmp_path / "s.yaml"), "--demos",
                                 str(tmp_path / "d.npz"), "--epochs", "1", "-o",
                                 str(tmp_path / "o")])
    assert result.exit_code == 0, result.output
    assert "2 hand-designed barriers are active on the demonstrations" in result.stderr
    assert "avoid: " in result.stderr and "inside" in result.stderr


PANDA = """
treespec: 1
name: clear
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
           panda_joint6, panda_joint7]
  locked: {panda_finger_joint1: 0.04}
scene:
  block: {type: box, size: [0.1, 0.1, 0.3], position: [0.55, 0.2, 0.35]}
  far: {type: sphere, radius: 0.05, position: [-0.6, -0.6, 0.2]}
bodies:
  hand: {link: panda_hand, spheres: [{offset: [0, 0, 0.03], radius: 0.07}]}
  wrist: {link: panda_link7, spheres: [{offset: [0, 0, 0.0], radius: 0.07}]}
leaves:
  keep_out: {type: collision, bodies: all, obstacles: all, cutoff: 0.1}
  limits: {node: root, type: joint_limits}
"""


def _panda_demo() -> Demo:
    t = np.linspace(0, 1, 21)
    a = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    b = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    q = a + np.linspace(0, 1, 21)[:, None] * (b - a)
    return Demo("d0", t, q, np.gradient(q, t, axis=0))


def test_clearance_per_object_and_the_cutoff_that_clears_it():
    """The clearance is the smallest pair distance over the states (checked by hand from
    the distances of every pair), the suggestion 0.8 of it when below the cutoff."""
    from treespec.learn.checks import clearances

    tree = tree_from_text(PANDA)
    demo = _panda_demo()
    policy = tree.compile(native=False)
    names = policy.pair_names("keep_out")
    D = np.array([policy.distances("keep_out", q)[0] for q in demo.q])
    rows = {r.obj: r for r in clearances(tree, [demo])}
    for obj in ("block", "far"):
        cols = [k for k, n in enumerate(names) if n.endswith(obj)]
        assert rows[obj].clearance == np.min(D[:, cols])
    block, far = rows["block"], rows["far"]
    assert 0 < block.clearance < 0.1 and block.suggested == float(f"{0.8 * block.clearance:.3g}")
    assert far.clearance > 0.1 and far.suggested == 0.1 and "clear" in far.describe()


def test_clearance_command(runner, tmp_path):
    from treespec.cli import cli

    (tmp_path / "s.yaml").write_text(PANDA)
    demo = _panda_demo()
    save_demos_npz(tmp_path / "d.npz", [f"panda_joint{i}" for i in range(1, 8)],
                   [(demo.t, demo.q)])
    ok = runner.invoke(cli, ["clearance", str(tmp_path / "s.yaml"), "--demos",
                             str(tmp_path / "d.npz")])
    assert ok.exit_code == 0, ok.output
    assert "keep_out / block: clearance" in ok.output and "keep_out: cutoffs: {block: " in \
        ok.output and "far:" not in ok.output.splitlines()[-1]
    for args, message in (([], "no demonstrations"),
                          (["--demos", str(tmp_path / "d.npz"), "--margin", "1.5"], "at most 1")):
        bad = runner.invoke(cli, ["clearance", str(tmp_path / "s.yaml"), *args])
        assert bad.exit_code == 2 and message in bad.stderr and "Traceback" not in bad.stderr
    (tmp_path / "n.yaml").write_text(SPEC)
    none = runner.invoke(cli, ["clearance", str(tmp_path / "n.yaml"), "--demos",
                               str(tmp_path / "d.npz")])
    assert none.exit_code == 2 and "has no collision leaf" in none.stderr
