"""Every kind of spec error: exit status 2, a located message, no traceback."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from treespec.cli import cli

PANDA = ("robot: {urdf: panda, joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, "
         "panda_joint5, panda_joint6, panda_joint7]}")
HEADER = f"treespec: 1\nname: bad\n{PANDA}\nparameters: {{target: [0.5, 0.0, 0.4], r: 0.1}}\n"
HAND = "  hand: {parent: root, map: {type: frame_point, frame: panda_hand}}\n"
REACH = "leaves:\n  reach: {node: hand, type: attractor, goal: $target}\n"

CASES = {  # name: (spec text, where the error must point, dotted path, message)
    "yaml_syntax": ("treespec: 1\nname: x\nrobot: {dof: 2\n", None, "", "YAML syntax error"),
    "duplicate_key": ("treespec: 1\nname: x\nname: y\n", "name: y", "name", "duplicate key"),
    "unknown_version": ("treespec: 7\nname: x\n", "7", "treespec", "unknown format version 7"),
    "missing_version": ("name: x\n", "name", "", "missing 'treespec: 1'"),
    "unknown_field": (HEADER + "nodes:\n" + HAND + REACH + "colour: red\n", "colour", "colour",
                      "unknown field 'colour'"),
    "missing_field": (HEADER + "nodes:\n" + HAND + "leaves:\n  reach: {node: hand, type: attractor}\n",
                      "{node: hand, type: attractor}", "leaves.reach",
                      "missing required field 'goal'"),
    "wrong_type": (HEADER + "nodes:\n" + HAND +
                   "leaves:\n  reach: {node: hand, type: attractor, goal: $target, gain: fast}\n",
                   "fast", "leaves.reach.gain", "valid number"),
    "unknown_leaf_type": (HEADER + "nodes:\n" + HAND + "leaves:\n  reach: {node: hand, type: atractor}\n",
                          "atractor", "leaves.reach.type", "did you mean 'attractor'?"),
    "unknown_map_type": (HEADER + "nodes:\n  hand: {parent: root, map: {type: frame_pt, frame: x}}\n"
                         + REACH, "frame_pt", "nodes.hand.map.type",
                         "known: frame_point, frame_axis"),
    "non_positive_gain": (HEADER + "nodes:\n" + HAND +
                          "leaves:\n  reach: {node: hand, type: attractor, goal: $target, gain: 0}\n",
                          "0}", "leaves.reach.gain", "greater than 0, found 0"),
    "non_positive_metric": (HEADER + "nodes:\n" + HAND +
                            "leaves:\n  reach: {node: hand, type: attractor, goal: $target, "
                            "metric: -1}\n", "-1", "leaves.reach.metric", "greater than 0"),
    "unknown_parent": (HEADER + "nodes:\n" + HAND +
                       "  clear: {parent: hnd, map: {type: sphere_distance, center: $target}}\n"
                       + REACH, "hnd", "nodes.clear.parent", "unknown node 'hnd'; known: root, "
                       "hand, clear; did you mean 'hand'?"),
    "unknown_frame": (HEADER + "nodes:\n  hand: {parent: root, map: {type: frame_point, "
                      "frame: panda_hnd}}\n" + REACH, "panda_hnd", "nodes.hand.map.frame",
                      "did you mean 'panda_hand'?"),
    "unknown_joint": ("treespec: 1\nname: x\nrobot: {urdf: panda, joints: [panda_joint1, "
                      "panda_jiont2]}\nleaves:\n  r: {node: root, type: regularizer}\n",
                      "panda_jiont2", "robot.joints[1]", "did you mean 'panda_joint2'?"),
    "unknown_parameter": (HEADER + "nodes:\n" + HAND +
                          "leaves:\n  reach: {node: hand, type: attractor, goal: $targt}\n",
                          "$targt", "leaves.reach.goal", "unknown parameter '$targt'"),
    "unknown_leaf_node": (HEADER + "nodes:\n" + HAND +
                          "leaves:\n  reach: {node: hands, type: attractor, goal: $target}\n",
                          "hands", "leaves.reach.node", "did you mean 'hand'?"),
    "cycle": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n"
              "  a: {parent: b, map: {type: affine, A: [[1, 0]]}}\n"
              "  b: {parent: a, map: {type: affine, A: [[1]]}}\n"
              "leaves:\n  r: {node: a, type: regularizer}\n", "b, map", "nodes.a.parent",
              "cycle (a -> b -> a)"),
    "self_parent": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n"
                    "  a: {parent: a, map: {type: affine, A: [[1, 0]]}}\n"
                    "leaves:\n  r: {node: a, type: regularizer}\n", "a, map", "nodes.a.parent",
                    "its own parent"),
    "goal_size": (HEADER + "nodes:\n" + HAND +
                  "leaves:\n  reach: {node: hand, type: attractor, goal: [1, 2]}\n",
                  "[1, 2]", "leaves.reach.goal", "must have 3 entries"),
    "param_size": (HEADER + "nodes:\n" + HAND +
                   "leaves:\n  reach: {node: hand, type: attractor, goal: $r}\n",
                   "$r}", "leaves.reach.goal", "must have 3 entries to match the node's "
                   "dimension, found 1 (parameter '$r')"),
    "center_size": (HEADER + "nodes:\n" + HAND +
                    "  clear: {parent: hand, map: {type: sphere_distance, center: [0, 0]}}\n"
                    + REACH, "[0, 0]", "nodes.clear.map.center", "must have 3 entries"),
    "affine_columns": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n"
                       "  a: {parent: root, map: {type: affine, A: [[1, 0, 0]]}}\n"
                       "leaves:\n  r: {node: a, type: regularizer}\n", "[[1, 0, 0]]",
                       "nodes.a.map.A", "2 entries (the parent's dimension)"),
    "obstacle_dim": (HEADER + "nodes:\n" + HAND + "leaves:\n  o: {node: hand, type: obstacle}\n",
                     "hand, type: obstacle", "leaves.o.node",
                     "needs a 1-D distance node; 'hand' has dimension 3"),
    "frame_under_node": (HEADER + "nodes:\n" + HAND + "  tip: {parent: hand, map: "
                         "{type: frame_point, frame: panda_hand}}\n" + REACH,
                         "{type: frame_point, frame: panda_hand}}\n" + REACH[:6],
                         "nodes.tip.map", "parent must be 'root'"),
    "limits_off_root": (HEADER + "nodes:\n" + HAND + "leaves:\n  l: {node: hand, type: "
                        "joint_limits}\n", "hand, type: joint", "leaves.l.node", "must be 'root'"),
    "expression_call": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n  e: {parent: root, map: "
                        "{type: expression, expr: [\"x[0] + __import__('os')\"]}}\n"
                        "leaves:\n  r: {node: e, type: regularizer}\n", "\"x[0]",
                        "nodes.e.map.expr[0]", "unknown function '__import__'"),
    "expression_attribute": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n  e: {parent: root, "
                             "map: {type: expression, expr: [\"x.real\"]}}\nleaves:\n"
                             "  r: {node: e, type: regularizer}\n", "\"x.real",
                             "nodes.e.map.expr[0]", "'x.real' is not allowed"),
    "expression_index": ("treespec: 1\nname: x\nrobot: {dof: 2}\nnodes:\n  e: {parent: root, "
                         "map: {type: expression, expr: [\"x[2]\"]}}\nleaves:\n"
                         "  r: {node: e, type: regularizer}\n", "\"x[2]", "nodes.e.map.expr[0]",
                         "index 2 out of range"),
    "unknown_potential": ("treespec: 1\nname: x\nrobot: {dof: 2}\nleaves:\n"
                          "  f: {node: root, type: learned, goal: [0, 0], potential: sofy}\n",
                          "sofy", "leaves.f.potential", "'quadratic' or 'soft'"),
    "unknown_metric_form": ("treespec: 1\nname: x\nrobot: {dof: 2}\nleaves:\n"
                            "  f: {node: root, type: learned, goal: [0, 0], "
                            "metric_form: isotropic}\n",
                            "isotropic", "leaves.f.metric_form", "'cholesky' or 'goal_isotropic'"),
    "unknown_robot": ("treespec: 1\nname: x\nrobot: {urdf: pandaa}\nleaves:\n"
                      "  r: {node: root, type: regularizer}\n", "pandaa", "robot.urdf",
                      "did you mean 'panda'?"),
    "missing_urdf": ("treespec: 1\nname: x\nrobot: {urdf: nothere.urdf}\nleaves:\n"
                     "  r: {node: root, type: regularizer}\n", "nothere", "robot.urdf",
                     "URDF file not found"),
    "broken_urdf": ("treespec: 1\nname: x\nrobot: {urdf: broken.urdf}\nleaves:\n"
                    "  r: {node: root, type: regularizer}\n", "broken.urdf", "robot.urdf",
                    "the URDF does not parse"),
    "floating_base": ("treespec: 1\nname: x\nrobot: {urdf: floating.urdf}\nleaves:\n"
                      "  r: {node: root, type: regularizer}\n", "floating.urdf", "robot.urdf",
                      "makes a floating base"),
}


def position(text: str, needle: str) -> tuple[int, int]:
    """1-based line and column of the first occurrence of ``needle`` in ``text``."""
    offset = text.index(needle)
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


@pytest.mark.parametrize("case", sorted(CASES))
def test_spec_error_is_located(case, runner, tmp_path):
    text, needle, path, message = CASES[case]
    line, col = position(text, needle) if needle else (text.count("\n") + 1, 1)
    spec = tmp_path / "spec.yaml"
    spec.write_text(text)
    for urdf in ("broken.urdf", "floating.urdf"):
        (tmp_path / urdf).write_text((__import__("pathlib").Path(__file__).parent / "data" /
                                      urdf).read_text())
    result = runner.invoke(cli, ["validate", str(spec)])
    assert result.exit_code == 2, result.output
    first = result.stderr.splitlines()[0]
    where = f"{spec}:{line}:{col}: " + (f"{path}: " if path else "")
    assert first.startswith(where), first
    assert message in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_several_errors_reported_together(runner, tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(HEADER + "nodes:\n" + HAND + "leaves:\n"
                    "  a: {node: hand, type: attractor, goal: [1]}\n"
                    "  b: {node: nowhere, type: regularizer}\n")
    result = runner.invoke(cli, ["validate", str(spec)])
    assert result.exit_code == 2
    lines = result.stderr.splitlines()
    assert len(lines) == 2
    text = spec.read_text()
    assert lines[0].startswith("{}:{}:{}: leaves.a.goal:".format(spec, *position(text, "[1]")))
    assert lines[1].startswith("{}:{}:{}: leaves.b.node: unknown node 'nowhere'".format(
        spec, *position(text, "nowhere")))


def test_command_line_exit_status_and_no_traceback(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(textwrap.dedent(CASES["broken_urdf"][0]))
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'>")
    proc = subprocess.run([sys.executable, "-m", "treespec.cli", "validate", str(spec)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.startswith(f"{spec}:3:15: robot.urdf: the URDF does not parse")
    assert "Traceback" not in proc.stderr and "Error:" not in proc.stderr


def test_missing_spec_file(runner, tmp_path):
    result = runner.invoke(cli, ["validate", str(tmp_path / "none.yaml")])
    assert result.exit_code == 2
    assert "cannot read the spec" in result.stderr
