"""The one-dimensional barrier shared by obstacle and joint-limit leaves.

For a distance d and a cutoff c:

    Phi(d) = gain/2 * max(1/d - 1/c, 0)^2      for d >= delta = c / 100
    Phi(d) = Phi(delta) + Phi'(delta) (d - delta)  below: continued along its tangent
    w(d)   = max(1 - d/c, 0)^2                 (metric weight, 0 beyond c)

Both vanish, with their first derivatives, at d = c. Below delta (1 mm for a
10 cm cutoff) the potential keeps rising linearly, so a state at, or inside, an
obstacle (a signed distance below 0) still gets a finite push out of it, the
same as at delta, instead of no push at all; the potential stays C^1 and
decreasing in d, so stability is unchanged.
"""

from __future__ import annotations

import casadi as ca

DELTA = 1e-2  # the tangent continuation starts at DELTA * cutoff


def _phi(d, gain: float, cutoff: float):
    r = ca.fmax(1.0 / d - 1.0 / cutoff, 0.0)
    return 0.5 * gain * r**2


def barrier_potential(d, gain: float, cutoff: float):
    delta = DELTA * cutoff
    phi_delta = float(_phi(delta, gain, cutoff))
    slope = -gain * (1.0 / delta - 1.0 / cutoff) / delta**2  # Phi'(delta)
    inside = phi_delta + slope * (d - delta)
    return ca.if_else(d >= delta, _phi(ca.fmax(d, delta), gain, cutoff), inside)


def barrier_weight(d, cutoff: float):
    return ca.fmax(1.0 - d / cutoff, 0.0) ** 2
