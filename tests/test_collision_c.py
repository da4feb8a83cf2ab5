"""The collision leaves' C (collision_c.py) against their CasADi graph, pair by pair."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import EXAMPLES, tree_from_text

from treespec import load
from treespec.backend.blocks import deploy_functions
from treespec.backend.collision_c import fast_collisions

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler")
SPEC = next(p for p in EXAMPLES if p.stem == "panda_collision")
REST = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])


@pytest.fixture(scope="module")
def policies():
    tree = load(SPEC)
    return tree, tree.compile(), tree.compile(native=False)


def random_scene(tree, rng, n: int):
    """States and parameters that bring many pairs within their cutoff, some inside."""
    Q = rng.uniform(tree.robot.lower, tree.robot.upper, (n, tree.robot.dof))
    Q[: n // 2] = REST + rng.normal(0.0, 0.5, (n // 2, tree.robot.dof))
    params = []
    for _ in range(n):
        params.append({"table_at": [0.55, 0.0, 0.2] + rng.normal(0.0, [0.1, 0.1, 0.15]),
                       "pipe_rpy": rng.uniform(-3.0, 3.0, 3)})
    return Q, params


@needs_cc
def test_the_c_of_a_collision_leaf_matches_its_casadi_graph(policies, rng):
    tree, fast, reference = policies
    assert fast.backend == "c" and fast.deployed_c().native
    Q, params = random_scene(tree, rng, 120)
    group = tree.groups["keep_out"]
    active = inside = 0
    # the kernels' potential, through CasADi's virtual machine calling their C
    c_potential = deploy_functions(tree, collision_functions=fast_collisions(tree)[0]
                                   )["c_potential"]
    for q, par in zip(Q, params, strict=True):
        want = reference(q, **par)
        got = fast(q, **par)
        assert np.abs(got - want).max() <= 1e-9 * max(1.0, np.abs(want).max()), (q, par)
        d, _ = reference.distances("keep_out", q, **par)
        cut = np.array([p.cutoff for p in group.pairs])
        active += int((d < cut).sum())
        inside += int((d < 0).sum())
        phi = float(c_potential(q, fast.params.pack(par)))
        assert phi == pytest.approx(reference.potential(q, **par), rel=1e-10, abs=1e-12)
    assert active >= 200 and inside >= 10  # the pairs' barriers, not only the attractor


@needs_cc
def test_self_collision_only_bodies_and_no_objects_match(rng):
    """A leaf with no objects, whose self-collision pair names a body outside its list."""
    text = SPEC.read_text().replace("bodies: all, obstacles: all,", "bodies: [panda_hand], "
                                    "obstacles: [],").replace("[[panda_hand, panda_link3]]",
                                                               "[[panda_hand, panda_link4]]")
    tree = tree_from_text(text, SPEC.parent)
    group = tree.groups["keep_out"]
    assert set(group.bodies) == {"panda_hand", "panda_link4"} and group.obstacles == []
    fast, reference = tree.compile(), tree.compile(native=False)
    assert fast.backend == "c"
    Q = rng.uniform(tree.robot.lower, tree.robot.upper, (100, tree.robot.dof))
    Q[:, 3] = rng.uniform(-3.0, -2.6, 100)  # the elbow folded: the hand near the upper arm
    near = 0
    for q in Q:
        want = reference(q)
        assert np.abs(fast(q) - want).max() <= 1e-9 * max(1.0, np.abs(want).max())
        near += int((reference.distances("keep_out", q)[0] < 0.08).any())
    assert near >= 5


@needs_cc
def test_a_failed_collision_build_falls_back_with_a_warning(monkeypatch, tmp_path):
    from treespec.errors import TreespecWarning

    monkeypatch.setenv("TREESPEC_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")
    tree = load(SPEC)
    with pytest.warns(TreespecWarning, match="virtual machine"):
        policy = tree.compile()
    assert policy.backend == "casadi" and "'false' failed" in policy.native_message
    q = REST
    assert np.isfinite(policy(q)).all()


def test_a_saved_collision_policy_loads_without_its_included_files(policies, tmp_path, rng):
    """The spec includes its bodies from another file: the saved spec holds them."""
    from treespec import load_policy

    tree, fast, _ = policies
    fast.save(tmp_path / "saved")
    loaded = load_policy(tmp_path / "saved")
    assert loaded.pair_names("keep_out") == fast.pair_names("keep_out")
    Q, params = random_scene(tree, rng, 10)
    for q, par in zip(Q, params, strict=True):
        assert np.array_equal(loaded(q, **par), fast(q, **par))
