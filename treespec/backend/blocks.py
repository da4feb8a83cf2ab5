"""The deployable policy: one MX graph over bounded SX blocks.

A single SX graph of a large tree generates one huge C function whose gcc
time grows faster than its size (64 sphere obstacles: 13k instructions, 9 s).
For deployment the tree is therefore cut into SX functions of bounded size,
composed in an MX graph:

    kin(q, P)              -> z_c, J_c   for every frame node c (one kinematic chain)
    block_b(q, P, z_c, J_c) -> p_r, M_r, Phi   for a group of at most LEAVES_PER_BLOCK leaves
    resolve(M_r, p_r)      -> qd = (M_r + eps_r I)^-1 p_r

Inside a block the forward pass runs from the block's anchors (frame nodes or
the root) to its leaves and the backward pass back to the anchors, edge by
edge, then to the root through J_c. Each piece is straight-line SX code of
bounded size, so the generated C and its compile time grow linearly with the
number of leaves, and the MX glue adds a handful of calls and sums. A tree
that fits in one block is expanded into a single SX function instead, which
saves the calls (about 15% of the Panda example's 0.7 us).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping
from typing import Any

import casadi as ca

from ..tree.build import Tree
from .collision_c import link_frames
from .graph import (
    SX_OPTS,
    Graph,
    build_graph,
    has_learned,
    kinematics_function,
    pull_back,
    resolve_function,
    task_jacobians,
)

LEAVES_PER_BLOCK = 12


def anchor(tree: Tree, node: str) -> str:
    """The frame node (map from q) above ``node``, or 'root' when its chain has none."""
    while node != "root":
        n = tree.nodes[node]
        if n.edge.from_config:
            return node
        node = n.parent_name
    return "root"


def _chain(tree: Tree, node: str, stop: str) -> list[str]:
    """Nodes from ``node`` up to (excluding) ``stop``."""
    out = []
    while node != stop:
        out.append(node)
        node = tree.nodes[node].parent_name
    return out


def partition(tree: Tree, size: int = LEAVES_PER_BLOCK, skip=()) -> list[list[str]]:
    """Leaves in tree order (anchors' subtrees together), in groups of at most ``size``.

    Each learned leaf is a group of its own (an MX block: its code is loops over
    its weights, not unrolled).
    """
    order = {n: i for i, n in enumerate(tree.nodes)}
    leaves = sorted((k for k in tree.leaves if k not in skip),
                    key=lambda k: (order[anchor(tree, tree.leaves[k].node)],
                                   order[tree.leaves[k].node]))
    fixed = [k for k in leaves if not tree.leaves[k].learnable]
    groups = [fixed[i:i + size] for i in range(0, len(fixed), size)]
    return groups + [[k] for k in leaves if tree.leaves[k].learnable]


def _block(tree: Tree, index: int, leaves: list[str], anchors: list[str],
           leaf_functions: dict[str, ca.Function]) -> ca.Function:
    dof = tree.robot.dof
    sym: Any = ca.MX if any(tree.leaves[k].learnable for k in leaves) else ca.SX
    q = sym.sym("q", dof)
    P = sym.sym("params", tree.params.size)
    z: dict[str, Any] = {"root": q}
    J_anchor: dict[str, Any] = {"root": sym.eye(dof)}
    inputs = [q, P]
    for c in anchors:
        z[c] = sym.sym(f"z_{c}", tree.nodes[c].dim)
        J_anchor[c] = sym.sym(f"J_{c}", tree.nodes[c].dim, dof)
        inputs += [z[c], J_anchor[c]]
    needed: set[str] = set()
    for k in leaves:
        on = tree.leaves[k].node
        needed.update(_chain(tree, on, anchor(tree, on)))
    J_edge: dict[str, Any] = {}
    for node in tree.task_nodes():  # topological order
        if node.name in needed:
            z[node.name], J_edge[node.name] = node.edge.forward(z[node.parent_name], P)
    terms, phi = {}, sym(0)
    for k in leaves:
        leaf = tree.leaves[k]
        f = leaf_functions[k] if k in leaf_functions else leaf.evaluate
        pk, Mk, phik = f(z[leaf.node], P)
        terms[k] = (pk, Mk)
        phi += phik
    p, M = pull_back(tree, terms, J_edge, (*z, *needed), sym)  # the edges of the block only
    p_r, M_r = p["root"], M["root"]
    for c in anchors:
        p_r += J_anchor[c].T @ p[c]
        M_r += J_anchor[c].T @ M[c] @ J_anchor[c]
    opts = SX_OPTS if sym is ca.SX else {}
    return ca.Function(f"{tree.name}_block{index}", inputs, [p_r, ca.densify(M_r), phi], opts)


def deploy_functions(tree: Tree, size: int = LEAVES_PER_BLOCK,
                     leaf_functions: dict[str, ca.Function] | None = None,
                     collision_functions: dict[str, ca.Function] | None = None
                     ) -> dict[str, ca.Function]:
    """MX ``c_policy`` (q, params) -> qd and ``c_potential`` (q, params) -> Phi_r.

    ``leaf_functions`` replace the MX code of learned leaves (see learned_c.py);
    ``collision_functions`` the SX code of collision leaves: each is called on the
    frames of its links, which the kinematics function adds to its outputs
    (collision_c.py).
    """
    kernels = collision_functions or {}
    groups = partition(tree, size, skip=kernels)
    anchors = sorted({a for g in groups for k in g
                      if (a := anchor(tree, tree.leaves[k].node)) != "root"},
                     key=list(tree.nodes).index)
    extra = [lambda kin, P, k=k: link_frames(tree.leaves[k], kin) for k in kernels]
    kin = kinematics_function(tree, anchors, extra)
    dof = tree.robot.dof
    q = ca.MX.sym("q", dof)
    P = ca.MX.sym("params", tree.params.size)
    kz: list[ca.MX] = []
    if anchors or kernels:
        called = kin(q, P)
        kz = [called] if isinstance(called, ca.MX) else list(called)
    frames = {c: (kz[2 * i], kz[2 * i + 1]) for i, c in enumerate(anchors)}
    p_r, M_r, phi = ca.MX.zeros(dof), ca.MX.zeros(dof, dof), ca.MX(0)
    for i, k in enumerate(kernels):
        pk, Mk, phik = kernels[k](kz[2 * len(anchors) + i], P)
        p_r, M_r, phi = p_r + pk, M_r + Mk, phi + phik
    for b, group in enumerate(groups):
        used = [c for c in anchors if any(anchor(tree, tree.leaves[k].node) == c for k in group)]
        f = _block(tree, b, group, used, leaf_functions or {})
        args = [q, P] + [x for c in used for x in frames[c]]
        pb, Mb, phib = f(*args)
        p_r, M_r, phi = p_r + pb, M_r + Mb, phi + phib
    resolve = resolve_function(tree)
    out = {
        "c_policy": ca.Function(f"{tree.name}_casadi_policy", [q, P], [resolve(M_r, p_r)],
                                ["q", "params"], ["qd"]),
        "c_potential": ca.Function(f"{tree.name}_casadi_potential", [q, P], [phi],
                                   ["q", "params"], ["phi"]),
    }
    if len(groups) <= 1 and not has_learned(tree) and not kernels:  # one SX function: inline
        out = {role: f.expand() for role, f in out.items()}
    return out


class FunctionTable(Mapping):
    """CasADi Functions of a compiled tree by role (``policy``, ``terms``, ``potential``,
    ``task_<node>``, ``leaf_<leaf>``, ``distances_<collision leaf>``, ``c_policy``,
    ``c_potential``), each named ``<policy>_<role>``.

    A Function is built when it is first looked up (CasADi's common-subexpression pass
    over a large tree takes seconds, and a policy that runs as C needs few of them);
    the tree's graph is built once, for the first of them.
    """

    def __init__(self, tree: Tree):
        self._tree = tree
        self._graph: Graph | None = None
        self._jacobians: dict | None = None
        self._built: dict[str, ca.Function] = {}
        self._lock = threading.Lock()
        roles = ["policy", "terms", "potential", *(f"task_{n}" for n in tree.nodes),
                 *(f"leaf_{k}" for k in tree.leaves), *(f"distances_{k}" for k in tree.groups),
                 "c_policy", "c_potential"]
        self._roles = dict.fromkeys(roles)

    def __iter__(self) -> Iterator[str]:
        return iter(self._roles)

    def __len__(self) -> int:
        return len(self._roles)

    def __contains__(self, role: object) -> bool:
        return role in self._roles

    def __getitem__(self, role: str) -> ca.Function:
        if role not in self._roles:
            raise KeyError(role)
        with self._lock:
            if role not in self._built:
                self._build(role)
            return self._built[role]

    def _fn(self, what: str, outs: list, onames: list[str]) -> ca.Function:
        g = self._graph
        assert g is not None
        opts = SX_OPTS if isinstance(g.q, ca.SX) else {}
        return ca.Function(f"{self._tree.name}_{what}", [g.q, g.P], outs, ["q", "params"],
                           onames, opts)

    def _build(self, role: str) -> None:
        tree = self._tree
        if role in ("c_policy", "c_potential"):
            self._built.update(deploy_functions(tree))
            return
        if self._graph is None:
            self._graph = build_graph(tree)
            self._jacobians = task_jacobians(tree, self._graph.J_edge, type(self._graph.q))
        g, J = self._graph, self._jacobians
        assert J is not None
        kind, _, name = role.partition("_")
        if role == "policy":
            f = self._fn("policy", [g.qd], ["qd"])
        elif role == "terms":
            f = self._fn("terms", [g.M_root, g.p_root], ["M", "p"])
        elif role == "potential":
            f = self._fn("potential", [g.potential], ["phi"])
        elif kind == "task":
            f = self._fn(role, [g.z[name], J[name]], ["z", "J"])
        elif kind == "leaf":
            pk, Mk, _ = g.leaf_terms[name]
            Jk = J[tree.leaves[name].node]
            f = self._fn(role, [Jk.T @ pk, Jk.T @ Mk @ Jk], ["p", "M"])
        else:  # every pair's signed distance of a collision leaf, and its Jacobian
            leaf: Any = tree.leaves[name]  # a Collision leaf
            d = leaf.distances(g.z[leaf.node], g.P)
            f = self._fn(role, [d, ca.jacobian(d, g.q)], ["d", "J"])
        self._built[role] = f


def compile_functions(tree: Tree) -> FunctionTable:
    return FunctionTable(tree)
