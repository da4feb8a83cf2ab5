"""The centres of a collision leaf's body spheres, stacked: z in R^(3 S).

z[3k:3k+3] = p_f(q) + R_f(q) o_k for sphere k on frame f with offset o_k, and
its rows of J as for ``frame_point``. Built by the collision leaf's expansion
(:mod:`treespec.tree.collision`), not written in specs.
"""

from __future__ import annotations

import casadi as ca

from .base import EdgeMap, MapContext


class SpherePoints(EdgeMap):
    type = "sphere_points"
    from_config = True

    def check(self, ctx: MapContext) -> int:
        return 3 * len(self.spec.spheres)  # links were checked by the expansion

    def forward_config(self, kin, P):
        points = [kin.point(s.link, s.offset) for s in self.spec.spheres]
        return ca.vertcat(*[z for z, _ in points]), ca.vertcat(*[J for _, J in points])

    def describe(self) -> str:
        links = list(dict.fromkeys(s.link for s in self.spec.spheres))
        return f"sphere centres ({len(self.spec.spheres)} on {len(links)} links)"
