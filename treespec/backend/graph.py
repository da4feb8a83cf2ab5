"""Tree -> CasADi Functions: forward pass, leaf evaluation, backward pass, resolve.

One SX graph per output over the inputs ``q`` (dof) and ``params`` (the packed
parameter vector). The forward pass runs the edge maps in topological order
(the kinematic chain is built once and shared by every frame); the backward
pass accumulates, from the leaves to the root,

    p_u = sum_j J_ej^T p_vj,        M_u = sum_j J_ej^T M_vj J_ej,

and the resolve is an explicit Cholesky solve of (M_r + eps_r I) qd = p_r.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..tree.build import Tree

SX_OPTS = {"cse": True}


@dataclass
class Graph:
    """The symbolic pieces of one compiled tree."""

    q: Any  # SX, or MX when the tree has learned leaves
    P: Any
    z: dict[str, Any]  # node -> coordinates
    J_edge: dict[str, Any]  # node -> d z_node / d z_parent
    leaf_terms: dict[str, tuple[Any, Any, Any]]  # leaf -> (p, M, Phi) on its node
    M_root: Any
    p_root: Any
    potential: Any
    qd: Any


def cholesky_solve(A: ca.SX, b: ca.SX) -> ca.SX:
    """Solve A x = b for symmetric positive definite A by an unrolled Cholesky."""
    n = A.shape[0]
    L: dict[tuple[int, int], ca.SX] = {}
    for j in range(n):
        s = A[j, j] - sum((L[j, k] ** 2 for k in range(j)), ca.SX(0))
        L[j, j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j] - sum((L[i, k] * L[j, k] for k in range(j)), ca.SX(0))
            L[i, j] = s / L[j, j]
    y: dict[int, ca.SX] = {}
    for i in range(n):
        y[i] = (b[i] - sum((L[i, k] * y[k] for k in range(i)), ca.SX(0))) / L[i, i]
    x: dict[int, ca.SX] = {}
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k, i] * x[k] for k in range(i + 1, n)), ca.SX(0))) / L[i, i]
    return ca.vertcat(*[x[i] for i in range(n)])


def frame_nodes(tree: Tree) -> list[str]:
    return [n.name for n in tree.task_nodes() if n.edge.from_config]


def kinematics_function(tree: Tree, frames: list[str], extra=()) -> ca.Function:
    """SX (q, params) -> z_c, J_c (dense) for the given frame nodes: one shared chain.

    ``extra``: functions (kinematics, P) -> SX whose values follow, on the same chain.
    """
    q = ca.SX.sym("q", tree.robot.dof)
    P = ca.SX.sym("params", tree.params.size)
    kin = tree.robot.kinematics(q)
    outs = []
    for c in frames:
        z, J = tree.nodes[c].edge.forward_config(kin, P)
        outs += [z, ca.densify(J)]
    outs += [ca.densify(f(kin, P)) for f in extra]
    return ca.Function(f"{tree.name}_kin", [q, P], outs, SX_OPTS)


def resolve(M: ca.SX, p: ca.SX, eps: float, vmax: np.ndarray | None = None) -> ca.SX:
    """qd = (M_r + eps_r I)^-1 p_r, bounded by ``vmax`` (:func:`bound_velocity`), not
    finite wherever M_r or p_r is not.

    A formula outside its domain (log(0) in an expression map) gives an infinite
    metric, whose solve is a finite qd of 0: that would be a silent wrong answer. The
    result is divided by (sum |M_r| + sum |p_r| < inf), 1 where the terms are finite
    (qd / 1 is qd, bit for bit) and 0 where they are not, so the policy's status is 2
    there, in Python and in the exported C alike."""
    d = M.shape[0]
    qd = cholesky_solve(M + eps * ca.SX.eye(d), p)
    finite = ca.sum1(ca.sum2(ca.fabs(M))) + ca.sum1(ca.fabs(p)) < ca.inf
    return bound_velocity(qd / finite, vmax)


def bound_velocity(qd, vmax: np.ndarray | None):
    """qd / max(1, max_i |qd_i| / vmax_i): the whole velocity scaled by one positive
    factor until every joint is within its limit (joints with an infinite limit take no
    part). A positive scale keeps the direction, and with it the sign of the root
    potential's rate, so the policy stays stable; where no joint is over its limit the
    factor is 1 and qd is the paper's resolve bit for bit. A NaN stays NaN (fmax ignores
    it), so a non-finite policy keeps its status."""
    if vmax is None or not np.isfinite(vmax).any():
        return qd
    ratios = [ca.fabs(qd[i]) * ((1 + BOUND_MARGIN) / float(v))
              for i, v in enumerate(vmax) if np.isfinite(v)]
    return qd / ca.fmax(1.0, ca.mmax(ca.vertcat(*ratios)))


BOUND_MARGIN = 1e-12  # the bound's scale is this much smaller than the exact one, so that
# the rounding of the division never leaves a joint a few ulps above its limit


def resolve_function(tree: Tree) -> ca.Function:
    """SX (M_r, p_r) -> qd = (M_r + eps_r I)^-1 p_r, bounded (:func:`resolve`)."""
    d = tree.robot.dof
    M, p = ca.SX.sym("M", d, d), ca.SX.sym("p", d)
    return ca.Function(f"{tree.name}_resolve", [M, p],
                       [resolve(M, p, tree.regularization, tree.robot.velocity)], SX_OPTS)


def forward(tree: Tree, q: Any, P: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """Coordinates of every node and the Jacobian of every edge (SX or MX inputs)."""
    z: dict[str, Any] = {"root": q}
    J_edge: dict[str, Any] = {}
    frames = frame_nodes(tree)
    if isinstance(q, ca.MX) and frames:
        called = kinematics_function(tree, frames)(q, P)
        out = [called] if isinstance(called, ca.MX) else list(called)
        for i, c in enumerate(frames):
            z[c], J_edge[c] = out[2 * i], out[2 * i + 1]
    elif frames:
        kin = tree.robot.kinematics(q)
        for c in frames:
            z[c], J_edge[c] = tree.nodes[c].edge.forward_config(kin, P)
    for node in tree.task_nodes():
        if not node.edge.from_config:
            z[node.name], J_edge[node.name] = node.edge.forward(z[node.parent_name], P)
    return z, J_edge


def task_jacobians(tree: Tree, J_edge: dict, sym=ca.SX) -> dict:
    """Each node's Jacobian with respect to q, chained along the edges (``sym``: SX or MX)."""
    J = {"root": sym.eye(tree.robot.dof)}
    for node in tree.task_nodes():
        J[node.name] = J_edge[node.name] @ J[node.parent_name]
    return J


