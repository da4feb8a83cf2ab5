"""The policy object: backends agree, batches equal single calls, parameters work."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from treespec import TreespecError, load


@pytest.fixture(scope="module")
def tree():
    return load(ROOT / "examples" / "panda_reach.yaml")


@pytest.fixture(scope="module")
def policy(tree):
    return tree.compile()


def inside(rng, tree, n):
    """n random configurations strictly inside the joint limits' barrier margins."""
    lo, hi = tree.robot.lower + 0.1, tree.robot.upper - 0.1
    return rng.uniform(lo, hi, size=(n, tree.robot.dof))


def test_native_backend_is_used_and_agrees_with_casadi(tree, policy, rng):
    assert policy.backend == "c"
    vm = tree.compile(native=False)
    assert vm.backend == "casadi"
    Q = inside(rng, tree, 200)
    for q in Q:
        assert np.abs(policy(q) - vm(q)).max() <= 1e-12 * max(1, np.abs(vm(q)).max())
    ref = vm.batch(Q)
    assert np.abs(policy.batch(Q) - ref).max() <= 1e-12 * max(1, np.abs(ref).max())


def test_batch_equals_single_calls(policy, rng):
    Q = rng.uniform(-1, 1, size=(100, 7))
    single = np.stack([policy(q) for q in Q])
    assert np.array_equal(policy.batch(Q), single)


def test_parameters_by_name(policy, rng):
    q = rng.uniform(-1, 1, size=7)
    default = policy(q)
    assert np.array_equal(policy(q, target=[0.5, 0.3, 0.35 - 0.05 + 0.05]),
                          policy(q, target=[0.5, 0.3, 0.35]))
    moved = policy(q, target=[0.2, -0.4, 0.6])
    assert np.abs(moved - default).max() > 1e-3
    assert np.array_equal(policy(q), default)  # the defaults are restored after an override
    targets = rng.uniform(-0.5, 0.5, size=(5, 3))
    Q = np.tile(q, (5, 1))
    per_state = policy.batch(Q, target=targets)
    for k in range(5):
        assert np.array_equal(per_state[k], policy(q, target=targets[k]))


def test_bad_parameters_are_clear_errors(policy):
    with pytest.raises(TreespecError, match="unknown parameter 'targte'.*did you mean 'target'"):
        policy(np.zeros(7), targte=[0, 0, 0])
    with pytest.raises(TreespecError, match="'target' has size 3, got 2"):
        policy(np.zeros(7), target=[0, 0])
    with pytest.raises(TreespecError, match="'target' must be numbers"):
        policy(np.zeros(7), target=["a", "b", "c"])
    Q = np.zeros((5, 7))  # the batch's parameters go through the same checks
    with pytest.raises(TreespecError, match="unknown parameter 'targte'"):
        policy.batch(Q, targte=np.zeros((5, 3)))
    with pytest.raises(TreespecError, match=r"'target' per state must have shape \(5, 3\); "
                                            r"got \(4, 3\)"):
        policy.batch(Q, target=np.zeros((4, 3)))
    with pytest.raises(TreespecError, match="'target' has size 3, got 2"):
        policy.batch(Q, target=[0, 0])


def test_terms_and_leaves_sum_to_root(tree, policy, rng):
    """M_r and p_r are the sums of the pulled-back leaves; qd solves the regularized system."""
    q = inside(rng, tree, 1)[0]
    M, p = policy.terms(q)
    leaves = [policy.leaf(n, q) for n in policy.manifest["leaves"]]
    assert np.allclose(sum(lp for lp, _ in leaves), p, rtol=1e-12, atol=1e-12)
    assert np.allclose(sum(lM for _, lM in leaves), M, rtol=1e-12, atol=1e-12)
    qd = np.linalg.solve(M + 0.02 * np.eye(7), p)
    assert np.allclose(policy(q), qd, rtol=1e-10, atol=1e-12)


def test_natural_gradient_closure(tree, policy, rng):
    """p_r = -grad Phi_r (the theorem's closure), checked by finite differences."""
    from conftest import central_jacobian

    for q in inside(rng, tree, 20):
        grad = central_jacobian(lambda x: np.array([policy.potential(x)]), q)[0]
        _, p = policy.terms(q)
        assert np.allclose(p, -grad, rtol=1e-6, atol=1e-7)


def test_repr_and_summary(tree, policy):
    assert "panda_reach" in repr(policy) and "backend=c" in repr(policy)
    s = tree.summary()
    assert "hand [3] <- root: frame_point(panda_hand)" in s
    assert "example-robot-data panda_description/urdf/panda.urdf" in s
