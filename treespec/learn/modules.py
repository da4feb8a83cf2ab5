"""Torch modules of the learnable leaf, batched, float64, with analytic Jacobians.

They mirror :mod:`treespec.tree.leaves.learned` (same formulas, same weight names)
and are built from, and exported to, the same arrays. Shapes: a batch of B
points z (B, n); Jacobians (B, n, n); metrics (B, n, n).
"""

from __future__ import annotations

import math

import numpy as np

from ..tree.leaves.learned import FIXED, layout, split
from ._torch import float64_array, nn, torch

DTYPE = torch.float64


class CouplingChain(nn.Module):
    """w = phi(z): ``layers`` coupling layers (n >= 2) or monotone scalar layers (n = 1)."""

    def __init__(self, spec, n: int, weights: dict[str, np.ndarray]):
        super().__init__()
        self.n, self.layers, self.D = n, spec.layers, spec.features
        self.params = nn.ParameterDict()
        for key in layout(spec, n):
            if key.startswith("chain."):
                # torch.tensor copies: training must not move the tree's own arrays
                value = torch.tensor(weights[key], dtype=DTYPE)
                name = key[len("chain."):].replace(".", "_")
                self.params[name] = nn.Parameter(value, requires_grad=key.rsplit(".", 1)[1]
                                                 not in FIXED)

    def _w(self, m: int, k: str) -> torch.Tensor:
        return self.params[f"{m}_{k}"]

    def forward(self, z: torch.Tensor, jacobian: bool = True):
        """(w, J): w (B, n), J = dw/dz (B, n, n) (None when not asked)."""
        B, n = z.shape
        y = z
        J = torch.eye(n, dtype=z.dtype, device=z.device).expand(B, n, n) if jacobian else None
        for m in range(self.layers):
            if n == 1:
                y, d = self._scalar(m, y)
                J = d[:, :, None] * J if jacobian else None
            else:
                y, J = self._coupling(m, y, J)
        return y, J

    def _scalar(self, m: int, y):
        su = nn.functional.softplus(self._w(m, "u"))
        sv = nn.functional.softplus(self._w(m, "v"))
        th = torch.tanh(sv * y + self._w(m, "d"))  # (B, K)
        ea = torch.exp(self._w(m, "a"))
        out = ea * y + (th * su).sum(-1, keepdim=True)
        d = ea + ((1 - th**2) * (su * sv)).sum(-1, keepdim=True)
        return out, d

    def _coupling(self, m: int, y, J):
        """One layer and the product of its Jacobian with the chain's so far: rows a stay,
        rows b become C J_a + diag(e^s) J_b with C = d yb_new / d ya. Built by
        concatenation, without writes into slices (torch.compile handles that better)."""
        a, b = split(self.n, m)
        first_a = a[0] == 0
        sa, sb = slice(a[0], a[-1] + 1), slice(b[0], b[-1] + 1)
        ya, yb = y[:, sa], y[:, sb]
        alpha, beta = self._w(m, "alpha"), self._w(m, "beta")
        ts, tt = self._w(m, "theta_s"), self._w(m, "theta_t")
        scale = math.sqrt(2.0 / self.D)
        # compiled, the features' argument as a broadcast sum over the layer's few inputs,
        # which torch.compile fuses with the sin/cos below instead of calling a matrix
        # product (steps 0.92-0.95x on a LASA shape and on the Panda tree); eager, the
        # matrix product (the sum was 1.02-1.05x there). The sums over the features: into
        # one output (nb = 1, a 2-D chain), compiled, a fused reduction as well (LASA's
        # epoch step 0.93x, its rollout step 0.82x); into several, matrix products (the
        # fused sums took the Panda tree's 3-D chains, nb = 2, to 1.68x)
        compiling = torch.compiler.is_compiling()
        arg = (ya[:, :, None] * alpha[None]).sum(1) + beta \
            if compiling else torch.addmm(beta, ya, alpha)  # (B, D)
        feat = scale * torch.cos(arg)
        if compiling and yb.shape[1] == 1:
            s, t = (feat * ts[:, 0]).sum(1, keepdim=True), (feat * tt[:, 0]).sum(1, keepdim=True)
        else:
            s, t = feat @ ts, feat @ tt
        es = torch.exp(s)
        yb_new = yb * es + t
        out = torch.cat([ya, yb_new] if first_a else [yb_new, ya], dim=1)
        if J is None:
            return out, None
        dfeat = -scale * torch.sin(arg)  # (B, D)
        # d s / d ya = theta_s^T diag(dfeat) alpha^T  -> (B, nb, na)
        dfa = dfeat[:, :, None] * alpha.T[None]  # (B, D, na)
        ds = torch.einsum("dk,bdj->bkj", ts, dfa)
        dt = torch.einsum("dk,bdj->bkj", tt, dfa)
        C = (yb * es)[:, :, None] * ds + dt  # (B, nb, na)
        Ja, Jb = J[:, sa], J[:, sb]
        Jb_new = C @ Ja + es[:, :, None] * Jb
        return out, torch.cat([Ja, Jb_new] if first_a else [Jb_new, Ja], dim=1)

    def inverse(self, w: torch.Tensor, iterations: int = 100) -> torch.Tensor:
        """z = phi^-1(w): exact for coupling layers, bisection for scalar layers."""
        y = w
        for m in reversed(range(self.layers)):
            y = self._scalar_inverse(m, y, iterations) if self.n == 1 else \
                self._coupling_inverse(m, y)
        return y

    def _coupling_inverse(self, m: int, y):
        a, b = split(self.n, m)
        ya = y[:, a]
        feat = math.sqrt(2.0 / self.D) * torch.cos(ya @ self._w(m, "alpha") + self._w(m, "beta"))
        s, t = feat @ self._w(m, "theta_s"), feat @ self._w(m, "theta_t")
        out = y.clone()
        out[:, b] = (y[:, b] - t) * torch.exp(-s)
        return out

    def _scalar_inverse(self, m: int, y, iterations: int):
        # f is increasing with slope >= exp(a) and |f(x) - exp(a) x| <= sum softplus(u):
        # the root lies in [(y - c) / e^a, (y + c) / e^a]
        ea = torch.exp(self._w(m, "a"))
        c = nn.functional.softplus(self._w(m, "u")).sum()
        lo, hi = (y - c) / ea - 1e-9, (y + c) / ea + 1e-9
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            above = self._scalar(m, mid)[0] > y
            hi, lo = torch.where(above, mid, hi), torch.where(above, lo, mid)
        return 0.5 * (lo + hi)


