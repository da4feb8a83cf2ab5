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


def test_the_native_library_leaves_the_potential_out(policy, rng):
    """The fast path builds the deployed C with TREESPEC_POLICY_ONLY: the library has the
    policy and not the potential (which Python evaluates through CasADi); the same text
    without the macro, as the export builds it, has both."""
    import ctypes

    from treespec.backend.native import compile_shared

    name = f"{policy.name}_casadi_potential"
    lib = ctypes.CDLL(str(policy._native._lib._name))
    assert hasattr(lib, f"{policy.name}_casadi_policy") and not hasattr(lib, name)
    text = policy.deployed_c().text
    assert text.count("#ifndef TREESPEC_POLICY_ONLY") == 1
    full = ctypes.CDLL(str(compile_shared("potential_check", text, ("-O0",))))
    assert hasattr(full, name)
    q = inside(rng, policy._tree, 1)[0]
    assert np.isfinite(policy.potential(q))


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
    with pytest.raises(TreespecError, match="'target' must be real numbers"):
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


def test_prepared_parameters_equal_parameters_by_name(tree, policy, rng):
    """policy(q, P) with P = policy.parameters(...) gives the call by name, on the C and
    the CasADi path, single and batched; update() changes P in place."""
    vm = tree.compile(native=False)
    Q = inside(rng, tree, 20)
    for p in (policy, vm):
        P = p.parameters(target=[0.2, -0.4, 0.6])
        for q in Q[:5]:
            assert np.array_equal(p(q, P), p(q, target=[0.2, -0.4, 0.6]))
        assert np.array_equal(p.batch(Q, P), p.batch(Q, target=[0.2, -0.4, 0.6]))
        assert np.array_equal(p(Q[0], p.parameters()), p(Q[0]))
        same = P.update(target=np.array([0.1, 0.1, 0.5]))
        assert same is P
        assert np.array_equal(p(Q[0], P), p(Q[0], target=[0.1, 0.1, 0.5]))
        np.testing.assert_array_equal(P.vector, p.params.pack({"target": [0.1, 0.1, 0.5]}))
        assert "target=[0.1, 0.1, 0.5]" in repr(P)
    assert np.abs(policy(Q[0], policy.parameters(target=[0.1, 0.1, 0.5]))
                  - vm(Q[0], target=[0.1, 0.1, 0.5])).max() <= 1e-12


def test_prepared_parameters_are_checked(tree, policy):
    q = np.zeros(7)
    with pytest.raises(TreespecError, match="unknown parameter 'targte'"):
        policy.parameters(targte=[0, 0, 0])
    P = policy.parameters()
    with pytest.raises(TreespecError, match="'target' has size 3, got 2"):
        P.update(target=[0, 0])
    np.testing.assert_array_equal(P.vector, policy.params.defaults)  # a refused update
    with pytest.raises(TreespecError, match="unknown parameter 'targte'"):
        P.update(target=[0.1, 0.1, 0.1], targte=[0, 0, 0])  # the valid one is not written
    np.testing.assert_array_equal(P.vector, policy.params.defaults)
    with pytest.raises(TreespecError, match="must be a Parameters object.*got list"):
        policy(q, [0.1, 0.2, 0.3])
    # the same tree's policies share the layout; another spec's is refused
    assert np.array_equal(policy(q, tree.compile(native=False).parameters()), policy(q))
    other = load(ROOT / "examples" / "planar_reach.yaml").compile(native=False)
    with pytest.raises(TreespecError, match="made by another policy"):
        policy(q, other.parameters())
    with pytest.raises(TreespecError, match=r"parameters by name \(target\) beside"):
        policy(q, P, target=[0, 0, 0])
    with pytest.raises(TreespecError, match="must be a Parameters object"):
        policy.batch(np.zeros((2, 7)), np.zeros(3))
    bad = policy.parameters(target=[0.1, 0.2, 0.3])
    bad._vector[0] = np.nan  # as a stray write would: the call reports it, as by name
    from treespec.errors import NonFiniteError

    with pytest.raises(NonFiniteError, match=r"input \(target\)"):
        policy(q, bad)
    with pytest.raises(NonFiniteError, match=r"state 0 of 2.*input \(target\)"):
        policy.batch(np.zeros((2, 7)), bad)


def test_batches_split_over_threads_equal_one_thread(tree, policy, rng, tmp_path):
    """A batch big enough to be split gives the one-thread result to the bit, per-state
    parameters and failing states in any part included; a forked child can batch too."""
    import os

    n = 3 * 2048 + 5  # three parts of a split over 3 threads
    Q = inside(rng, tree, n)
    Q[[0, 2048, 2049, n - 1], 1] = np.nan  # failing states at the parts' edges
    targets = rng.uniform(-0.5, 0.5, size=(n, 3))
    policy.threads = 1
    try:
        one, s_one = policy.batch_status(Q, target=targets)
        policy.threads = 3
        split, s_split = policy.batch_status(Q, target=targets)
    finally:
        policy.threads = None
    assert np.array_equal(one, split) and np.array_equal(s_one, s_split)
    assert np.flatnonzero(s_split).tolist() == [0, 2048, 2049, n - 1]
    small, _ = policy.batch_status(Q[3:2047], target=targets[3:2047])  # too small to split
    assert np.array_equal(small, one[3:2047])

    good = Q[np.flatnonzero(s_one == 0)][:2 * 2048 + 5]
    parent = policy.batch(good)  # the parent's pool has run; a forked child makes its own
    pid = os.fork()
    if pid == 0:  # the child: batch on 2 threads, save, leave at once
        try:
            policy.threads = 2
            np.save(tmp_path / "child.npy", policy.batch(good))
        finally:
            os._exit(0)
    import signal
    import time

    t0 = time.monotonic()
    while (done := os.waitpid(pid, os.WNOHANG))[0] == 0:
        if time.monotonic() - t0 > 60:  # a child waiting on the parent's dead pool
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise AssertionError("the forked child's batch did not finish")
        time.sleep(0.02)
    assert done[1] == 0 and np.array_equal(np.load(tmp_path / "child.npy"), parent)
