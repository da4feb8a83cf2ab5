"""The ``collision`` leaf: robot bodies kept off scene objects, written as one line.

``expand_collisions`` resolves each collision leaf of a spec into what it stands
for: the spheres of its bodies (link, offset, radius) and the list of pairs,

    (sphere i, scene object)       signed distance to the object less the radius
    (sphere i of a, sphere j of b)  for each ``self_collision`` pair of bodies

each with an obstacle barrier (gain, cutoff and metric from the leaf, a cutoff
per object where ``cutoffs`` gives one). The tree holds the result as one node,
``<leaf>``: the stacked sphere centres (3 per sphere, from the kinematics), and
one leaf on it (:mod:`treespec.tree.leaves.collision`) that evaluates every pair, so
hundreds of pairs are two entries of the tree, not hundreds of nodes, and the
compiled C evaluates them in loops (:mod:`treespec.backend.collision_c`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import SpecError, did_you_mean
from ..spec.models import CollisionLeaf


@dataclass(frozen=True)
class Sphere:
    body: str
    index: int  # within the body
    link: str
    offset: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Pair:
    """One barrier: sphere ``a`` against a scene object (``obj``) or sphere ``b``."""

    a: int  # index into CollisionGroup.spheres
    obj: str | None
    b: int | None
    radius: float  # subtracted from the centre distance (the spheres' radii)
    cutoff: float

    def label(self, spheres: list[Sphere]) -> str:
        sa = spheres[self.a]
        other = self.obj if self.obj is not None else spheres[self.b].body  # type: ignore[index]
        return f"{sa.body} / {other}"

    def name(self, spheres: list[Sphere]) -> str:
        sa = spheres[self.a]
        if self.obj is not None:
            return f"{sa.body}_{sa.index}_{self.obj}"
        sb = spheres[self.b]  # type: ignore[index]
        return f"{sa.body}_{sa.index}_{sb.body}_{sb.index}"


@dataclass
class CollisionGroup:
    """What one collision leaf stands for."""

    leaf: str
    spec: CollisionLeaf
    bodies: dict[str, int] = field(default_factory=dict)  # body -> number of spheres
    obstacles: list[str] = field(default_factory=list)
    spheres: list[Sphere] = field(default_factory=list)
    pairs: list[Pair] = field(default_factory=list)

    @property
    def node(self) -> str:
        return self.leaf  # the node of the stacked sphere centres has the leaf's name

    @property
    def self_pairs(self) -> int:
        return sum(p.obj is None for p in self.pairs)

    def describe(self) -> str:
        text = (f"collision: {len(self.spheres)} spheres on {len(self.bodies)} bodies x "
                f"{len(self.obstacles)} objects = {len(self.pairs) - self.self_pairs} pairs")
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


def expand_collisions(spec, smap, frames: list[str]) -> dict[str, CollisionGroup]:
    """The spheres and pairs of every collision leaf of ``spec``, checked."""
    issues = [smap.issue(("bodies", b, "link"), f"unknown link '{body.link}'"
                         + did_you_mean(body.link, frames))
              for b, body in spec.bodies.items() if body.link not in frames]
    if issues:
        raise SpecError(issues)
    groups = {}
    for name, lspec in spec.leaves.items():
        if not isinstance(lspec, CollisionLeaf):
            continue
        path = ("leaves", name)
        if name in spec.nodes:
            raise SpecError(smap.issue(path, f"collision leaf '{name}' adds a node of its "
                                       "name, which the spec already uses; rename one of them",
                                       at_key=True))
        group = CollisionGroup(name, lspec)
        bodies = _names(lspec.bodies, spec.bodies, smap, (*path, "bodies"), "bodies")
        group.obstacles = [] if lspec.obstacles == [] else \
            _names(lspec.obstacles, spec.scene, smap, (*path, "obstacles"), "objects")
        stray = [o for o in lspec.cutoffs if o not in group.obstacles]
        if stray:
            raise SpecError(smap.issue((*path, "cutoffs", stray[0]), f"'{stray[0]}' is not "
                                       "one of the leaf's obstacles" + did_you_mean(
                                           stray[0], group.obstacles), at_key=True))
        first: dict[str, int] = {}
        for b in bodies:
            _add_body(group, first, b, spec.bodies[b])
        for obj in group.obstacles:
            cutoff = lspec.cutoffs.get(obj, lspec.cutoff)
            group.pairs += [Pair(k, obj, None, s.radius, cutoff)
                            for k, s in enumerate(group.spheres)]
        _self_pairs(spec, smap, name, lspec, group, first)
        groups[name] = group
    return groups


def _add_body(group: CollisionGroup, first: dict[str, int], name: str, body) -> None:
    """Append a body's spheres to the group; ``first[name]``: the index of its first."""
    first[name] = len(group.spheres)
    group.bodies[name] = len(body.spheres)
    group.spheres += [Sphere(name, i, body.link, tuple(s.offset), s.radius)
                      for i, s in enumerate(body.spheres)]


def _self_pairs(spec, smap, name, lspec, group: CollisionGroup, first: dict[str, int]) -> None:
    """Every sphere of body a against every sphere of body b, for each listed pair."""
    seen: set[frozenset] = set()
    for k, (a, b) in enumerate(lspec.self_collision):
        where = ("leaves", name, "self_collision", k)
        bad = [n for n in (a, b) if n not in spec.bodies]
        if bad or a == b:
            why = f"unknown body '{bad[0]}'" + did_you_mean(bad[0], spec.bodies) if bad else \
                f"a body cannot collide with itself ('{a}')"
            raise SpecError(smap.issue(where, why))
        for n in (a, b):  # a body kept off another one only: its spheres, no object pairs
            if n not in first:
                _add_body(group, first, n, spec.bodies[n])
        if frozenset((a, b)) in seen:
            raise SpecError(smap.issue(where, f"the pair [{a}, {b}] is listed twice"))
        seen.add(frozenset((a, b)))
        for i in range(group.bodies[a]):
            for j in range(group.bodies[b]):
                sa, sb = group.spheres[first[a] + i], group.spheres[first[b] + j]
                group.pairs.append(Pair(first[a] + i, None, first[b] + j,
                                        sa.radius + sb.radius, lspec.cutoff))
