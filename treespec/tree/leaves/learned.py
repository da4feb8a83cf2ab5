"""``learned``: the learnable leaf of paper IV.B, in CasADi (the baked mirror).

On its node (coordinates z, dimension n) the leaf is a latent child reached by
a learned diffeomorphism w = phi(z), a chain of ``layers`` maps, with

    Phi(z) = Phi_d(e),  e = phi(z) - phi(z*),   M_d(w) = L(w) L(w)^T,
    p = -J_phi^T grad Phi_d(e),                 M = J_phi^T M_d J_phi,

or, with ``metric_form: goal_isotropic``, M_d(w) = a I + B B^T with
B = L(w) - L(w*) and a = |L(w*)|_F^2 / n: a multiple of the identity at the goal,
so the flow's linearisation there, J^-1 M_d^-1 J / l, is a multiple of the
identity whatever J is (with L L^T it is similar to an anisotropic matrix and
can be far from normal: the distance to the goal then grows before it shrinks),

with the latent potential (``potential``) quadratic, Phi_d = |e|^2 / 2 and
grad = e (the paper's), or soft, Phi_d = sqrt(|e|^2 + l^2) - l and
grad = e / sqrt(|e|^2 + l^2) (l trained, from ``potential_length``; stored as
log l, so it stays positive): a gradient of unit
length far from the goal and e / l near it, so the latent speed M_d^-1 grad
need not decay with the distance, as in demonstrations that keep their speed
up to the goal. Both are radially increasing with their only minimum at e = 0,
so the stability argument of the paper holds for either.

Coupling layer (n >= 2), with the split (a, b) of sizes (n//2, n - n//2)
alternating from layer to layer:

    y_b <- y_b * exp(s(y_a)) + t(y_a),  s = theta_s^T f(y_a), t = theta_t^T f(y_a),
    f(y_a) = sqrt(2/D) cos(alpha^T y_a + beta)   (D random Fourier features).

Scalar layer (n = 1; there is no y_a), strictly increasing hence a bijection:

    y <- exp(a) y + sum_j softplus(u_j) tanh(softplus(v_j) y + d_j).

L is lower triangular from an MLP of w (``hidden`` ReLU layers, shared trunk,
separate linear heads): diag = |head_d| + metric_eps, below = head_o. The
diagonal head's bias starts at 1, so the latent metric starts near I (with
small random biases it started near 0.05 I: velocities 20 times too fast, a
first loss of 4e4 on LASA shapes, and a fit 10 times worse after the same
training).

The same weights drive the torch modules in :mod:`treespec.learn`; the tests
check both agree to 1e-10. ``alpha`` and ``beta`` are drawn from ``seed`` and
stay fixed; the other arrays are trained. Jacobians are analytic, layer by
layer, in both.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .base import Leaf, LeafContext


def split(n: int, m: int) -> tuple[list[int], list[int]]:
    """Indices (a, b) of coupling layer m: a conditions, b is transformed."""
    na = n // 2
    if m % 2 == 0:
        return list(range(na)), list(range(na, n))
    return list(range(n - na, n)), list(range(n - na))


def layout(spec, n: int) -> dict[str, tuple[int, ...]]:
    """Weight names (relative to the leaf) and shapes."""
    shapes: dict[str, tuple[int, ...]] = {}
    D = spec.features
    for m in range(spec.layers):
        if n == 1:
            shapes.update({f"chain.{m}.a": (1,), f"chain.{m}.u": (D,), f"chain.{m}.v": (D,),
                           f"chain.{m}.d": (D,)})
        else:
            a, b = split(n, m)
            shapes.update({f"chain.{m}.alpha": (len(a), D), f"chain.{m}.beta": (D,),
                           f"chain.{m}.theta_s": (D, len(b)), f"chain.{m}.theta_t": (D, len(b))})
    sizes = [n, *spec.hidden]
    for i in range(len(spec.hidden)):
        shapes[f"metric.W{i}"] = (sizes[i + 1], sizes[i])
        shapes[f"metric.b{i}"] = (sizes[i + 1],)
    shapes["metric.Wd"], shapes["metric.bd"] = (n, sizes[-1]), (n,)
    n_off = n * (n - 1) // 2
    shapes["metric.Wo"], shapes["metric.bo"] = (n_off, sizes[-1]), (n_off,)
    if spec.potential == "soft":
        shapes["potential.log_length"] = (1,)
    return shapes


FIXED = ("alpha", "beta")  # random features: drawn once, never trained


def initial_weights(spec, n: int) -> dict[str, np.ndarray]:
    """Deterministic initial weights from ``spec.seed``: the chain starts near identity."""
    rng = np.random.default_rng(spec.seed)
    shapes = layout(spec, n)
    out = {}
    for key, shape in shapes.items():
        kind = key.rsplit(".", 1)[1]
        if kind == "alpha":
            out[key] = rng.normal(0.0, 1.0 / spec.length_scale, size=shape)
        elif kind == "beta":
            out[key] = rng.uniform(0.0, 2 * np.pi, size=shape)
        elif kind in ("theta_s", "theta_t", "a"):
            out[key] = np.zeros(shape)
        elif kind == "u":
            out[key] = np.full(shape, -4.0)
        elif kind == "log_length":  # trained from potential_length
            out[key] = np.full(shape, np.log(spec.potential_length))
        elif kind == "bd":  # the diagonal of L starts near 1: M_d near I, speeds near |w - w*|
            out[key] = np.ones(shape)
        elif kind in ("v", "d"):
            out[key] = rng.normal(0.0, 1.0, size=shape)
        else:  # MLP layers: uniform(-1/sqrt(fan_in), 1/sqrt(fan_in)), as torch.nn.Linear
            weight = "metric.W" + kind[1:]  # the weight matrix beside a bias
            fan_in = shapes[key if kind.startswith("W") else weight][1]
            out[key] = rng.uniform(-1.0, 1.0, size=shape) / np.sqrt(fan_in)
    return out


def _softplus(x):
    return ca.log1p(ca.exp(-ca.fabs(x))) + ca.fmax(x, 0)


def chain(y: Any, W: dict[str, np.ndarray], spec, n: int, jacobian: bool = True):
    """w = phi(y) and, when asked, J = dphi/dy (n x n), for one point (CasADi)."""
    J: Any = ca.MX.eye(n) if isinstance(y, ca.MX) else ca.SX.eye(n)
    D = spec.features
    for m in range(spec.layers):
        g = lambda k, m=m: ca.DM(W[f"chain.{m}.{k}"])  # noqa: E731  (weight lookup)
        if n == 1:
            sv = _softplus(g("v"))
            arg = sv * y + g("d")
            th = ca.tanh(arg)
            su = _softplus(g("u"))
            ea = ca.exp(g("a"))
            if jacobian:
                J = (ea + ca.dot(su * sv, 1 - th**2)) * J
            y = ea * y + ca.dot(su, th)
            continue
        a, b = split(n, m)
        ya, yb = y[a], y[b]
        arg = ca.mtimes(g("alpha").T, ya) + g("beta")
        scale = np.sqrt(2.0 / D)
        feat = scale * ca.cos(arg)
        s = ca.mtimes(g("theta_s").T, feat)
        t = ca.mtimes(g("theta_t").T, feat)
        es = ca.exp(s)
        yb_new = yb * es + t
        if jacobian:
            dfeat = -scale * ca.sin(arg)  # d feat / d arg, elementwise
            dfa = ca.mtimes(ca.diag(dfeat), g("alpha").T)  # D x na
            ds, dt = ca.mtimes(g("theta_s").T, dfa), ca.mtimes(g("theta_t").T, dfa)
            dyb_dya = ca.mtimes(ca.diag(yb * es), ds) + dt  # nb x na
            Jl = type(J).zeros(n, n)
            for i in a:
                Jl[i, i] = 1
            Jl[b, a] = dyb_dya
            Jl[b, b] = ca.diag(es)
            J = ca.mtimes(Jl, J)
        parts = type(J).zeros(n, 1)
        parts[a] = ya
        parts[b] = yb_new
        y = parts
    return y, J


def soft_length(W: dict[str, np.ndarray]) -> float:
    """l of the soft potential, from its stored log."""
    return float(np.exp(W["potential.log_length"][0]))


def potential(e, W: dict[str, np.ndarray], spec):
    """(grad Phi_d(e), Phi_d(e)) of the latent potential, for one point (CasADi)."""
    if spec.potential == "soft":
        length = soft_length(W)
        r = ca.sqrt(ca.sumsqr(e) + length**2)
        return e / r, r - length
    return e, 0.5 * ca.sumsqr(e)


def metric_factor(w, W: dict[str, np.ndarray], spec, n: int):
    """The lower-triangular L(w) (n x n)."""
    h = w
    for i in range(len(spec.hidden)):
        h = ca.fmax(ca.mtimes(ca.DM(W[f"metric.W{i}"]), h) + ca.DM(W[f"metric.b{i}"]), 0)
    diag = ca.fabs(ca.mtimes(ca.DM(W["metric.Wd"]), h) + ca.DM(W["metric.bd"])) + spec.metric_eps
    off: Any = ca.mtimes(ca.DM(W["metric.Wo"]), h) + ca.DM(W["metric.bo"]) if n > 1 else None
    L = type(w).zeros(n, n)
    k = 0
    for i in range(n):
        L[i, i] = diag[i]
        for j in range(i):
            L[i, j] = off[k]
            k += 1
    return L


def latent_metric(w, w_goal, W: dict[str, np.ndarray], spec, n: int):
    """M_d(w) of the leaf's ``metric_form``: L L^T, or a I + B B^T with B = L(w) - L(w*)
    and a = |L(w*)|_F^2 / n (a multiple of the identity at the goal)."""
    L = metric_factor(w, W, spec, n)
    if spec.metric_form == "cholesky":
        return ca.mtimes(L, L.T)
    Lg = metric_factor(w_goal, W, spec, n)  # numbers (DM) for a constant goal
    B = L - Lg
    return ca.sumsqr(Lg) / n * ca.DM.eye(n) + ca.mtimes(B, B.T)


class Learned(Leaf):
    type = "learned"
    learnable = True

    def check(self, ctx: LeafContext) -> None:
        self.name = str(ctx.path[-1])
        self.goal = ctx.goal(self.spec.goal, ctx.dim)
        self.weights = initial_weights(self.spec, ctx.dim)
        self._fn: ca.Function | None = None

    def set_weights(self, weights: dict[str, np.ndarray]) -> None:
        self.weights = {k: np.asarray(v, dtype=float) for k, v in weights.items()}
        self._fn = None

    def _function(self, n_par: int) -> ca.Function:
        """MX (z, params) -> (p, M, Phi): compact code, weights as constants."""
        if self._fn is None or self._fn.size1_in(1) != n_par:
            n, W = self.dim, self.weights
            z = ca.MX.sym("z", n)
            P = ca.MX.sym("params", n_par)
            w, J = chain(z, W, self.spec, n)
            if self.goal.param is None:  # a constant goal: its latent image once, here
                w_goal = ca.DM(self.latent(self.goal.const))
            else:
                w_goal, _ = chain(self.goal.sx(P), W, self.spec, n, jacobian=False)
            grad, phi = potential(w - w_goal, W, self.spec)
            Md = latent_metric(w, w_goal, W, self.spec, n)
            self._fn = ca.Function(f"learned_{self.name}", [z, P],
                                   [-ca.mtimes(J.T, grad), ca.mtimes([J.T, Md, J]), phi])
        return self._fn

    def latent(self, z: np.ndarray) -> np.ndarray:
        """phi(z) numerically, for one point."""
        zs = ca.SX.sym("z", self.dim)
        w, _ = chain(zs, self.weights, self.spec, self.dim, jacobian=False)
        return np.asarray(ca.Function("phi", [zs], [w])(z)).ravel()

    def evaluate(self, z, P):
        p, M, phi = self._function(P.shape[0])(z, P)
        return p, M, phi

    def describe(self) -> str:
        return f"learned({self.spec.layers}x{self.spec.features})"
