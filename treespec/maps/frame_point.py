"""``frame_point``: a point fixed in a URDF frame, in world coordinates.

z = p_f(q) + R_f(q) o (R^3), o the offset in the frame;
J[:, i] = a_i x (z - o_i) for revolute joints, a_i for prismatic ones.
"""

from __future__ import annotations

import casadi as ca

from .frame import FrameMap


class FramePoint(FrameMap):
    type = "frame_point"
    dim = 3

    def forward_config(self, kin, P):
        R, p, jid = kin.frame(self.spec.frame)
        z = p + R @ ca.DM(self.spec.offset)
        return z, kin.point_jacobian(jid, z)
