"""``frame_rotation``: the 9 entries of a frame's rotation R_f(q), row-major (R^9).

dR/dq_i = [w_i]x R, w_i the world axis of revolute joint i (0 for prismatic).
"""

from __future__ import annotations

import casadi as ca

from .frame import FrameMap


def _rows(R: ca.SX) -> ca.SX:
    return ca.vertcat(R[0, :].T, R[1, :].T, R[2, :].T)


class FrameRotation(FrameMap):
    type = "frame_rotation"
    dim = 9

    def forward_config(self, kin, P):
        R, _, jid = kin.frame(self.spec.frame)
        W = kin.angular_jacobian(jid)
        cols = [_rows(ca.cross(ca.repmat(W[:, i], 1, 3), R)) for i in range(W.shape[1])]
        return _rows(R), ca.horzcat(*cols)
