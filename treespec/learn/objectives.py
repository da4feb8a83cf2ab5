"""The training objectives of the four modes, as batched torch functions.

- ``end_to_end`` (paper eq. 12): the whole tree's policy through the resolve,
  sum_k lambda_k |J_k (qd_demo - pi(q))|^2, plus a penalty on the learned leaves'
  share of the root metric (``metric_penalty``, see ``end_to_end_loss``);
- ``independent`` (paper eq. 14): each learned leaf alone,
  sum_k lambda_k |J_k qd_demo - M_k^-1 p_k|^2 on its own node;
- ``single_link``: as ``independent`` for one leaf;
- ``joint_space`` (paper eq. 8): |qd_demo - mlp(q)|^2.
Each returns the mean over the batch.
"""

from __future__ import annotations

from ..backend.graph import BOUND_MARGIN
from ._torch import nn, torch
from .data import TrainingData


def policy_velocity(modules: dict[str, nn.Module], data: TrainingData, eps: float,
                    traces: list | None = None, latents: dict | None = None,
                    vmax=None) -> torch.Tensor:
    """qd = (M_fixed + sum_k J_k^T M_k J_k + eps I)^-1 (p_fixed + sum_k J_k^T p_k), (B, d),
    bounded by the velocity limits ``vmax`` (d,) as the compiled policy bounds it
    (:func:`bound_velocity`).

    ``traces``, if given, receives tr(J_k^T M_k J_k) / tr(M_fixed) per learned leaf (B,):
    how much of the root metric each learned leaf holds against the hand-designed ones;
    0 at states where these have no metric (nothing to keep in charge there).
    ``latents``: each learned leaf's :meth:`LearnedLeafModule.goal_latent`, where the
    caller has them (computed per call otherwise).
    """
    d = data.q.shape[1]
    M = data.M_fixed + eps * torch.eye(d, dtype=data.q.dtype, device=data.q.device)
    fixed = torch.diagonal(data.M_fixed, dim1=-2, dim2=-1).sum(-1)
    has_fixed = fixed > 1e-12
    fixed = torch.where(has_fixed, fixed, torch.ones_like(fixed))
    p = data.p_fixed
    for k, module in modules.items():
        pk, Mk, _ = module(data.z[k], data.goals[k], (latents or {}).get(k))
        Jk = data.J[k]
        Jt = Jk.transpose(-1, -2)
        JMJ = Jt @ Mk @ Jk
        M = M + JMJ
        p = p + (Jt @ pk[:, :, None])[:, :, 0]
        if traces is not None:
            traces.append(torch.diagonal(JMJ, dim1=-2, dim2=-1).sum(-1) / fixed * has_fixed)
    # numerically singular states (eps_r = 0) get a tiny jitter, the others none; no branch
    # on the data, so torch.compile captures one graph
    _, info = torch.linalg.cholesky_ex(M)
    scale = torch.diagonal(M, dim1=-2, dim2=-1).abs().mean(-1) * (info > 0)
    M = M + 1e-10 * scale[:, None, None] * torch.eye(d, dtype=M.dtype, device=M.device)
    L, _ = torch.linalg.cholesky_ex(M)  # still singular: NaN, and train() reports it
    return bound_velocity(torch.cholesky_solve(p[:, :, None], L)[:, :, 0], vmax)


def bound_velocity(qd: torch.Tensor, vmax) -> torch.Tensor:
    """qd / max(1, max_i |qd_i| / vmax_i) per state (backend.graph.bound_velocity: one
    positive scale, joints with an infinite limit take no part); ``vmax`` None or all
    infinite: qd unchanged."""
    if vmax is None:
        return qd
    v = torch.as_tensor(vmax, dtype=qd.dtype, device=qd.device)
    finite = torch.isfinite(v)
    if not bool(finite.any()):
        return qd
    ratio = (qd[:, finite].abs() * ((1 + BOUND_MARGIN) / v[finite])).amax(-1)
    return qd / torch.clamp(ratio, min=1.0)[:, None]


def task_error(data: TrainingData, k: str, dq: torch.Tensor) -> torch.Tensor:
    """|J_k dq|^2 per state, (B,)."""
    return ((data.J[k] @ dq[:, :, None])[:, :, 0] ** 2).sum(-1)


def end_to_end_loss(modules, data: TrainingData, eps: float, lam: dict[str, float],
                    metric_penalty: float = 0.0, vmax=None):
    """Eq. 12, plus ``metric_penalty`` x S x sum_k mean(tr(J_k^T M_k J_k) / tr(M_fixed)),
    S = sum_k lambda_k mean |J_k qd_demo|^2 the demonstrations' own task speed (so the
    penalty is in the loss's units and the factor dimensionless)."""
    traces: list = []
    dq = data.qd - policy_velocity(modules, data, eps, traces if metric_penalty else None,
                                   vmax=vmax)
    loss = sum(lam[k] * task_error(data, k, dq).mean() for k in modules)
    if metric_penalty:
        with torch.no_grad():
            speed = sum(lam[k] * task_error(data, k, data.qd).mean() for k in modules)
        loss = loss + metric_penalty * speed * sum(t.mean() for t in traces)
    return loss


def independent_loss(modules, data: TrainingData, eps: float, lam: dict[str, float]):
    total = 0.0
    for k, module in modules.items():
        target = (data.J[k] @ data.qd[:, :, None])[:, :, 0]
        v = module.velocity(data.z[k], data.goals[k])
        total = total + lam[k] * ((target - v) ** 2).sum(-1).mean()
    return total


def joint_space_loss(mlp: nn.Module, data: TrainingData):
    return ((data.qd - mlp(data.q)) ** 2).sum(-1).mean()
