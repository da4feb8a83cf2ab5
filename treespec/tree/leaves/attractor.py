"""``attractor``: pull a node's coordinates z to a goal g.

With e = z - g, s the metric at the goal, k the gain (1/s) and
eta = max_speed / k (a length):

    Phi(z) = s k eta (sqrt(|e|^2 + eta^2) - eta)
    p      = -s k eta e / sqrt(|e|^2 + eta^2)

so with a constant metric s I the desired velocity v = M^-1 p is -k e near
the goal and saturates at ``max_speed`` far from it. The metric is constant
(``metric: 10``, paper default) or distance-shaped:
M = (far + (near - far) exp(-|e|^2 / (2 length^2))) I, with s = near.
"""

from __future__ import annotations

import casadi as ca

from ...spec.models import DistanceMetric
from .base import Leaf, LeafContext


class Attractor(Leaf):
    type = "attractor"

    def check(self, ctx: LeafContext) -> None:
        self.goal = ctx.goal(self.spec.goal, ctx.dim)
        m = self.spec.metric
        self.scale = m.near if isinstance(m, DistanceMetric) else \
            (m.value if hasattr(m, "value") else float(m))
        self.eta = self.spec.max_speed / self.spec.gain

    def potential(self, z, P):
        e = z - self.goal.sx(P)
        k, eta = self.spec.gain, self.eta
        return self.scale * k * eta * (ca.sqrt(ca.sumsqr(e) + eta**2) - eta)

    def metric(self, z, P):
        m = self.spec.metric
        if not isinstance(m, DistanceMetric):
            return self.scale * ca.SX.eye(self.dim)
        e = z - self.goal.sx(P)
        w = m.far + (m.near - m.far) * ca.exp(-ca.sumsqr(e) / (2 * m.length**2))
        return w * ca.SX.eye(self.dim)
