"""``treespec demo``: compile a spec, save it and summarise a short rollout."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..policy.compiled import load
from ..tree.leaves.attractor import Attractor
from ..tree.leaves.posture import Posture
from .rollout import rollout


def start_configuration(tree) -> np.ndarray:
    """The first posture leaf's rest configuration, else mid-range (0 where unbounded)."""
    for leaf in tree.leaves.values():
        if isinstance(leaf, Posture) and leaf.node == "root":
            return leaf.rest.numeric(tree.params.defaults).copy()
    lo, hi = tree.robot.lower, tree.robot.upper
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)


def run_demo(spec: Path, out: Path, duration: float, dt: float, force: bool = False):
    """Yield the demo's report lines."""
    t0 = time.perf_counter()
    tree = load(spec)
    policy = tree.compile()
    elapsed = time.perf_counter() - t0
    yield tree.summary()
    yield f"compiled in {elapsed:.2f} s (backend: {policy.backend})"
    policy.save(out, force=force)
    yield f"wrote {out}/: " + ", ".join(sorted(p.name for p in out.iterdir()))
    q0 = start_configuration(tree)
    traj = rollout(policy, q0, duration, dt, method="rk4")
    phi = np.array([policy.potential(q) for q in traj])
    yield f"rollout: {len(traj) - 1} RK4 steps of {dt} s from q0 = {np.round(q0, 3).tolist()}"
    for name, leaf in tree.leaves.items():
        if not isinstance(leaf, Attractor):
            continue
        goal = leaf.goal.numeric(tree.params.defaults)
        before = np.linalg.norm(policy.task(leaf.node, traj[0])[0] - goal)
        after = np.linalg.norm(policy.task(leaf.node, traj[-1])[0] - goal)
        yield f"  {name}: distance to goal {before:.4f} -> {after:.4f}"
    for name, leaf in tree.leaves.items():
        if leaf.type == "obstacle":
            d = min(policy.task(leaf.node, q)[0][0] for q in traj)
            yield f"  {name}: smallest distance {d:.4f} (cutoff {leaf.spec.cutoff})"
    yield (f"  potential {phi[0]:.4f} -> {phi[-1]:.4f}, "
           f"largest step increase {np.diff(phi).max():.2e}")
