"""``sphere_distance``: distance from the parent's point x to a sphere's surface.

z = ||x - c|| - r (R^1); c and r may be runtime parameters. The norm is
:func:`treespec.tree.geometry.distance.safe_norm`, whose gradient is finite (zero)
at the centre, where ||x - c|| has none.
"""

from __future__ import annotations

from ..geometry.distance import safe_norm
from .base import EdgeMap, MapContext


class SphereDistance(EdgeMap):
    type = "sphere_distance"

    def check(self, ctx: MapContext) -> int:
        self.center = ctx.value(self.spec.center, "center", ctx.in_dim)
        self.radius = ctx.value(self.spec.radius, "radius", 1)
        return 1

    def expression(self, x, P):
        return safe_norm(x - self.center.sx(P)) - self.radius.sx(P)
