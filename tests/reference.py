"""Independent numpy versions of treespec's leaves and of the tree's solution.

Written from the formulas in docs/leaves.md, not from the compiler, so that
tests can compare the compiled policy with a brute-force weighted
least-squares solve.
"""

from __future__ import annotations

import numpy as np


def attractor(z, goal, gain=1.0, max_speed=0.5, metric=10.0):
    eta = max_speed / gain
    e = z - goal
    p = -metric * gain * eta * e / np.sqrt(e @ e + eta**2)
    return p, metric * np.eye(z.size)


def attractor_potential(z, goal, gain=1.0, max_speed=0.5, metric=10.0):
    eta = max_speed / gain
    e = z - goal
    return metric * gain * eta * (np.sqrt(e @ e + eta**2) - eta)


def _barrier(d, gain, cutoff):
    """(-dPhi/dd, Phi, w) of the shared 1-D barrier."""
    delta = 1e-2 * cutoff  # below it the potential continues along its tangent
    r = max(1.0 / max(d, delta) - 1.0 / cutoff, 0.0)
    force = gain * r / max(d, delta) ** 2
    phi = 0.5 * gain * r**2 + (force * (delta - d) if d < delta else 0.0)
    return force, phi, max(1.0 - d / cutoff, 0.0) ** 2


def obstacle(d, gain=1e-3, cutoff=0.1, metric=10.0):
    force, _, w = _barrier(float(d[0]), gain, cutoff)
    return np.array([force]), np.array([[metric * w]])


def joint_limits(q, lower, upper, gain=1e-3, margin=0.0, cutoff=0.3, metric=10.0):
    p, m = np.zeros(q.size), np.zeros(q.size)
    for i in range(q.size):
        if not (np.isfinite(lower[i]) and np.isfinite(upper[i])):
            continue
        f_lo, _, w_lo = _barrier(q[i] - lower[i] - margin, gain, cutoff)
        f_hi, _, w_hi = _barrier(upper[i] - margin - q[i], gain, cutoff)
        p[i] = f_lo - f_hi
        m[i] = metric * (w_lo + w_hi)
    return p, np.diag(m)


def posture(z, rest, gain=1.0, metric=0.1):
    return -metric * gain * (z - rest), metric * np.eye(z.size)


def regularizer(z, metric=0.1):
    return np.zeros(z.size), metric * np.eye(z.size)


def within_velocity_limits(qd, vmax):
    """The documented bound (docs/sim.md), written out: the largest c <= 1 with
    |c qd_i| <= vmax_i for every joint, times qd."""
    qd = np.asarray(qd, float)
    c = 1.0
    for v, lim in zip(qd, vmax, strict=True):
        if np.isfinite(lim) and abs(v) > lim:
            c = min(c, lim / abs(v))
    return c * qd


def least_squares_policy(terms, dof, eps):
    """argmin_u sum_k ||v_k - J_k u||^2_{M_k} + eps ||u||^2, by a stacked lstsq.

    ``terms`` holds (J_k, p_k, M_k) with p_k = M_k v_k. Each M_k is split
    into its eigenvectors; directions with zero weight drop out (their p is 0).
    """
    rows, rhs = [np.sqrt(eps) * np.eye(dof)], [np.zeros(dof)]
    for J, p, M in terms:
        lam, V = np.linalg.eigh(0.5 * (M + M.T))
        keep = lam > 1e-14 * max(1.0, lam.max(initial=0.0))
        lam, V = lam[keep], V[:, keep]
        rows.append(np.sqrt(lam)[:, None] * (V.T @ J))
        rhs.append((V.T @ p) / np.sqrt(lam))
    u, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return u
