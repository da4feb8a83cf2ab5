"""Integrate qd = pi(q) from one or many initial states.

``rollout`` uses the batched policy, so many starts cost one call per step.
Methods: ``euler`` (q += dt pi(q)) and ``rk4`` (classical Runge-Kutta).
"""

from __future__ import annotations

import numpy as np

from ..errors import TreespecError

MAX_STARTS = 100_000  # initial states of one rollout call
MAX_TRAJECTORY_BYTES = 2 << 30  # the trajectories are held in memory: (steps + 1) x N x dof


def check_rollout_size(starts: int, steps: int, dof: int) -> None:
    """Refuse a rollout whose trajectories would not fit the documented bounds, before
    anything is allocated (docs/safety.md)."""
    if starts > MAX_STARTS:
        raise TreespecError(f"{starts} starts; treespec rolls out up to {MAX_STARTS} at once "
                            "(split them)")
    need = (steps + 1) * starts * max(dof, 1) * 8
    if need > MAX_TRAJECTORY_BYTES:
        raise TreespecError(f"{starts} starts x {steps + 1} states x {dof} joints is {need} "
                            f"bytes of trajectories; treespec holds up to "
                            f"{MAX_TRAJECTORY_BYTES} ({MAX_TRAJECTORY_BYTES >> 20} MiB); use "
                            "fewer starts, a shorter duration or a larger dt")


def rollout(policy, q0, duration: float, dt: float, method: str = "rk4", **params) -> np.ndarray:
    """Trajectories of shape (steps + 1, N, dof) for q0 of shape (N, dof) or (dof,)."""
    q = np.atleast_2d(np.asarray(q0, dtype=float)).copy()
    if not (np.isfinite(duration) and np.isfinite(dt) and dt > 0 and duration >= 0):
        raise TreespecError(f"rollout: duration {duration} and dt {dt} must be finite, dt > 0")
    steps = int(round(duration / dt))
    check_rollout_size(q.shape[0], steps, q.shape[1])
    out = np.empty((steps + 1, *q.shape))
    out[0] = q

    with_status = getattr(policy, "batch_status", None)  # any object with batch() also works

    def f(x):
        if with_status is None:
            return policy.batch(x, **params)
        # a state whose input or result is not finite continues as NaN (a diverged rollout
        # stays visible in the trajectory instead of ending every rollout of the batch)
        qd, status = with_status(x, **params)
        if status is not None:
            qd[status != 0] = np.nan
        return qd

    for k in range(steps):
        if method == "euler":
            q = q + dt * f(q)
        elif method == "rk4":
            k1 = f(q)
            k2 = f(q + 0.5 * dt * k1)
            k3 = f(q + 0.5 * dt * k2)
            k4 = f(q + dt * k3)
            q = q + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            raise ValueError(f"unknown integration method '{method}'; known: euler, rk4")
        out[k + 1] = q
    return out if np.ndim(q0) == 2 else out[:, 0]
