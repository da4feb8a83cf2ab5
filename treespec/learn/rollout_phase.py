"""Rollout matching: a training phase on the policy's own rollouts.

The epochs fit the policy's velocity state by state (eq. 12); a small velocity
error that is consistent along a demonstration adds up over a rollout, so the
rollouts drift off the shape and arrive late. This phase starts Euler rollouts of
the whole policy from demonstration states, every half window, each for a
window of ``rollout_horizon`` seconds (or ``rollout_steps`` steps) at the
demonstration's own time steps (a window that runs past the demonstration's end is
held at its last state), and
minimises the mean squared distance to the demonstration at the same times. It
keeps the weights with the lowest window loss seen.

The rollout needs the policy at states off the data, so the whole policy must be
torch: the phase is for trees whose leaves are all learned and sit on nodes that
are affine in the joints (the root, a joint subset, an affine map): their
coordinates and Jacobians follow from the training data's. Any other tree is
refused with the reason before training starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TreespecError
from ._torch import SMALL_GRAPH_OPTIONS, fused_adam, torch
from .data import TrainingData
from .objectives import policy_velocity

AFFINE_TOLERANCE = 1e-9  # relative: a node's Jacobian and offset agree at every state


@dataclass
class Windows:
    """Rollout windows: starts (W, d), the demonstration at the next H times (W, H, d),
    the time steps to them (W, H) and each window's weight (W,), 1 / W."""

    start: torch.Tensor
    target: torch.Tensor
    dt: torch.Tensor
    weight: torch.Tensor

    def __len__(self) -> int:
        return int(self.start.shape[0])


@dataclass
class AffineNode:
    """z = q A^T + c on a learned leaf's node; J = A."""

    A: torch.Tensor  # (n, d)
    c: torch.Tensor  # (n,)


def check_tree(tree, data: TrainingData, names: list[str]) -> dict[str, AffineNode]:
    """The affine node maps of the learned leaves ``names``, or a TreespecError saying
    why this tree cannot be rolled out in torch."""
    fixed = [k for k, leaf in tree.leaves.items() if not leaf.learnable]
    if fixed:
        raise TreespecError(
            f"train.rollout_iterations: the rollout phase needs a tree whose leaves are all "
            f"learned; this one has hand-designed leaves ({', '.join(fixed)}); set "
            "rollout_iterations: 0")
    skipped = [k for k, leaf in tree.leaves.items() if leaf.learnable and k not in names]
    if skipped:
        raise TreespecError(f"train.rollout_iterations: every learned leaf must be trained "
                            f"in the rollout phase; not trained here: {', '.join(skipped)}")
    out = {}
    q = data.q
    for k in names:
        J, z = data.J[k], data.z[k]
        A = J[0]
        c = z[0] - A @ q[0]
        scale = 1.0 + float(J.abs().max()) + float(z.abs().max())
        off = max(float((J - A).abs().max()),
                  float((z - q @ A.T - c).abs().max())) if len(q) else 0.0
        if off > AFFINE_TOLERANCE * scale:
            raise TreespecError(
                f"train.rollout_iterations: learned leaf '{k}' sits on node "
                f"'{tree.leaves[k].node}', which is not affine in the joints (its Jacobian "
                f"varies by {off:.3g} over the demonstrations); the rollout phase needs "
                "affine nodes (the root, a joint subset, an affine map)")
        out[k] = AffineNode(A, c)
    return out


def _demonstrations(data: TrainingData, why: str):
    """(q, t, the row indices of each demonstration in order) of ``data``, in numpy;
    ``why`` starts the error when it has no times."""
    if data.t is None:
        raise TreespecError(f"{why}: the training data has no times")
    index = np.asarray(data.demo_index)
    return (data.q.detach().cpu().numpy(), np.asarray(data.t, float),
            [np.nonzero(index == i)[0] for i in dict.fromkeys(index.tolist())])


def _windows(data: TrainingData, starts, targets, dts) -> Windows:
    """Windows of the lists given, in the data's dtype and device, weighted equally."""
    def tensor(a):
        return torch.as_tensor(np.array(a), dtype=data.q.dtype, device=data.q.device)

    return Windows(tensor(starts), tensor(targets), tensor(dts),
                   tensor([1.0 / len(starts)] * len(starts)))


