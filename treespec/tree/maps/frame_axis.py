"""``frame_axis``: a unit axis of a frame in world coordinates, z = R_f(q) e_k (R^3).

J[:, i] = w_i x z, w_i the world axis of revolute joint i (0 for prismatic).
"""

from __future__ import annotations

import casadi as ca

from .frame import FrameMap

AXES = {"x": 0, "y": 1, "z": 2}


class FrameAxis(FrameMap):
    type = "frame_axis"
    dim = 3

    def forward_config(self, kin, P):
        R, _, jid = kin.frame(self.spec.frame)
        z = R[:, AXES[self.spec.axis]]
        W = kin.angular_jacobian(jid)
        J = ca.horzcat(*[ca.cross(W[:, i], z) for i in range(W.shape[1])])
        return z, J

    def describe(self) -> str:
        return f"frame_axis({self.spec.frame}.{self.spec.axis})"
