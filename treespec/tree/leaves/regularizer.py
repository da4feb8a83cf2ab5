"""``regularizer``: zero desired velocity with a constant metric (Phi = 0, p = 0)."""

from __future__ import annotations

import casadi as ca

from .base import Leaf


class Regularizer(Leaf):
    type = "regularizer"

    def potential(self, z, P):
        return ca.SX(0.0)

    def metric(self, z, P):
        return self.spec.metric * ca.SX.eye(self.dim)
