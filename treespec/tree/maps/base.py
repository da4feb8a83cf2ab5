"""The edge-map base class: psi_e maps a parent's coordinates to a child's.

A map is built from its spec during the semantic pass (``__init__`` checks
names and sizes and raises located errors) and afterwards only computes.
Generic maps give ``expression(x, P)``; the edge Jacobian is taken by CasADi
on a pure input symbol. Maps from the configuration space (``from_config``)
use the robot's kinematics and give their value and Jacobian directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import casadi as ca

from ...spec.source import PathKey, SourceMap
from ..params import Params, Value, resolve_value
from ..robot import Kinematics, Robot


@dataclass
class MapContext:
    """What a map may look at while it is checked: its parent and the spec."""

    robot: Robot
    params: Params
    smap: SourceMap
    path: PathKey  # the path of the map in the spec, e.g. ('nodes', 'hand', 'map')
    parent: str
    in_dim: int
    scene: dict = field(default_factory=dict)  # name -> geometry.objects.SceneObject

    def value(self, raw, key: str, size: int | None = None) -> Value:
        return resolve_value(raw, self.params, self.smap, (*self.path, key), size, key)

    def issue(self, key: str | int | None, message: str):
        path = self.path if key is None else (*self.path, key)
        return self.smap.issue(path, message)


class EdgeMap:
    """psi_e: R^in_dim -> R^out_dim."""

    type: ClassVar[str]
    from_config: ClassVar[bool] = False  # needs the parent to be the root q

    def __init__(self, spec, ctx: MapContext):
        self.spec = spec
        self.in_dim = ctx.in_dim
        self.out_dim = self.check(ctx)

    def check(self, ctx: MapContext) -> int:
        """Validate against the context; return the output dimension."""
        raise NotImplementedError

    def expression(self, x: Any, P: Any) -> Any:
        raise NotImplementedError

    def forward(self, x: Any, P: Any) -> tuple[Any, Any]:
        """Child coordinates ``y`` (out_dim) and edge Jacobian ``dy/dx`` (out_dim x in_dim).

        The edge's Function (its expression and CasADi's Jacobian of it) is built once per
        map and called wherever the edge is needed: by every deployment block whose leaves
        sit below it, by the whole graph, by training's function."""
        n = int(P.shape[0])
        f = self.__dict__.get("_edge_function")
        if f is None or f.size1_in(1) != n:
            xs = ca.SX.sym("x", self.in_dim)
            ps = ca.SX.sym("P", n)
            y = self.expression(xs, ps)
            f = ca.Function("edge", [xs, ps], [y, ca.jacobian(y, xs)])
            self._edge_function = f
        value, jac = f(x, P)
        return value, jac

    def forward_config(self, kin: Kinematics, P: ca.SX) -> tuple[ca.SX, ca.SX]:
        """For ``from_config`` maps: value and Jacobian with respect to q."""
        raise NotImplementedError

    def describe(self) -> str:
        return self.type
