"""The deployable block-structured policy equals the single SX graph of the tree."""

from __future__ import annotations

import numpy as np
import yaml
from conftest import ROOT, tree_from_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_least_squares import random_trees

from treespec import load
from treespec.blocks import anchor, deploy_functions, partition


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
    tree = load(ROOT / "examples" / "panda_reach.yaml")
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
