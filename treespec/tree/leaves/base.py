"""The leaf base class: a natural-gradient-flow subtask policy on one node.

Every leaf gives a potential Phi(z) and a positive (semi)definite metric M(z);
its policy is ``p = M v = -grad Phi`` (DESIGN.md section 1), the gradient
taken by CasADi on a pure symbol, so the stability theorem holds by
construction and ``Phi`` can be emitted for checks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca

from ...errors import SpecError
from ...spec.source import PathKey, SourceMap
from ..params import Params, Value, resolve_goal, resolve_value
from ..robot import Robot


@dataclass
class LeafContext:
    robot: Robot
    params: Params
    smap: SourceMap
    path: PathKey  # e.g. ('leaves', 'reach')
    node: str
    dim: int

    def value(self, raw, key: str, size: int | None = None) -> Value:
        return resolve_value(raw, self.params, self.smap, (*self.path, key), size, key)

    def goal(self, raw, size: int):
        """A goal value, or a goal in a pose parameter (:class:`~treespec.tree.params.PoseGoal`)."""
        return resolve_goal(raw, self.params, self.smap, (*self.path, "goal"), size)

    def issue(self, key: str | None, message: str):
        return self.smap.issue(self.path if key is None else (*self.path, key), message)


class Leaf:
    type: ClassVar[str]
    root_only: ClassVar[bool] = False
    learnable: ClassVar[bool] = False

    def __init__(self, spec, ctx: LeafContext):
        self.spec = spec
        self.node = ctx.node
        self.dim = ctx.dim
        if self.root_only and ctx.node != "root":
            raise SpecError(ctx.issue("node", f"a {self.type} leaf acts on the configuration "
                                      f"space; its node must be 'root', not '{ctx.node}'"))
        self.check(ctx)

    def check(self, ctx: LeafContext) -> None:
        """Validate against the node; raise located errors."""

    def potential(self, z: ca.SX, P: ca.SX) -> ca.SX:
        raise NotImplementedError

    def metric(self, z: ca.SX, P: ca.SX) -> ca.SX:
        raise NotImplementedError

    def evaluate(self, z: Any, P: Any) -> tuple[Any, Any, Any]:
        """``(p, M, Phi)`` at ``z``: p = -grad Phi (n), M (n x n), Phi (scalar)."""
        zs = ca.SX.sym("z", self.dim)
        ps = ca.SX.sym("P", P.shape[0])
        phi = self.potential(zs, ps)
        f = ca.Function("leaf", [zs, ps], [-ca.gradient(phi, zs), self.metric(zs, ps), phi])
        p, M, value = f(z, P)
        return p, M, value

    def describe(self) -> str:
        return self.type
