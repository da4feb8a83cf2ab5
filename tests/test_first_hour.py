"""What a new user meets in the first hour: messages that say what to do, and the
round trips they try (issue 31, "a first hour without surprises")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import LEARN, write_learn
from hostile import assert_refused, cli

from treespec.errors import did_you_mean

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("text,words", [
    ("paramters: {}\n", "unknown field 'paramters'; known: treespec, name, robot, parameters"),
    ("leaves:\n  p: {node: root, type: posture, metrc: 1.0}\n",
     "leaves.p.metrc: unknown field 'metrc'; known: type, node, rest, gain, metric; did you "
     "mean 'metric'?"),
    ("nodes:\n  t: {parent: root, map: {type: joints, joints: [j1], ofset: 1}}\n",
     "unknown field 'ofset'; known: type, joints"),
])
def test_an_unknown_field_lists_the_fields_of_its_place(planar, text, words):
    base = (planar / "spec.yaml").read_text()
    section = text.split(":", 1)[0] + ":\n"
    if section in base:  # into the spec's own section, as a user would type it
        base = base.replace(section, text, 1)
    else:
        base += text
    (planar / "u.yaml").write_text(base)
    assert_refused(cli(["validate", "u.yaml"], planar), words)


def test_a_long_known_list_starts_with_the_names_like_the_one_given():
    names = [f"link{i}" for i in range(30)] + ["panda_hand", "panda_hand_tcp"]
    text = did_you_mean("panda_hnd", names)
    assert text.startswith("; known: panda_hand, panda_hand_tcp, ")
    assert "(32 in all)" in text and text.endswith("did you mean 'panda_hand'?")


def test_an_unknown_param_name_gets_a_suggestion(planar):
    proc = cli(["rollout", "spec.yaml", "--q0", "0,0,0", "--param", "gaol=0.1,0.2,0",
                "-o", "r"], planar)
    assert_refused(proc, "unknown parameter 'gaol'; known: goal")
    assert "did you mean 'goal'?" in proc.stderr


def test_a_start_outside_the_limits_is_named_with_a_degrees_hint(planar):
    proc = cli(["rollout", "spec.yaml", "--q0", "0,90,0", "--duration", "0.05", "-o", "r"],
               planar)
    assert proc.returncode == 0, proc.stderr
    assert "1 of 1 starts lie outside the joint limits; start 0: j2 = 90" in proc.stderr
    assert "(degrees? q is in rad)" in proc.stderr


def test_weights_for_a_spec_without_learned_leaves_say_that_first(planar):
    write_learn(planar)
    assert cli(["train", "l.yaml", "--demos", "d.npz", "-o", "w"], planar).returncode == 0
    proc = cli(["compile", "spec.yaml", "--weights", "w/weights.safetensors", "-o", "c"],
               planar)
    assert_refused(proc, "has no learned leaves, so there is nothing to set weights for")


def test_an_untrained_policy_is_named_when_compiled(planar):
    (planar / "l.yaml").write_text(LEARN)
    proc = cli(["compile", "l.yaml", "-o", "c"], planar)
    assert proc.returncode == 0, proc.stderr
    assert "warning: the learned leaves f hold their initial (untrained) weights" in proc.stderr
    plain = cli(["compile", "spec.yaml", "-o", "p"], planar)
    assert plain.returncode == 0 and "untrained" not in plain.stderr


def test_a_rollout_file_is_accepted_as_demonstrations(planar):
    """rollout -> train: each start's trajectory is one demonstration."""
    (planar / "l.yaml").write_text(LEARN)
    proc = cli(["rollout", "l.yaml", "--q0", "0.3,0.2", "--q0", "-0.2,0.4", "--duration", "1",
                "-o", "r"], planar)
    assert proc.returncode == 0, proc.stderr
    proc = cli(["train", "l.yaml", "--demos", "r/rollout.npz", "-o", "w"], planar)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "on 202 states" in proc.stdout  # 2 rollouts of 101 states