class CholeskyMetric(nn.Module):
    """M(w) = L L^T (or goal-isotropic, see ``forward``): L from a ReLU MLP trunk, a
    diagonal head |.| + eps and an off-diagonal head."""

    def __init__(self, spec, n: int, weights: dict[str, np.ndarray]):
        super().__init__()
        self.n, self.eps, self.depth = n, spec.metric_eps, len(spec.hidden)
        self.params = nn.ParameterDict({
            k[len("metric."):]: nn.Parameter(torch.tensor(weights[k], dtype=DTYPE))
            for k in layout(spec, n) if k.startswith("metric.")})
        self.rows, self.cols = np.tril_indices(n, -1)

    def factor(self, w: torch.Tensor) -> torch.Tensor:
        h = w
        for i in range(self.depth):
            h = torch.relu(h @ self.params[f"W{i}"].T + self.params[f"b{i}"])
        diag = torch.abs(h @ self.params["Wd"].T + self.params["bd"]) + self.eps
        L = torch.diag_embed(diag)
        if self.n > 1:
            off = h @ self.params["Wo"].T + self.params["bo"]
            L = L.clone()
            L[:, self.rows, self.cols] = off
        return L

    def forward(self, w: torch.Tensor, w_goal: torch.Tensor | None = None,
                goal_factor: torch.Tensor | None = None) -> torch.Tensor:
        """M_d(w) (B, n, n): L L^T, or with ``w_goal`` (1 or B, n), or its factor L(w*)
        ``goal_factor``, the goal-isotropic a I + B B^T, B = L(w) - L(w*),
        a = |L(w*)|_F^2 / n."""
        L = self.factor(w)
        if goal_factor is None:
            if w_goal is None:
                return L @ L.transpose(-1, -2)
            goal_factor = self.factor(w_goal)
        Lg = goal_factor
        Bm = L - Lg
        a = (Lg**2).sum((-1, -2)) / self.n
        eye = torch.eye(self.n, dtype=w.dtype, device=w.device)
        return a[:, None, None] * eye + Bm @ Bm.transpose(-1, -2)


class LearnedLeafModule(nn.Module):
    """One learnable leaf: (z, z*) -> (p, M, Phi) on its task node.

    p = -J^T grad Phi_d(e) (B, n), M = J^T M_d(w) J (B, n, n), Phi = Phi_d(e) (B,), with
    e = w - w* and the latent potential Phi_d of :func:`treespec.tree.leaves.learned.potential`.
    """

    def __init__(self, spec, n: int, weights: dict[str, np.ndarray]):
        super().__init__()
        self.spec, self.n = spec, n
        self.chain = CouplingChain(spec, n, weights)
        self.metric = CholeskyMetric(spec, n, weights)
        self.log_length = nn.Parameter(torch.tensor(weights["potential.log_length"],
                                                    dtype=DTYPE)) \
            if spec.potential == "soft" else None

    def goal_latent(self, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(w*, L(w*)): the goal's latent point (1, n) and, for the goal-isotropic metric,
        its metric factor (1, n, n) (else None): what the forward passes of every state
        share. A caller that evaluates many batches with the same weights (a rollout's
        steps) computes them once and passes them as ``latent``."""
        w_goal, _ = self.chain(goal.reshape(-1, self.n), jacobian=False)
        return w_goal, self.metric.factor(w_goal) \
            if self.spec.metric_form == "goal_isotropic" else None

    def forward(self, z: torch.Tensor, goal: torch.Tensor, latent=None):
        """(p, M, Phi) at the states ``z``; ``latent``: :meth:`goal_latent` of ``goal``,
        computed here when not given."""
        w, J = self.chain(z)
        w_goal, goal_factor = self.goal_latent(goal) if latent is None else latent
        e = w - w_goal
        if self.log_length is not None:  # soft
            length = torch.exp(self.log_length)
            r = torch.sqrt((e**2).sum(-1) + length**2)
            grad, phi = e / r[:, None], r - length
        else:
            grad, phi = e, 0.5 * (e**2).sum(-1)
        Md = self.metric(w, goal_factor=goal_factor)
        p = -(J.transpose(-1, -2) @ grad[:, :, None])[:, :, 0]
        M = J.transpose(-1, -2) @ Md @ J
        return p, M, phi

    def velocity(self, z: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """v = M^-1 p on the task node (the independent baselines' prediction)."""
        p, M, _ = self(z, goal)
        return torch.linalg.solve(M, p[:, :, None])[:, :, 0]

    def weights(self) -> dict[str, np.ndarray]:
        """All arrays under their layout names (inverse of the constructor), in float64
        whatever the module's dtype."""
        out = {}
        for k, v in self.chain.params.items():
            m, name = k.split("_", 1)
            out[f"chain.{m}.{name}"] = float64_array(v)
        for k, v in self.metric.params.items():
            out[f"metric.{k}"] = float64_array(v)
        if self.log_length is not None:
            out["potential.log_length"] = float64_array(self.log_length)
        return out
