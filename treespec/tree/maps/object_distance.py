"""``object_distance``: signed distance from the parent's point to a scene object.

z = d(x, object) - radius (R^1), with d the object's signed distance (negative
inside; see :mod:`treespec.tree.geometry.distance` for boxes, cylinders, capsules
and spheres, and what happens on their edges and inside). The object's pose may
be a runtime parameter, so an obstacle moves without recompiling.
"""

from __future__ import annotations

from ...errors import SpecError, did_you_mean
from .base import EdgeMap, MapContext


class ObjectDistance(EdgeMap):
    type = "object_distance"

    def check(self, ctx: MapContext) -> int:
        if ctx.in_dim != 3:
            raise SpecError(ctx.issue(None, f"object_distance needs a 3-D point as its parent; "
                                      f"'{ctx.parent}' has dimension {ctx.in_dim}"))
        if self.spec.object not in ctx.scene:
            raise SpecError(ctx.issue("object", f"unknown scene object '{self.spec.object}'"
                                      + did_you_mean(self.spec.object, ctx.scene)))
        self.object = ctx.scene[self.spec.object]
        return 1

    def expression(self, x, P):
        return self.object.distance(x, P) - self.spec.radius

    def describe(self) -> str:
        return f"object_distance({self.spec.object})"