@pytest.mark.parametrize("extra,threads", [([], 1), (["--threads", "2"], 2)])
def test_training_threads_are_chosen_and_recorded(planar, extra, threads):
    """One torch thread unless asked (train.threads, --threads), and run.json says so."""
    import json

    write_learn(planar)
    env = {"OMP_NUM_THREADS": ""}
    proc = cli(["train", "l.yaml", "--demos", "d.npz", "-o", "w", *extra], planar, env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((planar / "w" / "run.json").read_text())["threads"] == threads


def test_training_restores_the_callers_thread_count(tmp_path):
    import torch

    import treespec
    from treespec.learn.train import TrainConfig, train

    write_learn(tmp_path)
    tree = treespec.load(tmp_path / "l.yaml")
    before = torch.get_num_threads()
    config = TrainConfig.from_spec(tree.source.spec, threads=2)
    config.progress = False
    train(tree, tmp_path / "d.npz", tmp_path / "w", config)
    assert torch.get_num_threads() == before
    with pytest.raises(Exception, match="threads"):
        TrainConfig.from_spec(tree.source.spec, threads=0)


def test_no_learned_leaves_the_learned_leaves_out(planar):
    import json

    write_learn(planar, ((0.5, 0.2), (-0.4, 0.3)))
    proc = cli(["compile", "l.yaml", "--no-learned", "-o", "c"], planar)
    assert proc.returncode == 0 and "untrained" not in proc.stderr, proc.stderr
    leaves = json.loads((planar / "c" / "manifest.json").read_text())["leaves"]
    assert set(leaves) == {"limits"}
    proc = cli(["rollout", "l.yaml", "--no-learned", "--q0", "0.3,0.2", "--duration", "0.5",
                "-o", "r"], planar)
    assert proc.returncode == 0 and "untrained" not in proc.stderr, proc.stderr
    proc = cli(["demo", "l.yaml", "--no-learned", "-o", "dm", "--duration", "0.5"], planar)
    assert proc.returncode == 0 and "leaves (1)" in proc.stdout, proc.stderr
    proc = cli(["compile", "l.yaml", "--no-learned", "--weights", "x.safetensors", "-o", "c2"],
               planar)
    assert_refused(proc, "give one of the two")
    (planar / "all.yaml").write_text(LEARN.replace("  limits: {node: root, type: posture}\n",
                                                   ""))
    assert_refused(cli(["compile", "all.yaml", "--no-learned", "-o", "c3"], planar),
                   "every leaf is learned")


def test_evaluate_puts_the_hand_designed_default_beside(planar):
    """The planar arm with a learned leaf on its tip, trained on rollouts of the
    hand-designed example (rollout.npz read as demonstrations)."""
    import json

    spec = (planar / "spec.yaml").read_text()
    (planar / "l.yaml").write_text(spec.replace(
        "  limits:", "  flow: {node: tip, type: learned, goal: $goal, layers: 2, features: 8, "
        "hidden: [8]}\n  limits:", 1))
    assert cli(["rollout", "spec.yaml", "--q0", "0.1,0.2,0.1", "--q0", "0.3,0.1,0", "--duration",
                "1", "-o", "demos"], planar).returncode == 0
    proc = cli(["train", "l.yaml", "--demos", "demos/rollout.npz", "-o", "w"], planar)
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = cli(["evaluate", "l.yaml", "--weights", "w/weights.safetensors", "--demos",
                "demos/rollout.npz", "--starts", "0.2,0.2,0.1", "--duration", "1", "-o", "e"],
               planar)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "hand-designed default: position error" in proc.stdout
    report = json.loads((planar / "e" / "metrics.json").read_text())
    assert report["hand_designed"]["position_error"] != report["position_error"]
    assert len(report["hand_designed"]["outcomes"]) == 1


def test_rollout_prints_a_summary(planar):
    proc = cli(["rollout", "spec.yaml", "--q0", "0.1,0.2,0.1", "--q0", "0,0,0", "--duration",
                "2", "-o", "r"], planar)
    assert proc.returncode == 0, proc.stderr
    assert "distance to goal median" in proc.stdout and "joint limits:" in proc.stdout
    assert "potential median" in proc.stdout


def test_robot_lists_joints_links_and_frames(tmp_path):
    proc = cli(["robot", "panda"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "q[3] panda_joint4: revolute, limits [-3.0718, -0.0698]" in out
    assert "panda_finger_joint2: prismatic, mimics panda_finger_joint1" in out
    assert "  panda_link7: mesh link7.stl (" in out and "panda_link8: no collision" in out
    assert "the joints: panda_joint1," in out
    assert_refused(cli(["robot", "pnda"], tmp_path), "did you mean 'panda'?")


def test_every_named_robot_is_a_file_of_example_robot_data():
    from treespec.tree.robot import ROBOTS, robots_dir

    missing = [name for name, path in ROBOTS.items() if not (robots_dir() / path).is_file()]
    assert missing == []


def test_columns_that_are_not_joints_are_named_and_can_be_left_out(planar):
    (planar / "l.yaml").write_text(LEARN)
    t = np.linspace(0, 2, 40)
    rows = np.column_stack([t, np.exp(-t) * 0.5, np.exp(-t) * 0.2, np.ones_like(t), t * 3])
    np.savetxt(planar / "d.csv", rows, delimiter=",", header="t,q0,q1,gripper,force",
               comments="")
    proc = cli(["train", "l.yaml", "--demos", "d.csv", "-o", "w"], planar)
    assert_refused(proc, "unknown joint 'gripper'")
    assert "train.ignore_columns" in proc.stderr
    (planar / "l2.yaml").write_text(LEARN.replace(
        "train: {epochs: 1,", "train: {ignore_columns: [gripper, force], epochs: 1,"))
    proc = cli(["train", "l2.yaml", "--demos", "d.csv", "-o", "w2"], planar)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "on 40 states" in proc.stdout


def test_an_unknown_frame_points_to_the_robot_command(planar):
    text = (planar / "spec.yaml").read_text().replace("frame: link3", "frame: lnk3")
    (planar / "u.yaml").write_text(text)
    proc = cli(["validate", "u.yaml"], planar)
    assert_refused(proc, "unknown frame 'lnk3'; known: ")
    assert "did you mean 'link3'?" in proc.stderr and "`treespec robot <robot>`" in proc.stderr


def test_robots_folder_found_with_and_without_the_usual_layout(monkeypatch):
    """Where the wheels put example-robot-data, and, when that folder is not there, from
    the package's file list: the same folder, holding the Panda's URDF."""
    import importlib.metadata

    from treespec.tree import robot

    robot.robots_dir.cache_clear()
    usual = robot.robots_dir()
    assert (usual / "panda_description" / "urdf" / "panda.urdf").is_file()
    dist = importlib.metadata.distribution("example-robot-data")

    class Elsewhere:
        files = dist.files

        def locate_file(self, path):
            return "/nonexistent/" + str(path)

    monkeypatch.setattr(importlib.metadata, "distribution", lambda name: Elsewhere())
    robot.robots_dir.cache_clear()
    try:
        assert robot.robots_dir() == usual
    finally:
        robot.robots_dir.cache_clear()


STIFF = ("treespec: 1\nname: stiff\nrobot: {dof: 2}\nleaves:\n  to_goal: {node: root, "
         "type: attractor, goal: [1.0, 0.0], gain: 400.0}\n")


@pytest.mark.parametrize("dt, method, fails", [(0.3, "euler", True), (0.002, "rk4", False)])
def test_a_rollout_whose_potential_rises_is_reported_as_a_failure(dt, method, fails, runner,
                                                                  tmp_path):
    """Euler steps too long for a stiff attractor overshoot, and the potential rises
    between steps: the summary says FAILED with where; RK4 at 2 ms does not (at 10 ms,
    gain x dt = 4 is past its stability too)."""
    from treespec.cli import cli

    spec = tmp_path / "stiff.yaml"
    spec.write_text(STIFF)
    result = runner.invoke(cli, ["rollout", str(spec), "--q0", "0,0", "--dt", str(dt),
                                 "--method", method, "--duration", "4", "-o",
                                 str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert ("FAILED: the root potential rose along 1 of 1 rollouts" in result.output) == fails
    if fails:
        assert "at step 8" in result.output


def test_potential_rise_rule_and_its_place_in_success():
    from treespec.apps.metrics import Outcome
    from treespec.apps.summary import potential_rose

    assert not potential_rose([5.0, 3.0, 3.0 + 1e-7, 1.0])  # rounding, relative to 1 + |phi|
    assert potential_rose([5.0, 3.0, 3.01, 1.0]) and potential_rose([1.0, np.nan])
    assert Outcome(True, True, True, {}).success
    assert not Outcome(True, True, True, {}, potential_falls=False).success
