"""Every edge map: its task Jacobian against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import central_jacobian, tree_from_text

ALL_MAPS = """
treespec: 1
name: all_maps
robot: {urdf: panda, joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
        panda_joint5, panda_joint6, panda_joint7]}
parameters: {c: [0.3, 0.1, 0.5], n: [0.2, 0.0, 1.0], k: 2.0}
nodes:
  point:  {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0.01, 0.02, 0.1]}}
  axis:   {parent: root, map: {type: frame_axis, frame: panda_link5, axis: x}}
  rot:    {parent: root, map: {type: frame_rotation, frame: panda_link7}}
  sphere: {parent: point, map: {type: sphere_distance, center: $c, radius: 0.05}}
  plane:  {parent: point, map: {type: plane_distance, normal: $n, point: [0, 0, 0.2], offset: 0.01}}
  some:   {parent: root, map: {type: joints, joints: [panda_joint2, panda_joint4]}}
  lin:    {parent: point, map: {type: affine, A: [[1, 2, 0], [0, 1, -1]], b: [0.5, 0]}}
  expr:   {parent: lin, map: {type: expression, expr: ["sin(x[0]) * x[1] + k", "x[1]**2 / (1 + x[0]**2)", "atan2(x[1], c[0]) - pi"]}}
  sub:    {parent: rot, map: {type: joints, joints: [0, 4, 8]}}
leaves:
  reg: {node: point, type: regularizer}
"""

NODES = ["point", "axis", "rot", "sphere", "plane", "some", "lin", "expr", "sub"]


@pytest.fixture(scope="module")
def policy():
    return tree_from_text(ALL_MAPS).compile(native=False)


@pytest.mark.parametrize("node", NODES)
def test_task_jacobian_matches_finite_differences(policy, node, rng):
    for _ in range(10):
        q = rng.uniform(-1.5, 1.5, size=7)
        _, J = policy.task(node, q)
        J_fd = central_jacobian(lambda x: policy.task(node, x)[0], q)
        assert J.shape == J_fd.shape
        assert np.abs(J - J_fd).max() <= 1e-7 * max(1.0, np.abs(J_fd).max())


def test_map_values_by_hand(policy, rng):
    """Values that follow from the others by a formula written in the test."""
    q = rng.uniform(-1.5, 1.5, size=7)
    x, _ = policy.task("point", q)
    assert policy.task("sphere", q)[0][0] == pytest.approx(
        np.linalg.norm(x - [0.3, 0.1, 0.5]) - 0.05, abs=1e-14)
    n = np.array([0.2, 0.0, 1.0])
    assert policy.task("plane", q)[0][0] == pytest.approx(
        n @ (x - [0, 0, 0.2]) / np.linalg.norm(n) - 0.01, abs=1e-14)
    lin = np.array([[1, 2, 0], [0, 1, -1]]) @ x + [0.5, 0]
    assert np.allclose(policy.task("lin", q)[0], lin, atol=1e-14)
    e = policy.task("expr", q)[0]
    assert np.allclose(e, [np.sin(lin[0]) * lin[1] + 2.0, lin[1] ** 2 / (1 + lin[0] ** 2),
                           np.arctan2(lin[1], 0.3) - np.pi], atol=1e-13)
    R = policy.task("rot", q)[0].reshape(3, 3)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-13)
    assert np.allclose(policy.task("sub", q)[0], R[[0, 1, 2], [0, 1, 2]], atol=1e-15)
    assert np.allclose(policy.task("some", q)[0], q[[1, 3]])
    axis, _ = policy.task("axis", q)
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-13)


def test_parameters_change_maps(policy, rng):
    q = rng.uniform(-1.5, 1.5, size=7)
    x, _ = policy.task("point", q)
    d, _ = policy.task("sphere", q, c=[0.0, 0.0, 0.0])
    assert d[0] == pytest.approx(np.linalg.norm(x) - 0.05, abs=1e-14)


def test_expression_binds_only_the_parameters_it_names():
    """An expression node's environment slices a parameter from the vector only when one
    of its expressions names it (its cost does not grow with the spec's other parameters)."""
    import casadi as ca

    tree = tree_from_text(ALL_MAPS)
    edge = tree.nodes["expr"].map
    env = edge._env(ca.SX.sym("x", 2), ca.SX.sym("P", tree.params.size))
    assert set(env) == {"x"}
    for t in edge.trees:
        edge.translator.build(t, env)
    assert set(env) == {"x", "k", "c"}  # not n
