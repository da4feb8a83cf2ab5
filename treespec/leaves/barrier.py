"""The one-dimensional barrier shared by obstacle and joint-limit leaves.

For a distance d > 0 and a cutoff c:

    Phi(d) = gain/2 * max(1/d - 1/c, 0)^2      (grows without bound as d -> 0)
    w(d)   = max(1 - d/c, 0)^2                 (metric weight, 0 beyond c)

Both vanish, with their first derivatives, at d = c. Distances below
``1e-6 c`` are clamped there (the barrier is defined outside the obstacle).
"""

from __future__ import annotations

import casadi as ca


def barrier_potential(d, gain: float, cutoff: float):
    d = ca.fmax(d, 1e-6 * cutoff)
    r = ca.fmax(1.0 / d - 1.0 / cutoff, 0.0)
    return 0.5 * gain * r**2


def barrier_weight(d, cutoff: float):
    return ca.fmax(1.0 - d / cutoff, 0.0) ** 2
