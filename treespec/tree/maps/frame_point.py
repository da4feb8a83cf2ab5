"""``frame_point``: a point fixed in a URDF frame, in world coordinates.

z = p_f(q) + R_f(q) o (R^3), o the offset in the frame;
J[:, i] = a_i x (z - o_i) for revolute joints, a_i for prismatic ones.
"""

from __future__ import annotations

from .frame import FrameMap


class FramePoint(FrameMap):
    type = "frame_point"
    dim = 3

    def forward_config(self, kin, P):
        return kin.point(self.spec.frame, self.spec.offset)
