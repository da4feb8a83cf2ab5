"""The deployable block-structured policy equals the single SX graph of the tree."""

from __future__ import annotations

import numpy as np
import yaml
from conftest import PANDA_ROBOT, ROOT, tree_from_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_least_squares import random_trees

from treespec import load
from treespec.backend.blocks import anchor, deploy_functions, partition


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_trees(), st.integers(1, 4))
def test_blocks_match_single_graph(case, size):
    spec, _, q = case
    tree = tree_from_text(yaml.safe_dump(spec))
    policy = tree.compile(native=False)
    deployed = deploy_functions(tree, size)
    P = tree.params.defaults
    qd = np.asarray(deployed["c_policy"](q, P)).ravel()
    ref = policy(q)
    assert np.linalg.norm(qd - ref) <= 1e-10 * max(np.linalg.norm(ref), 1e-6)
    phi = float(deployed["c_potential"](q, P))
    assert abs(phi - policy.potential(q)) <= 1e-10 * max(abs(phi), 1.0)


def test_partition_groups_leaves_by_anchor():
    tree = load(ROOT / "benchmarks" / "panda_reach_points.yaml")
    groups = partition(tree, 2)
    assert sorted(k for g in groups for k in g) == sorted(tree.leaves)
    assert all(len(g) <= 2 for g in groups)
    anchors = [anchor(tree, tree.leaves[k].node) for g in groups for k in g]
    # each anchor's leaves are contiguous in the block order
    seen = []
    for a in anchors:
        if not seen or seen[-1] != a:
            assert a not in seen
            seen.append(a)
    assert anchor(tree, "hand_clear") == "hand" and anchor(tree, "root") == "root"


def test_multi_block_deployment_with_frame_anchors_matches_the_single_graph(rng):
    """The point-barrier Panda (frame nodes as anchors, leaves below them and on the root) cut
    into blocks of 1, 2 and 5 leaves: the blocks' pullback from the anchors equals the
    single graph's to 1e-12, at random configurations and parameters."""
    tree = load(ROOT / "benchmarks" / "panda_reach_points.yaml")
    assert {anchor(tree, tree.leaves[k].node) for k in tree.leaves} - {"root"}  # frames
    policy = tree.compile(native=False)
    for size in (1, 2, 5):
        assert len(partition(tree, size)) > 1
        deployed = deploy_functions(tree, size)
        for _ in range(10):
            q = rng.uniform(tree.robot.lower, tree.robot.upper)
            P = tree.params.defaults + rng.normal(scale=0.05, size=tree.params.size)
            ref = np.asarray(policy.functions["policy"](q, P)).ravel()
            got = np.asarray(deployed["c_policy"](q, P)).ravel()
            assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), size
            phi_ref = float(policy.functions["potential"](q, P))
            assert abs(float(deployed["c_potential"](q, P)) - phi_ref) <= \
                1e-12 * max(1.0, abs(phi_ref))


def test_each_edge_is_built_once_though_two_blocks_need_it(monkeypatch):
    """An affine node under the hand carries 13 obstacle nodes, so its leaves fill two
    blocks of 12: the blocks and the whole graph call one edge Function
    per map, whose expression is built once, and the deployed policy equals the graph's."""
    obstacles = "".join(
        f"  d{i}: {{parent: shifted, map: {{type: sphere_distance, "
        f"center: [0.5, {0.1 * i - 0.6:.2f}, 0.4], radius: 0.05}}}}\n" for i in range(13))
    leaves = "".join(f"  avoid{i}: {{node: d{i}, type: obstacle}}\n" for i in range(13))
    tree = tree_from_text(f"""
treespec: 1
name: shared_edge
{PANDA_ROBOT}nodes:
  hand: {{parent: root, map: {{type: frame_point, frame: panda_hand}}}}
  shifted: {{parent: hand, map: {{type: affine, A: [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                                  b: [0.0, 0.0, 0.1]}}}}
{obstacles}leaves:
{leaves}""")
    built: dict[str, int] = {}  # node -> how many times its edge's expression was built

    def counting(name, edge):
        def expression(x, P):
            built[name] = built.get(name, 0) + 1
            return type(edge).expression(edge, x, P)
        return expression

    for node in tree.task_nodes():
        if not node.edge.from_config:
            monkeypatch.setattr(node.edge, "expression", counting(node.name, node.edge))
    groups = partition(tree)
    assert [len(g) for g in groups] == [12, 1]
    deployed = deploy_functions(tree)
    policy = tree.compile(native=False)
    q = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.6])
    P = tree.params.defaults
    ref = np.asarray(policy.functions["policy"](q, P)).ravel()
    got = np.asarray(deployed["c_policy"](q, P)).ravel()
    assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
    assert built == {"shifted": 1, **{f"d{i}": 1 for i in range(13)}}
