"""``affine``: y = A x + b, A of shape (out, in)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import SpecError
from .base import EdgeMap, MapContext


class Affine(EdgeMap):
    type = "affine"

    def check(self, ctx: MapContext) -> int:
        rows = {len(r) for r in self.spec.A}
        if rows != {ctx.in_dim}:
            raise SpecError(ctx.issue("A", f"every row of A must have {ctx.in_dim} entries "
                                      f"(the parent's dimension), found {sorted(rows)}"))
        self.A = np.asarray(self.spec.A, dtype=float)
        m = self.A.shape[0]
        self.b = np.zeros(m) if self.spec.b is None else np.asarray(self.spec.b, dtype=float)
        if self.b.shape != (m,):
            raise SpecError(ctx.issue("b", f"b must have {m} entries (the rows of A), "
                                      f"found {self.b.size}"))
        return m

    def expression(self, x, P):
        return ca.DM(self.A) @ x + ca.DM(self.b)
