"""The tree IR: nodes, edges and leaves, checked against the robot.

``build_tree`` is the semantic pass: names, the tree structure (one parent
each, no cycles, every node reaches the root), dimensions, parameter
references. Past it, the compiler trusts the IR.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TypeVar

from ..errors import SpecError, TreespecError, did_you_mean
from ..spec import LoadedSpec, load_spec, without_learned
from .collision import CollisionGroup, expand_collisions
from .geometry.objects import SceneObject, build_scene
from .leaves import LEAVES, Leaf, LeafContext
from .leaves.collision import Collision
from .maps import MAPS, EdgeMap, MapContext
from .maps.expression import RESERVED
from .maps.sphere_points import SpherePoints
from .params import Params
from .robot import Robot, build_robot


@dataclass
class Node:
    """A task space. The root (``name == 'root'``) is the configuration q."""

    name: str
    dim: int
    parent: str | None = None
    map: EdgeMap | None = None
    children: list[str] = field(default_factory=list)
    leaves: list[str] = field(default_factory=list)

    @property
    def edge(self) -> EdgeMap:
        """The map from the parent (task nodes only)."""
        if self.map is None:
            raise TypeError("the root has no edge map")
        return self.map

    @property
    def parent_name(self) -> str:
        if self.parent is None:
            raise TypeError("the root has no parent")
        return self.parent


@dataclass
class Tree:
    """A checked transform tree; ``nodes`` is in topological order, root first."""

    name: str
    robot: Robot
    params: Params
    regularization: float
    nodes: dict[str, Node]
    leaves: dict[str, Leaf]
    source: LoadedSpec
    scene: dict[str, SceneObject] = field(default_factory=dict)
    groups: dict[str, CollisionGroup] = field(default_factory=dict)  # collision leaves
    # which weights the learned leaves hold: None, the initial (untrained) ones, else the
    # file's record {"sha256", "run", "epoch", "complete"} (tree.weights.apply_weights)
    weights_from: dict | None = None

    def task_nodes(self) -> list[Node]:
        """Every node but the root, parents before children."""
        return [n for n in self.nodes.values() if n.parent is not None]

    def copy(self) -> Tree:
        """A copy whose leaves and node lists can change without touching this tree."""
        nodes = {n: replace(node, children=list(node.children), leaves=list(node.leaves))
                 for n, node in self.nodes.items()}  # scene and groups are read-only
        return replace(self, nodes=nodes, leaves={k: copy.copy(v) for k, v in self.leaves.items()})

    def input_files(self) -> list[Path]:
        """The files this tree was read from: the spec, its includes and the URDF (an
        output must never replace one of them)."""
        smap = self.source.source
        names = [smap.file, *smap.files.values()]
        files = [Path(n) for n in names if n and not n.startswith("<")]
        if self.robot.urdf_path is not None:
            files.append(Path(self.robot.urdf_path))
        return list(dict.fromkeys(files))

    def summary(self) -> str:
        lines = [f"policy '{self.name}': robot {self.robot.summary()}",
                 f"  q: {', '.join(self.robot.joint_names)}",
                 "  parameters: " + (", ".join(f"{p.name}[{p.size}]" for p in
                                               self.params.items.values()) or "none"),
                 f"  root regularization: {self.regularization}",
                 f"  nodes ({len(self.nodes) - 1}):"]
        for node in self.task_nodes():
            if node.name not in self.groups:
                lines.append(f"    {node.name} [{node.dim}] <- {node.parent}: "
                             f"{node.edge.describe()}")
        lines.append(f"  leaves ({len(self.leaves)}):")
        for name, leaf in self.leaves.items():
            if name not in self.groups:
                lines.append(f"    {name}: {leaf.describe()} on {leaf.node}")
        for name, g in self.groups.items():
            lines.append(f"    {name}: {g.describe()} (node '{g.node}', the sphere centres "
                         f"[{3 * len(g.spheres)}])")
            lines.append("      bodies: " + ", ".join(f"{b} {n}" for b, n in g.bodies.items()))
            lines.append("      objects: " + (", ".join(g.obstacles) or "none"))
        return "\n".join(lines)


def _check_names(spec, smap) -> None:
    """Names that would collide: a node called 'root', parameters that shadow an
    expression's names or differ only in case (one C macro each in the export)."""
    issues = []
    if "root" in spec.nodes:
        issues.append(smap.issue(("nodes", "root"), "'root' is the configuration q and has no "
                                 "parent; give this node another name", at_key=True))
    seen: dict[str, str] = {}
    for name in spec.parameters:
        if name in RESERVED:
            issues.append(smap.issue(("parameters", name), f"'{name}' is a reserved name in "
                                     "expressions (x, pi and the functions); rename the "
                                     "parameter", at_key=True))
        if name.lower() in seen:
            issues.append(smap.issue(("parameters", name), f"'{name}' and "
                                     f"'{seen[name.lower()]}' differ only in case; the C export "
                                     "names parameters case-insensitively", at_key=True))
        seen.setdefault(name.lower(), name)
    if issues:
        raise SpecError(issues)


