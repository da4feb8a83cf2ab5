"""The ``collision`` leaf: robot bodies kept off scene objects, written as one line.

``expand_collisions`` turns each collision leaf of a spec into the plain tree it
stands for, before the semantic pass builds it:

    <leaf>_<body>_<i>            frame_point: sphere i of the body, on its link
    <leaf>_<body>_<i>_<obj>      object_distance: signed distance to the object less
                                 the sphere's radius, with an obstacle barrier on it
    <leaf>_<a>_<i>_<b>_<j>       point_distance: sphere i of body a to sphere j of body b
                                 (``self_collision`` pairs), with a barrier too

so every (sphere, object) pair has its own barrier (gain, cutoff, metric from
the leaf). The groups it returns let summaries and drawings show counts per
body and object instead of hundreds of nodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import SpecError, did_you_mean
from .spec.models import (
    CollisionLeaf,
    FramePointMap,
    NodeSpec,
    ObjectDistanceMap,
    ObstacleLeaf,
    PointDistanceMap,
)

SEP = "_"  # expanded names: <leaf>_<body>_<i>[_<object>] (names are C identifiers)


@dataclass
class CollisionGroup:
    """What one collision leaf expanded into."""

    leaf: str
    bodies: dict[str, int] = field(default_factory=dict)  # body -> number of spheres
    obstacles: list[str] = field(default_factory=list)
    nodes: list[str] = field(default_factory=list)
    leaves: list[str] = field(default_factory=list)
    self_pairs: int = 0  # sphere pairs between bodies (self_collision)
    between: dict[str, str] = field(default_factory=dict)  # leaf -> "<body> / <object>"

    @property
    def pairs(self) -> int:
        return len(self.leaves)

    def describe(self) -> str:
        spheres = sum(self.bodies.values())
        text = (f"collision: {spheres} spheres on {len(self.bodies)} bodies x "
                f"{len(self.obstacles)} objects = {self.pairs - self.self_pairs} pairs")
        return text + (f", {self.self_pairs} self-collision pairs" if self.self_pairs else "")


def _names(value, known: dict, smap, path, what: str) -> list[str]:
    if value == "all":
        if not known:
            raise SpecError(smap.issue(path, f"'all' {what}, but the spec declares none"))
        return list(known)
    issues = [smap.issue((*path, i), f"unknown {what[:-1]} '{n}'" + did_you_mean(n, known))
              for i, n in enumerate(value) if n not in known]
    if issues:
        raise SpecError(issues)
    return list(dict.fromkeys(value))


def expand_collisions(spec, smap, frames: list[str]):
    """(nodes, leaves, groups): the spec's nodes and leaves with every collision leaf
    replaced by the nodes and obstacle leaves it stands for."""
    issues = [smap.issue(("bodies", b, "link"), f"unknown link '{body.link}'"
                         + did_you_mean(body.link, frames))
              for b, body in spec.bodies.items() if body.link not in frames]
    if issues:
        raise SpecError(issues)
    nodes, leaves, groups = dict(spec.nodes), {}, {}
    for name, lspec in spec.leaves.items():
        if not isinstance(lspec, CollisionLeaf):
            leaves[name] = lspec
            continue
        path = ("leaves", name)
        group = CollisionGroup(name)
        bodies = _names(lspec.bodies, spec.bodies, smap, (*path, "bodies"), "bodies")
        group.obstacles = [] if lspec.obstacles == [] else \
            _names(lspec.obstacles, spec.scene, smap, (*path, "obstacles"), "objects")
        stray = [o for o in lspec.cutoffs if o not in group.obstacles]
        if stray:
            raise SpecError(smap.issue((*path, "cutoffs", stray[0]), f"'{stray[0]}' is not "
                                       "one of the leaf's obstacles" + did_you_mean(
                                           stray[0], group.obstacles), at_key=True))
        for b in bodies:
            body = spec.bodies[b]
            group.bodies[b] = len(body.spheres)
            for i, sphere in enumerate(body.spheres):
                point = f"{name}{SEP}{b}_{i}"
                nodes[point] = NodeSpec(parent="root", map=FramePointMap(
                    type="frame_point", frame=body.link, offset=list(sphere.offset)))
                group.nodes.append(point)
                smap.positions.setdefault(("nodes", point), smap.positions.get(path, (1, 1)))
                for obj in group.obstacles:
                    _add_barrier(f"{point}{SEP}{obj}", NodeSpec(parent=point, map=ObjectDistanceMap(
                        type="object_distance", object=obj, radius=sphere.radius)),
                        lspec.cutoffs.get(obj, lspec.cutoff), lspec, group, nodes, leaves,
                        smap, path, f"{b} / {obj}")
        _self_pairs(spec, smap, name, lspec, group, nodes, leaves)
        groups[name] = group
    _check_clashes(spec, smap, groups)
    return nodes, leaves, groups


def _self_pairs(spec, smap, name, lspec, group, nodes, leaves) -> None:
    """Every sphere of body a against every sphere of body b, for each listed pair."""
    for k, (a, b) in enumerate(lspec.self_collision):
        where = ("leaves", name, "self_collision", k)
        bad = [n for n in (a, b) if n not in spec.bodies]
        if bad or a == b:
            why = f"unknown body '{bad[0]}'" + did_you_mean(bad[0], spec.bodies) if bad else \
                f"a body cannot collide with itself ('{a}')"
            raise SpecError(smap.issue(where, why))
        for i, sa in enumerate(spec.bodies[a].spheres):
            for j, sb in enumerate(spec.bodies[b].spheres):
                _add_barrier(f"{name}{SEP}{a}_{i}{SEP}{b}_{j}", NodeSpec(
                    parent="root", map=PointDistanceMap(
                        type="point_distance", frame=spec.bodies[a].link, offset=list(sa.offset),
                        other_frame=spec.bodies[b].link, other_offset=list(sb.offset),
                        radius=sa.radius + sb.radius)),
                    lspec.cutoff, lspec, group, nodes, leaves, smap, where, f"{a} / {b}")
                group.self_pairs += 1


def _add_barrier(pair: str, node: NodeSpec, cutoff: float, lspec, group: CollisionGroup,
                 nodes: dict, leaves: dict, smap, where, between: str) -> None:
    """One distance node and its obstacle barrier, located at the collision leaf's ``where``."""
    if pair in group.nodes:
        raise SpecError(smap.issue(where, f"the pair '{pair}' is listed twice"))
    nodes[pair] = node
    leaves[pair] = ObstacleLeaf(type="obstacle", node=pair, gain=lspec.gain, cutoff=cutoff,
                                metric=lspec.metric)
    group.nodes.append(pair)
    group.leaves.append(pair)
    group.between[pair] = between
    for kind in ("nodes", "leaves"):
        smap.positions.setdefault((kind, pair), smap.positions.get(where, (1, 1)))


def _check_clashes(spec, smap, groups: dict[str, CollisionGroup]) -> None:
    """A name the expansion adds must not be one the spec already uses."""
    taken = {**{n: ("nodes", n) for n in spec.nodes}, **{n: ("leaves", n) for n in spec.leaves}}
    issues = []
    added: dict[str, str] = {}
    for g in groups.values():
        for n in [*g.nodes, *g.leaves]:
            where = taken.get(n) or (added.get(n) if n in added and added[n] != g.leaf else None)
            if where:
                issues.append(smap.issue(("leaves", g.leaf), f"collision leaf '{g.leaf}' adds "
                                         f"a node or leaf named '{n}', which the spec already "
                                         "uses; rename one of them"))
            added.setdefault(n, g.leaf)
    if issues:
        raise SpecError(issues[:5])
