"""``sphere_distance``: distance from the parent's point x to a sphere's surface.

z = ||x - c|| - r (R^1); c and r may be runtime parameters.
"""

from __future__ import annotations

import casadi as ca

from .base import EdgeMap, MapContext


class SphereDistance(EdgeMap):
    type = "sphere_distance"

    def check(self, ctx: MapContext) -> int:
        self.center = ctx.value(self.spec.center, "center", ctx.in_dim)
        self.radius = ctx.value(self.spec.radius, "radius", 1)
        return 1

    def expression(self, x, P):
        return ca.norm_2(x - self.center.sx(P)) - self.radius.sx(P)
