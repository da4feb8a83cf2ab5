"""``point_distance``: distance between two points on two URDF frames, less their radii.

z = |p_a(q) - p_b(q)| - radius (R^1), p_a = p_f(q) + R_f(q) o for each frame
and offset; J = u^T (J_a - J_b) with u the unit vector from b to a (the norm is
:func:`treespec.tree.geometry.distance.safe_norm`, so J is finite, zero, where the
points meet). Two spheres on two links: the map of self-collision pairs.
"""

from __future__ import annotations

import casadi as ca

from ...errors import SpecError, did_you_mean
from ..geometry.distance import safe_norm
from .frame import FRAMES_HINT, FrameMap


class PointDistance(FrameMap):
    type = "point_distance"
    dim = 1

    def check(self, ctx) -> int:
        self.check_frame(ctx)
        if self.spec.other_frame not in ctx.robot.frame_names:
            raise SpecError(ctx.issue("other_frame", f"unknown frame '{self.spec.other_frame}'"
                                      + did_you_mean(self.spec.other_frame,
                                                     ctx.robot.frame_names) + FRAMES_HINT))
        return 1

    def forward_config(self, kin, P):
        za, Ja = kin.point(self.spec.frame, self.spec.offset)
        zb, Jb = kin.point(self.spec.other_frame, self.spec.other_offset)
        v = za - zb
        n = safe_norm(v)
        u = v / ca.sqrt(ca.fmax(ca.sumsqr(v), 1e-24))
        return n - self.spec.radius, u.T @ (Ja - Jb)

    def describe(self) -> str:
        return f"point_distance({self.spec.frame}, {self.spec.other_frame})"