def _order(spec_nodes: dict, smap) -> list[str]:
    """Node names in topological order; raise on unknown parents and cycles."""
    known = ["root", *spec_nodes]
    issues = []
    for name, node in spec_nodes.items():
        if node.parent not in known or node.parent == name:
            why = "a node cannot be its own parent" if node.parent == name else \
                f"unknown node '{node.parent}'" + did_you_mean(node.parent, known)
            issues.append(smap.issue(("nodes", name, "parent"), why))
    if issues:
        raise SpecError(issues)
    depth: dict[str, int] = {"root": 0}
    for name in spec_nodes:
        chain = [name]
        while chain[-1] not in depth:
            parent = spec_nodes[chain[-1]].parent
            if parent in chain:
                cycle = " -> ".join([*chain[chain.index(parent):], parent])
                raise SpecError(smap.issue(("nodes", name, "parent"), f"the parents form a "
                                           f"cycle ({cycle}); every node must reach 'root'"))
            chain.append(parent)
        for i, n in enumerate(reversed(chain[:-1])):
            depth[n] = depth[chain[-1]] + i + 1
    return sorted(spec_nodes, key=lambda n: depth[n])


AnyTree = TypeVar("AnyTree", bound=Tree)


def hand_designed(tree: AnyTree) -> AnyTree:
    """The same tree without its learned leaves (and their training settings): the
    untrained, hand-designed default that learning is compared with."""
    bare = build_tree(without_learned(tree.source))
    return type(tree)(**{f.name: getattr(bare, f.name) for f in fields(Tree)})


def build_tree(loaded: LoadedSpec, urdf: Path | None = None) -> Tree:
    """Semantic pass: LoadedSpec -> Tree, with located errors.

    ``urdf`` replaces the file the spec's robot names (a saved policy's copy).
    """
    spec, smap = loaded.spec, loaded.source
    _check_names(spec, smap)
    robot = build_robot(spec.robot, loaded.base_dir, smap, urdf)
    params = Params(spec.parameters)
    scene = build_scene(spec.scene, params, smap)
    groups = expand_collisions(spec, smap, robot.frame_names)
    nodes = {"root": Node("root", robot.dof)}
    for name, group in groups.items():  # the stacked sphere centres of each collision leaf
        ctx = MapContext(robot, params, smap, ("leaves", name), "root", robot.dof, scene)
        nodes[group.node] = Node(group.node, 3 * len(group.spheres), "root",
                                 SpherePoints(group, ctx))
        nodes["root"].children.append(group.node)
    for name in _order(spec.nodes, smap):
        nspec = spec.nodes[name]
        parent = nodes[nspec.parent]
        ctx = MapContext(robot, params, smap, ("nodes", name, "map"), parent.name, parent.dim,
                         scene)
        edge = MAPS[nspec.map.type](nspec.map, ctx)
        nodes[name] = Node(name, edge.out_dim, parent.name, edge)
        parent.children.append(name)
    leaves: dict[str, Leaf] = {}
    issues = []
    for name, lspec in spec.leaves.items():
        on = groups[name].node if name in groups else lspec.node
        if on not in nodes:
            issues.append(smap.issue(("leaves", name, "node"), f"unknown node '{on}'"
                                     + did_you_mean(on, nodes)))
            continue
        lctx = LeafContext(robot, params, smap, ("leaves", name), on, nodes[on].dim)
        try:
            leaves[name] = Collision(lspec, lctx, groups[name], scene) if name in groups \
                else LEAVES[lspec.type](lspec, lctx)
        except SpecError as exc:
            issues.extend(exc.issues)
            continue
        nodes[on].leaves.append(name)
    if issues:
        raise SpecError(issues)
    return Tree(spec.name, robot, params, spec.root.regularization, nodes, leaves, loaded, scene,
                groups)


def load_tree(path: str | Path) -> Tree:
    """Load, validate and check a spec file into its tree (the data; compiling is
    :func:`treespec.compile_policy`, and :func:`treespec.load` gives a tree that has a
    ``compile`` method)."""
    return build_tree(load_spec(path))


__all__ = ["Node", "Tree", "build_tree", "load_tree", "TreespecError"]
