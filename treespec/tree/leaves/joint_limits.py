"""``joint_limits``: barriers at the robot's joint limits, on the root.

For each bounded joint i with limits [lo, hi] and a margin m, the distances
d_lo = q_i - (lo + m) and d_hi = (hi - m) - q_i each get the barrier of
:mod:`treespec.tree.leaves.barrier` with the leaf's cutoff; the metric is diagonal,
M_ii = metric (w(d_lo) + w(d_hi)). Unbounded (continuous) joints are skipped.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import SpecError
from .barrier import barrier_potential, barrier_weight
from .base import Leaf, LeafContext


class JointLimits(Leaf):
    type = "joint_limits"
    root_only = True

    def check(self, ctx: LeafContext) -> None:
        lo, hi = ctx.robot.lower + self.spec.margin, ctx.robot.upper - self.spec.margin
        self.bounded = [i for i in range(ctx.dim) if np.isfinite(lo[i]) and np.isfinite(hi[i])]
        if not self.bounded:
            raise SpecError(ctx.issue(None, "the robot has no joint with finite limits"))
        bad = [ctx.robot.joint_names[i] for i in self.bounded if lo[i] >= hi[i]]
        if bad:
            raise SpecError(ctx.issue("margin", f"the margin closes the range of {bad}"))
        self.lo, self.hi = lo, hi

    def _distances(self, z):
        return [(z[i] - self.lo[i], self.hi[i] - z[i]) for i in self.bounded]

    def potential(self, z, P):
        g, c = self.spec.gain, self.spec.cutoff
        return sum(barrier_potential(a, g, c) + barrier_potential(b, g, c)
                   for a, b in self._distances(z))

    def metric(self, z, P):
        c = self.spec.cutoff
        diag = ca.SX.zeros(self.dim)
        for i, (a, b) in zip(self.bounded, self._distances(z), strict=True):
            diag[i] = self.spec.metric * (barrier_weight(a, c) + barrier_weight(b, c))
        return ca.diag(diag)
