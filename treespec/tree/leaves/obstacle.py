"""``obstacle``: a barrier on a 1-D distance node (e.g. ``sphere_distance``).

Phi(d) = gain/2 max(1/d - 1/c, 0)^2 and M(d) = metric max(1 - d/c, 0)^2
(see :mod:`treespec.tree.leaves.barrier`): the push grows without bound as the
distance goes to 0, and the leaf, metric included, vanishes beyond the cutoff c.
"""

from __future__ import annotations

from ...errors import SpecError
from .barrier import barrier_potential, barrier_weight
from .base import Leaf, LeafContext


class Obstacle(Leaf):
    type = "obstacle"

    def check(self, ctx: LeafContext) -> None:
        if ctx.dim != 1:
            raise SpecError(ctx.issue("node", f"an obstacle leaf needs a 1-D distance node; "
                                      f"'{ctx.node}' has dimension {ctx.dim}"))

    def potential(self, z, P):
        return barrier_potential(z[0], self.spec.gain, self.spec.cutoff)

    def metric(self, z, P):
        return self.spec.metric * barrier_weight(z[0], self.spec.cutoff)
