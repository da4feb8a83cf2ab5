"""``collision``: an obstacle barrier on every (sphere, object) and (sphere, sphere) pair.

The leaf sits on the node of stacked sphere centres (:mod:`treespec.tree.collision`).
For a pair at signed distance d(x) (the object's distance less the sphere's
radius, or the centres' distance less both radii) it adds, with the barrier of
:mod:`treespec.tree.leaves.barrier` and u = grad d,

    Phi = Phi_c(d),   p = -Phi_c'(d) u,   M = metric w_c(d) u u^T

at the pair's sphere centres: exactly an ``obstacle`` leaf on a distance node,
pulled back to the centres. Pairs beyond their cutoff contribute nothing. Each
kind of pair is one small CasADi Function called once per pair, so MX graphs
stay compact; the deployed C evaluates the pairs in loops instead
(:mod:`treespec.backend.collision_c`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ..geometry.distance import sphere_distance
from .barrier import barrier_potential, barrier_weight
from .base import Leaf, LeafContext


class Collision(Leaf):
    type = "collision"

    def __init__(self, spec, ctx: LeafContext, group, scene: dict):
        self.group = group
        self.objects = {o: scene[o] for o in group.obstacles}
        self.n_par = ctx.params.size
        self._fns: dict | None = None
        super().__init__(spec, ctx)

    def _pair_function(self, obj: str | None, cutoff: float) -> ca.Function:
        """(x (3 or 6: both centres), r, P) -> (p, M, Phi, d) of one pair."""
        n = 3 if obj is not None else 6
        x, r, P = ca.SX.sym("x", n), ca.SX.sym("r"), ca.SX.sym("P", self.n_par)
        d = self.objects[obj].distance(x, P) - r if obj is not None else \
            sphere_distance(x[:3], x[3:], r)
        s = self.spec
        phi = barrier_potential(d, s.gain, cutoff)
        u = ca.gradient(d, x)
        M = s.metric * barrier_weight(d, cutoff) * (u @ u.T)
        return ca.Function(f"pair_{obj or 'self'}", [x, r, P], [-ca.gradient(phi, x), M, phi, d])

    def _functions(self) -> dict:
        """One pair Function per (object, cutoff), built once for the graph, the distances
        and the checks alike."""
        if self._fns is None:
            self._fns = {}
            for pair in self.group.pairs:
                key = (pair.obj, pair.cutoff)
                if key not in self._fns:
                    self._fns[key] = self._pair_function(pair.obj, pair.cutoff)
        return self._fns

    def _calls(self, z: Any, P: Any):
        fns = self._functions()
        for pair in self.group.pairs:
            xa = z[3 * pair.a:3 * pair.a + 3]
            x = xa if pair.b is None else ca.vertcat(xa, z[3 * pair.b:3 * pair.b + 3])
            yield pair, fns[pair.obj, pair.cutoff](x, pair.radius, P)

    def evaluate(self, z: Any, P: Any) -> tuple[Any, Any, Any]:
        sym = type(z) if isinstance(z, (ca.SX, ca.MX)) else ca.SX
        S = len(self.group.spheres)
        p: list[Any] = [sym.zeros(3) for _ in range(S)]
        M: dict[tuple[int, int], Any] = {}
        phi = sym(0)
        for pair, (pk, Mk, phik, _) in self._calls(z, P):
            a = pair.a
            phi += phik
            if pair.b is None:
                p[a] += pk
                M[a, a] = M.get((a, a), 0) + Mk
                continue
            b = pair.b
            p[a] += pk[:3]
            p[b] += pk[3:]
            for i, j, block in ((a, a, Mk[:3, :3]), (b, b, Mk[3:, 3:]), (a, b, Mk[:3, 3:]),
                                (b, a, Mk[3:, :3])):
                M[i, j] = M.get((i, j), 0) + block
        rows = [[M.get((i, j), sym(3, 3)) for j in range(S)] for i in range(S)]
        return ca.vertcat(*p), ca.blockcat(rows) if S else sym(0, 0), phi

    def distances(self, z: Any, P: Any) -> Any:
        """The signed distance of every pair (``group.pairs``' order)."""
        return ca.vertcat(*[out[3] for _, out in self._calls(z, P)])

    def describe(self) -> str:
        return self.group.describe()
