"""Before training: demonstration states inside or near a hand-designed barrier.

A barrier (an obstacle leaf, a collision leaf's pairs, joint limits) pushes
harder than any learned leaf can offer once a state is within its cutoff, and
without bound as the distance goes to 0; demonstrations that pass there make
end-to-end training fight the barrier (losses of 1e7 were seen). This module
finds those states, so ``treespec train`` can say which, before it starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..backend.graph import forward


@dataclass
class BarrierHit:
    """One barrier's demonstration states within its cutoff."""

    barrier: str  # leaf name, "<collision leaf>: <body> / <object>", or "limits: <joint>"
    near: int  # states within the cutoff
    inside: int  # states at distance <= 0
    worst: float  # smallest distance (m or rad)
    where: str  # demonstration and sample of the smallest distance
    cutoff: float

    def describe(self) -> str:
        text = (f"{self.barrier}: {self.near} states within its cutoff {self.cutoff:g}, "
                f"{self.inside} inside; nearest {self.worst:.4g} at {self.where}")
        if self.worst > 0:  # the largest cutoff that leaves every state outside, with room
            text += f" (a cutoff of {0.8 * self.worst:.3g} would clear them all)"
        return text


def _at_states(tree, Q: np.ndarray, outputs) -> np.ndarray:
    """``outputs(z, P)`` (node coordinates -> a column of distances) at every state of Q
    (N, dof), the parameters at their defaults: (rows, N)."""
    q = ca.SX.sym("q", tree.robot.dof)
    P = ca.SX.sym("P", tree.params.size)
    z, _ = forward(tree, q, P)
    f = ca.Function("distances", [q, P], [outputs(z, P)])
    return np.asarray(f.map(len(Q))(Q.T, np.tile(tree.params.defaults[:, None], len(Q))))


def _obstacle_distances(tree):
    """(labels, cutoffs, outputs): the distance of every obstacle leaf's node and of every
    collision pair, as ``_at_states`` takes them; outputs None when there are none."""
    labels, cutoffs, parts = [], [], []
    for name, leaf in tree.leaves.items():
        if leaf.type == "obstacle":
            labels.append(name)
            cutoffs.append(leaf.spec.cutoff)
            parts.append(lambda z, P, leaf=leaf: z[leaf.node][0])
        elif name in tree.groups:
            g = tree.groups[name]
            labels += [f"{name}: {p.label(g.spheres)}" for p in g.pairs]
            cutoffs += [p.cutoff for p in g.pairs]
            parts.append(lambda z, P, leaf=leaf: leaf.distances(z[leaf.node], P))
    if not parts:
        return [], [], None
    return labels, cutoffs, lambda z, P: ca.vertcat(*[part(z, P) for part in parts])


def barrier_hits(tree, demos) -> list[BarrierHit]:
    """Every barrier that some demonstration state comes within the cutoff of."""
    if not demos:
        return []
    Q = np.concatenate([d.q for d in demos])
    where = [f"{d.name}[{k}]" for d in demos for k in range(len(d.q))]
    rows: dict[str, list] = {}
    labels, cutoffs, outputs = _obstacle_distances(tree)
    if outputs is not None:
        D = _at_states(tree, Q, outputs)
        for i, label in enumerate(labels):
            rows.setdefault(label, []).append((D[i], cutoffs[i]))
    for name, leaf in tree.leaves.items():
        if leaf.type == "joint_limits":
            for i in leaf.bounded:
                dist = np.minimum(Q[:, i] - leaf.lo[i], leaf.hi[i] - Q[:, i])
                rows[f"{name}: {tree.robot.joint_names[i]}"] = [(dist, leaf.spec.cutoff)]
    hits = []
    for label, parts in rows.items():
        dist = np.min([p for p, _ in parts], axis=0)
        cutoff = parts[0][1]
        near = dist < cutoff
        if near.any():
            k = int(np.argmin(dist))
            hits.append(BarrierHit(label, int(near.sum()), int((dist <= 0).sum()),
                                   float(dist[k]), where[k], cutoff))
    return sorted(hits, key=lambda h: h.worst)


@dataclass
class Clearance:
    """The demonstrations' smallest distance to one object of a collision leaf."""

    leaf: str
    obj: str
    clearance: float  # m, over every pair with the object and every demonstration state
    where: str  # demonstration and sample
    body: str  # the body of the nearest pair
    cutoff: float  # the spec's
    suggested: float | None  # a cutoff that leaves every state outside; None: none can

    def describe(self) -> str:
        text = (f"{self.leaf} / {self.obj}: clearance {self.clearance:.4g} m ({self.body} at "
                f"{self.where}), cutoff {self.cutoff:g}")
        if self.suggested is None:
            return text + ": a demonstration state lies inside (the spheres reach past the " \
                "body there); no cutoff clears it"
        return text + (f" -> {self.suggested:.3g}" if self.suggested < self.cutoff else ": clear")


def clearances(tree, demos, margin: float = 0.8) -> list[Clearance]:
    """Per collision leaf and scene object, the demonstrations' clearance, and the cutoff
    that keeps the barrier off every demonstration state: ``margin`` x the clearance
    where that is below the spec's cutoff (the barrier and its metric then vanish on
    the demonstrations, so end-to-end training does not fight it)."""
    if not demos or not tree.groups:
        return []
    Q = np.concatenate([d.q for d in demos])
    where = [f"{d.name}[{k}]" for d in demos for k in range(len(d.q))]
    out = []
    for name, g in tree.groups.items():
        leaf = tree.leaves[name]
        D = _at_states(tree, Q, lambda z, P, leaf=leaf: leaf.distances(z[leaf.node], P))
        for obj in g.obstacles:
            rows = [k for k, p in enumerate(g.pairs) if p.obj == obj]
            sub = D[rows]
            i, k = np.unravel_index(int(np.argmin(sub)), sub.shape)
            worst = float(sub[i, k])
            cutoff = g.pairs[rows[0]].cutoff
            suggested = None if worst <= 0 else cutoff if worst >= cutoff else \
                float(f"{margin * worst:.3g}")
            out.append(Clearance(name, obj, worst, where[k], g.spheres[g.pairs[rows[i]].a].body,
                                 cutoff, suggested))
    return out
