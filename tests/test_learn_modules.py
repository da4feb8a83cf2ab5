"""The learnable leaf's pieces: bijection, positive metric, analytic Jacobian, torch = CasADi."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from treespec.learn.modules import DTYPE, CholeskyMetric, CouplingChain, LearnedLeafModule
from treespec.spec.models import LearnedLeaf
from treespec.tree.leaves.learned import chain, initial_weights, metric_factor, potential


def random_spec(n, layers=4, features=30, seed=0, **extra):
    return LearnedLeaf(type="learned", node="x", goal=[0.0] * n, layers=layers,
                       features=features, hidden=[16, 8], seed=seed, **extra)


POTENTIALS = [{}, {"potential": "soft", "potential_length": 0.3}]


def random_weights(spec, n, seed):
    """Initial weights with every trainable array perturbed, so no layer is the identity."""
    rng = np.random.default_rng(seed)
    W = initial_weights(spec, n)
    for k, v in W.items():
        if k.rsplit(".", 1)[1] in ("theta_s", "theta_t", "a", "u", "d", "v"):
            W[k] = v + rng.normal(0.0, 0.4, size=v.shape)
    return W


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_chain_is_a_bijection_with_positive_determinant(n):
    for seed in range(3):
        spec = random_spec(n, seed=seed)
        chain_t = CouplingChain(spec, n, random_weights(spec, n, seed))
        z = torch.as_tensor(np.random.default_rng(seed).normal(size=(64, n)), dtype=DTYPE)
        w, J = chain_t(z)
        assert (w - z).abs().max() > 1e-3  # the map is not the identity
        back = chain_t.inverse(w)
        assert (back - z).abs().max() <= 1e-9
        assert torch.all(torch.linalg.det(J) > 0)


def test_metric_is_positive_definite():
    for n in (1, 2, 3, 6):
        spec = random_spec(n)
        metric = CholeskyMetric(spec, n, random_weights(spec, n, 1))
        w = torch.as_tensor(np.random.default_rng(2).normal(scale=3.0, size=(256, n)),
                            dtype=DTYPE)
        M = metric(w)
        assert torch.allclose(M, M.transpose(-1, -2))
        assert torch.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_analytic_jacobian_equals_autograd(n):
    spec = random_spec(n)
    chain_t = CouplingChain(spec, n, random_weights(spec, n, 3))
    z = torch.as_tensor(np.random.default_rng(4).normal(size=(8, n)), dtype=DTYPE)
    _, J = chain_t(z)
    for b in range(8):
        J_ad = torch.autograd.functional.jacobian(lambda x: chain_t(x[None], False)[0][0], z[b])
        # relative to the entries' size (up to about 100 at n = 6): rounding, not error
        assert (J[b] - J_ad).abs().max() <= 1e-12 * max(1.0, float(J_ad.abs().max()))


@pytest.mark.parametrize("form", ["cholesky", "goal_isotropic"])
@pytest.mark.parametrize("extra", POTENTIALS, ids=["quadratic", "soft"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_torch_leaf_equals_casadi_leaf(n, extra, form):
    spec = random_spec(n, metric_form=form, **extra)
    W = random_weights(spec, n, 5)
    module = LearnedLeafModule(spec, n, W)
    rng = np.random.default_rng(6)
    Z = rng.normal(size=(50, n))
    goal = rng.normal(size=n)
    p_t, M_t, phi_t = (x.detach().numpy() for x in
                       module(torch.as_tensor(Z, dtype=DTYPE), torch.as_tensor(goal, dtype=DTYPE)))
    z = ca.MX.sym("z", n)
    w, J = chain(z, W, spec, n)
    w_goal, _ = chain(ca.MX(ca.DM(goal)), W, spec, n, jacobian=False)
    L = metric_factor(w, W, spec, n)
    if form == "goal_isotropic":  # a I + B B^T written out here, B = L - L(w*)
        Lg = metric_factor(w_goal, W, spec, n)
        Md = ca.sumsqr(Lg) / n * ca.MX.eye(n) + (L - Lg) @ (L - Lg).T
    else:
        Md = L @ L.T
    grad, phi = potential(w - w_goal, W, spec)
    f = ca.Function("leaf", [z], [-J.T @ grad, J.T @ Md @ J, phi])
    for i in range(len(Z)):
        p, M, phi = (np.asarray(x) for x in f(Z[i]))
        assert np.abs(p.ravel() - p_t[i]).max() <= 1e-10
        assert np.abs(M - M_t[i]).max() <= 1e-10
        assert abs(phi.item() - phi_t[i]) <= 1e-10
    # module.weights() gives back the arrays it was built from
    assert all(np.array_equal(module.weights()[k], W[k]) for k in W)


@pytest.mark.parametrize("n", [2, 3])
def test_goal_isotropic_metric_is_a_multiple_of_the_identity_at_the_goal(n):
    """M_d(w*) = (|L(w*)|_F^2 / n) I, M_d positive definite elsewhere; and the leaf's own
    velocity M^-1 p near the goal is -(a l)^-1 (z - z*) to first order, by central
    differences at z*, whatever the chain's Jacobian there (the Cholesky form's is not:
    checked on the same weights)."""
    rates = {}
    for form in ("goal_isotropic", "cholesky"):
        spec = random_spec(n, metric_form=form, potential="soft", potential_length=0.3)
        W = random_weights(spec, n, 11)
        rng = np.random.default_rng(12)
        W["metric.Wd"] = W["metric.Wd"] + rng.normal(0, 0.5, W["metric.Wd"].shape)
        W["metric.Wo"] = W["metric.Wo"] + rng.normal(0, 0.5, W["metric.Wo"].shape)
        module = LearnedLeafModule(spec, n, W)
        goal = torch.as_tensor(rng.normal(size=n), dtype=DTYPE)
        w_goal, J = module.chain(goal[None])
        L = module.metric.factor(w_goal)[0]
        a = float((L**2).sum().detach()) / n
        if form == "goal_isotropic":
            Md = module.metric(w_goal, w_goal)[0]
            assert torch.allclose(Md, a * torch.eye(n, dtype=DTYPE), atol=1e-13)
            w = torch.as_tensor(rng.normal(scale=2.0, size=(128, n)), dtype=DTYPE)
            assert torch.linalg.eigvalsh(module.metric(w, w_goal)).min() > 0
        h = 1e-6
        A = torch.stack([(module.velocity(goal[None] + h * e, goal) -
                          module.velocity(goal[None] - h * e, goal))[0] / (2 * h)
                         for e in torch.eye(n, dtype=DTYPE)], dim=1)
        rates[form] = A
        assert torch.linalg.cond(J[0]) > 1.5  # the chain is far from a rotation here
    length = 0.3
    iso = rates["goal_isotropic"]
    assert torch.allclose(iso, -torch.eye(n, dtype=DTYPE) / (a * length), rtol=1e-5, atol=1e-6)
    chol = rates["cholesky"]
    assert (chol - torch.diagonal(chol).mean() * torch.eye(n, dtype=DTYPE)).abs().max() > 0.05 * \
        chol.abs().max()


@pytest.mark.parametrize("extra", POTENTIALS, ids=["quadratic", "soft"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_leaf_force_is_minus_the_gradient_of_its_potential(n, extra):
    """p = -dPhi/dz through the whole chain, by central differences of Phi."""
    spec = random_spec(n, **extra)
    module = LearnedLeafModule(spec, n, random_weights(spec, n, 7))
    rng = np.random.default_rng(8)
    Z = torch.as_tensor(rng.normal(size=(20, n)), dtype=DTYPE)
    goal = torch.as_tensor(rng.normal(size=n), dtype=DTYPE)
    p, _, _ = module(Z, goal)
    h = 1e-6
    for i in range(n):
        dz = torch.zeros(n, dtype=DTYPE)
        dz[i] = h
        fd = (module(Z + dz, goal)[2] - module(Z - dz, goal)[2]) / (2 * h)
        assert torch.all((p[:, i] + fd).abs() <= 1e-7 * (1 + p[:, i].abs()))


def test_soft_potential_values():
    """With the chain at the identity (initial weights), e = z - z*: Phi = sqrt(|e|^2 + l^2) - l
    and grad = e / sqrt(|e|^2 + l^2); at |e| = 5 l, that is 0.3 (sqrt(26) - 1) and 0.98 e/|e|."""
    spec = random_spec(2, potential="soft", potential_length=0.3)
    module = LearnedLeafModule(spec, 2, initial_weights(spec, 2))
    z = torch.tensor([[0.9 + 1.0, 1.2 - 1.0]], dtype=DTYPE)  # e = (0.9, 1.2), |e| = 1.5 = 5 l
    p, _, phi = module(z, torch.tensor([1.0, -1.0], dtype=DTYPE))
    assert abs(phi.item() - 0.3 * (np.sqrt(26.0) - 1.0)) <= 1e-12
    assert torch.allclose(-p[0], torch.tensor([0.9, 1.2], dtype=DTYPE) / np.sqrt(1.5**2 + 0.09),
                          atol=1e-12, rtol=0)
    assert abs(p.norm().item() - 5 / np.sqrt(26.0)) <= 1e-12