def pull_back(tree: Tree, terms: dict[str, tuple[Any, Any]], J_edge: dict[str, Any],
              nodes, sym) -> tuple[dict[str, Any], dict[str, Any]]:
    """The backward pass, the one for the whole graph and for the deployable blocks:
    each leaf's (p_k, M_k) summed at its node, then, from the leaves to the root over
    every edge in ``J_edge`` (reverse topological order),

        p_u += J_e^T p_v,        M_u += J_e^T M_v J_e        (edge e: u -> v).

    ``nodes``: those whose sums are kept (every node the edges and leaves touch).
    Returns p and M by node."""
    p = {n: sym.zeros(tree.nodes[n].dim) for n in nodes}
    M = {n: sym.zeros(tree.nodes[n].dim, tree.nodes[n].dim) for n in nodes}
    for name, (pk, Mk) in terms.items():
        on = tree.leaves[name].node
        p[on] += pk
        M[on] += Mk
    for node in reversed(tree.task_nodes()):
        if node.name in J_edge:
            Je = J_edge[node.name]
            p[node.parent_name] += Je.T @ p[node.name]
            M[node.parent_name] += Je.T @ M[node.name] @ Je
    return p, M


def has_learned(tree: Tree) -> bool:
    return any(leaf.learnable for leaf in tree.leaves.values())


def build_graph(tree: Tree, fixed_only: bool = False) -> Graph:
    """The whole tree as one graph: SX, or MX when learned leaves (compact MX code) are in it.

    ``fixed_only`` leaves the learned leaves out (the terms training holds fixed).
    """
    sym: Any = ca.MX if has_learned(tree) and not fixed_only else ca.SX  # generic code below
    q = sym.sym("q", tree.robot.dof)
    P = sym.sym("params", tree.params.size)
    z, J_edge = forward(tree, q, P)
    terms = {name: leaf.evaluate(z[leaf.node], P) for name, leaf in tree.leaves.items()
             if not (fixed_only and leaf.learnable)}
    p, M = pull_back(tree, {k: t[:2] for k, t in terms.items()}, J_edge, tree.nodes, sym)
    M_r, p_r = M["root"], p["root"]
    if sym is ca.SX:
        qd = resolve(M_r, p_r, tree.regularization, tree.robot.velocity)
    else:
        qd = resolve_function(tree)(M_r, p_r)
    phi = sum((t[2] for t in terms.values()), sym(0))
    return Graph(q, P, z, J_edge, terms, M_r, p_r, phi, qd)


def training_function(tree: Tree) -> ca.Function:
    """SX (q, params) -> M_fixed, p_fixed, then z_k, J_k of every learned leaf's node.

    Everything a training step needs that does not depend on the learned weights.
    """
    g = build_graph(tree, fixed_only=True)
    J = task_jacobians(tree, g.J_edge, type(g.q))
    nodes = [leaf.node for leaf in tree.leaves.values() if leaf.learnable]
    outs = [ca.densify(g.M_root), g.p_root]
    for n in nodes:
        outs += [g.z[n], ca.densify(J[n])]
    return ca.Function(f"{tree.name}_training", [g.q, g.P], outs, SX_OPTS)
