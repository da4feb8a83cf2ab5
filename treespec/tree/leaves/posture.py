"""``posture``: a weak attractor to a rest configuration.

Phi = metric k/2 |z - rest|^2, M = metric I, so v = -k (z - rest). On the
root the rest defaults to the middle of each joint's range (0 where unbounded).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import SpecError
from .base import Leaf, LeafContext


class Posture(Leaf):
    type = "posture"

    def check(self, ctx: LeafContext) -> None:
        raw = self.spec.rest
        if raw is None:
            if ctx.node != "root":
                raise SpecError(ctx.issue("rest", f"a posture leaf on '{ctx.node}' needs a rest "
                                          "value (the default, mid-range, exists on 'root' only)"))
            lo, hi = ctx.robot.lower, ctx.robot.upper
            bounded = np.isfinite(lo) & np.isfinite(hi)
            raw = np.where(bounded, 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)),
                           0.0).tolist()
        self.rest = ctx.value(raw, "rest", ctx.dim)

    def potential(self, z, P):
        return 0.5 * self.spec.metric * self.spec.gain * ca.sumsqr(z - self.rest.sx(P))

    def metric(self, z, P):
        return self.spec.metric * ca.SX.eye(self.dim)
