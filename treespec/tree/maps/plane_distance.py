"""``plane_distance``: signed distance from the parent's point x to a plane.

z = n^T (x - x0) / ||n|| - offset (R^1), positive on the side the normal points
to; x0 is ``point`` (default the origin). n, x0 and offset may be parameters.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import SpecError
from .base import EdgeMap, MapContext


class PlaneDistance(EdgeMap):
    type = "plane_distance"

    def check(self, ctx: MapContext) -> int:
        self.normal = ctx.value(self.spec.normal, "normal", ctx.in_dim)
        if self.normal.param is None and np.linalg.norm(self.normal.const) == 0:
            raise SpecError(ctx.issue("normal", "the normal must not be zero"))
        point = self.spec.point if self.spec.point is not None else [0.0] * ctx.in_dim
        self.point = ctx.value(point, "point", ctx.in_dim)
        self.offset = ctx.value(self.spec.offset, "offset", 1)
        return 1

    def expression(self, x, P):
        n = self.normal.sx(P)
        return ca.dot(n, x - self.point.sx(P)) / ca.norm_2(n) - self.offset.sx(P)