def windows(data: TrainingData, horizon: float, steps: int | None = None) -> Windows:
    """The rollout windows of ``data`` (states in demonstration order, with times): one
    every half window in each demonstration; H = ``steps`` time steps, or (None)
    ``horizon`` over the median time step, at most the longest demonstration's length."""
    q, t, demos = _demonstrations(data, "train.rollout_iterations")
    sizes = np.concatenate([np.diff(t[rows]) for rows in demos if len(rows) > 1]) \
        if demos else np.zeros(0)
    sizes = sizes[sizes > 0]
    if len(sizes) == 0:
        raise TreespecError("train.rollout_iterations: the demonstrations have no time steps")
    longest = max(len(rows) for rows in demos)
    H = steps if steps is not None else max(1, round(horizon / float(np.median(sizes))))
    H = int(min(H, max(1, longest - 1)))
    stride = max(1, H // 2)
    starts, targets, dts = [], [], []
    for rows in demos:
        if len(rows) < 2:
            continue
        x, dt = q[rows], np.diff(t[rows])
        x = np.concatenate([x, np.repeat(x[-1:], H, 0)])
        dt = np.concatenate([dt, np.full(H, dt[-1])])
        for s in range(0, len(rows) - 1, stride):
            starts.append(x[s])
            targets.append(x[s + 1:s + H + 1])
            dts.append(dt[s:s + H])
    return _windows(data, starts, targets, dts)


class PolicyVelocity:
    """qd = pi(q) of the whole policy at a batch of states, (B, d) -> (B, d): the resolve
    of :func:`policy_velocity` with the nodes' coordinates and Jacobians from their maps.
    ``latents()`` are the learned leaves' goal latents (:meth:`LearnedLeafModule.goal_latent`),
    which depend on the weights only: a rollout computes them once for all its steps and
    passes them to each call (the goal's pass through the chain was about 8% of a step)."""

    def __init__(self, modules, nodes: dict[str, AffineNode], goals: dict, eps: float,
                 vmax=None):
        self.modules, self.nodes, self.goals, self.eps = modules, nodes, goals, eps
        self.vmax = vmax

    def latents(self) -> dict:
        return {k: m.goal_latent(self.goals[k]) for k, m in self.modules.items()}

    def __call__(self, q: torch.Tensor, latents: dict | None = None) -> torch.Tensor:
        B, d = q.shape
        zeros = torch.zeros(B, d, dtype=q.dtype, device=q.device)
        z = {k: q @ node.A.T + node.c for k, node in self.nodes.items()}
        J = {k: node.A.expand(B, *node.A.shape) for k, node in self.nodes.items()}
        state = TrainingData(q, zeros, torch.zeros(B, d, d, dtype=q.dtype, device=q.device),
                             zeros, z, J, self.goals, np.zeros(0))
        return policy_velocity(self.modules, state, self.eps, latents=latents, vmax=self.vmax)


def velocity_function(modules, nodes: dict[str, AffineNode], goals: dict,
                      eps: float, vmax=None) -> PolicyVelocity:
    """The whole policy's velocity (:class:`PolicyVelocity`) of ``modules``, the node maps
    converted to the modules' dtype (:func:`check_tree` computes them in float64; a float32
    training's modules run in float32)."""
    dtype = next(next(iter(modules.values())).parameters()).dtype
    nodes = {k: AffineNode(n.A.to(dtype), n.c.to(dtype)) for k, n in nodes.items()}
    return PolicyVelocity(modules, nodes, goals, eps, vmax)


def window_loss(step, w: Windows, latents: dict | None = None) -> torch.Tensor:
    """Mean over the windows and their steps of |x(t) - x_demo(t)|^2, Euler through
    ``step(x, dt, latents)``."""
    x = w.start
    total = torch.zeros((), dtype=x.dtype, device=x.device)
    for h in range(w.target.shape[1]):
        x = step(x, w.dt[:, h], latents)
        total = total + (((x - w.target[:, h]) ** 2).sum(-1) * w.weight).sum()
    return total / w.target.shape[1]


def demonstration_windows(data: TrainingData) -> Windows:
    """One window per demonstration: from its first state over all its time steps (the
    shorter ones held at their last state up to the longest's length)."""
    q, t, demos = _demonstrations(data, "the rollout error")
    demos = [rows for rows in demos if len(rows) > 1]
    if not demos:
        raise TreespecError("the rollout error needs demonstrations of two states or more")
    H = max(len(rows) for rows in demos) - 1
    targets, dts = [], []
    for rows in demos:
        pad = H - (len(rows) - 1)
        dt = np.diff(t[rows])
        targets.append(np.concatenate([q[rows[1:]], np.repeat(q[rows[-1:]], pad, 0)]))
        dts.append(np.concatenate([dt, np.full(pad, dt[-1])]))
    return _windows(data, [q[rows[0]] for rows in demos], targets, dts)


def euler_step(velocity: PolicyVelocity):
    """(x, dt, latents) -> x + dt v(x): one Euler step of ``velocity``, the step
    :func:`window_loss` takes."""

    def step(x, dt, latents):
        return x + dt[:, None] * velocity(x, latents)

    return step


def rollout_error(velocity: PolicyVelocity, w: Windows) -> float:
    """The window loss of ``velocity`` over ``w`` (no gradient): with
    :func:`demonstration_windows`, how far the whole rollouts from the demonstrations'
    starts stray from them (mean squared distance at the same times)."""
    with torch.no_grad():
        return float(window_loss(euler_step(velocity), w, velocity.latents()))


def run(params, velocity, w: Windows, iterations: int, lr: float, compile: bool,
        snapshot, warmup: float = 0.0) -> tuple[object, list[tuple[int, float]]]:
    """``iterations`` Adam steps on ``params`` against the window loss of ``velocity``,
    the learning rate rising linearly to ``lr`` over the first ``warmup`` fraction of them;
    (``snapshot()`` taken at the lowest loss, [(i, the loss before step i)] with the loss
    of the last weights as its last entry)."""
    step = euler_step(velocity)
    # the number of windows varies with the data: compiled with symbolic sizes, one graph
    # serves every data set of the same dimension (as fast per step as a graph for one
    # size, measured on LASA; a graph per window count cost a compile of about a minute
    # for each new count)
    fast = torch.compile(step, dynamic=True, options=SMALL_GRAPH_OPTIONS) if compile else step
    # every step after the first sees a state that requires grad; the first one's too,
    # so that torch.compile traces one graph instead of two (the state's gradient is
    # the input gradient the backward pass computes for the later steps anyway)
    train_windows = Windows(w.start.clone().requires_grad_(True), w.target, w.dt, w.weight)
    # Adam's first steps move every weight by about the learning rate, whatever its
    # gradient: from weights the epochs fitted, the full rate's first steps undid part of
    # the fit (GShape's window loss rose by half in the first 10 steps and took 20 to get
    # back); a linear ramp over the first quarter avoids that
    ramp = max(1.0, warmup * iterations)  # each step's rate is set before it
    opt = fused_adam(params, lr=lr)
    history: list[tuple[int, float]] = []
    best, best_loss = None, float("inf")
    for i in range(iterations + 1):
        final = i == iterations
        with torch.set_grad_enabled(not final):  # the last weights: a forward pass only
            latents = velocity.latents()  # once per iteration, for all its steps
            loss = window_loss(step, w, latents) if final else \
                window_loss(fast, train_windows, latents)
        value = float(loss.detach())
        if not np.isfinite(value):
            raise TreespecError(f"the rollout phase diverged at iteration {i} (loss {value}); "
                                f"try a smaller rollout_lr than {lr}")
        history.append((i, value))
        if value < best_loss:
            best, best_loss = snapshot(), value
        if final:
            break
        opt.zero_grad()
        loss.backward()
        for group in opt.param_groups:
            group["lr"] = lr * min(1.0, (i + 1) / ramp)
        opt.step()
    return best, history
