"""``treespec demo``: compile a spec, save it and summarise a short rollout."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..policy.compiled import load
from ..tree.leaves.posture import Posture
from .rollout import rollout
from .summary import rollout_summary


def start_configuration(tree) -> np.ndarray:
    """The first posture leaf's rest configuration, else mid-range (0 where unbounded)."""
    for leaf in tree.leaves.values():
        if isinstance(leaf, Posture) and leaf.node == "root":
            return leaf.rest.numeric(tree.params.defaults).copy()
    lo, hi = tree.robot.lower, tree.robot.upper
    return np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)


def run_demo(spec: Path, out: Path, duration: float, dt: float, force: bool = False,
             no_learned: bool = False):
    """Yield the demo's report lines: the tree, the compile, what was written, the
    rollout's summary (:mod:`treespec.apps.summary`, a mesh check of every link
    included) and what to do next."""
    t0 = time.perf_counter()
    tree = load(spec)
    if no_learned:  # the hand-designed part only
        from ..tree.build import hand_designed

        tree = hand_designed(tree)
    policy = tree.compile()
    elapsed = time.perf_counter() - t0
    yield tree.summary()
    yield f"compiled in {elapsed:.2f} s (backend: {policy.backend})"
    policy.save(out, force=force)
    yield f"wrote {out}/: " + ", ".join(sorted(p.name for p in out.iterdir()
                                               if not p.name.startswith(".")))
    q0 = start_configuration(tree)
    traj = rollout(policy, q0, duration, dt, method="rk4")
    yield f"rollout: {len(traj) - 1} RK4 steps of {dt} s from q0 = {np.round(q0, 3).tolist()}"
    yield from rollout_summary(tree, policy, traj)
    yield (f"next: treespec rollout {spec} --q0 <q1,...> -o <folder> (your own starts and "
           f"plots); treespec compile {spec} --target c -o <folder> (the C to deploy); "
           f"treespec.load_policy('{out}') loads what was saved")
