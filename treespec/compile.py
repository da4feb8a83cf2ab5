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

import casadi as ca

from .tree import Tree

SX_OPTS = {"cse": True}


@dataclass
class Graph:
    """The symbolic pieces of one compiled tree."""

    q: ca.SX
    P: ca.SX
    z: dict[str, ca.SX]  # node -> coordinates
    J_edge: dict[str, ca.SX]  # node -> d z_node / d z_parent
    leaf_terms: dict[str, tuple[ca.SX, ca.SX, ca.SX]]  # leaf -> (p, M, Phi) on its node
    M_root: ca.SX
    p_root: ca.SX
    potential: ca.SX
    qd: ca.SX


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


def forward(tree: Tree, q: ca.SX, P: ca.SX) -> tuple[dict, dict]:
    """Coordinates of every node and the Jacobian of every edge."""
    kin = tree.robot.kinematics(q)
    z, J_edge = {"root": q}, {}
    for node in tree.task_nodes():
        if node.edge.from_config:
            z[node.name], J_edge[node.name] = node.edge.forward_config(kin, P)
        else:
            z[node.name], J_edge[node.name] = node.edge.forward(z[node.parent_name], P)
    return z, J_edge


def task_jacobians(tree: Tree, J_edge: dict[str, ca.SX]) -> dict[str, ca.SX]:
    """Each node's Jacobian with respect to q, chained along the edges."""
    J = {"root": ca.SX.eye(tree.robot.dof)}
    for node in tree.task_nodes():
        J[node.name] = J_edge[node.name] @ J[node.parent_name]
    return J


def build_graph(tree: Tree) -> Graph:
    q = ca.SX.sym("q", tree.robot.dof)
    P = ca.SX.sym("params", tree.params.size)
    z, J_edge = forward(tree, q, P)
    terms = {name: leaf.evaluate(z[leaf.node], P) for name, leaf in tree.leaves.items()}
    p = {n: ca.SX.zeros(node.dim) for n, node in tree.nodes.items()}
    M = {n: ca.SX.zeros(node.dim, node.dim) for n, node in tree.nodes.items()}
    for name, (pk, Mk, _) in terms.items():
        on = tree.leaves[name].node
        p[on] += pk
        M[on] += Mk
    for node in reversed(tree.task_nodes()):
        Je = J_edge[node.name]
        p[node.parent_name] += Je.T @ p[node.name]
        M[node.parent_name] += Je.T @ M[node.name] @ Je
    M_r, p_r = M["root"], p["root"]
    d = tree.robot.dof
    qd = cholesky_solve(M_r + tree.regularization * ca.SX.eye(d), p_r)
    phi = sum((t[2] for t in terms.values()), ca.SX(0))
    return Graph(q, P, z, J_edge, terms, M_r, p_r, phi, qd)


@dataclass
class CompiledFunctions:
    """CasADi Functions of a compiled tree, each named ``<policy>_<what>``."""

    policy: ca.Function  # (q, params) -> qd
    terms: ca.Function  # (q, params) -> (M_r, p_r)
    potential: ca.Function  # (q, params) -> Phi_r
    tasks: dict[str, ca.Function]  # node -> (q, params) -> (z, J)
    leaves: dict[str, ca.Function]  # leaf -> (q, params) -> (p, M) pulled back to the root
    deploy: dict[str, ca.Function]  # c_policy, c_potential: bounded SX blocks in MX (blocks.py)

    def all(self) -> dict[str, ca.Function]:
        out = {"policy": self.policy, "terms": self.terms, "potential": self.potential}
        out.update({f"task_{n}": f for n, f in self.tasks.items()})
        out.update({f"leaf_{n}": f for n, f in self.leaves.items()})
        out.update(self.deploy)
        return out


def compile_functions(tree: Tree) -> CompiledFunctions:
    from .blocks import deploy_functions

    g = build_graph(tree)
    name, ins, names = tree.name, [g.q, g.P], ["q", "params"]

    def fn(what, outs, onames):
        return ca.Function(f"{name}_{what}", ins, outs, names, onames, SX_OPTS)

    J = task_jacobians(tree, g.J_edge)
    tasks = {n: fn(f"task_{n}", [g.z[n], J[n]], ["z", "J"]) for n in tree.nodes}
    leaves = {}
    for lname, (pk, Mk, _) in g.leaf_terms.items():
        Jk = J[tree.leaves[lname].node]
        leaves[lname] = fn(f"leaf_{lname}", [Jk.T @ pk, Jk.T @ Mk @ Jk], ["p", "M"])
    return CompiledFunctions(
        policy=fn("policy", [g.qd], ["qd"]),
        terms=fn("terms", [g.M_root, g.p_root], ["M", "p"]),
        potential=fn("potential", [g.potential], ["phi"]),
        tasks=tasks,
        leaves=leaves,
        deploy=deploy_functions(tree),
    )
