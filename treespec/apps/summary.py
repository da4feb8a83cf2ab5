"""What a rollout did, in a few lines: each goal's distance, each barrier's and collision
leaf's smallest distance, a check of every link's collision mesh against every scene
object (a verdict per object), the joint limits and the potential.

``treespec rollout`` and ``treespec demo`` print these lines. The mesh check uses
Pinocchio's geometry of the URDF's ``<collision>`` elements (:mod:`treespec.apps.scene`),
not the spheres the policy's collision leaves use: it is the independent check of what
the spheres promise.
"""

from __future__ import annotations

import numpy as np

from ..tree.leaves.attractor import Attractor

CHECKED = 1200  # states (over all starts, evenly spaced) for the mesh and sphere checks
MAX_STARTS = 32  # starts summarised (evenly chosen among more)


def _states(traj: np.ndarray) -> np.ndarray:
    """(T, N, dof) -> the checked states (t, N, dof): CHECKED over the N starts, at least
    20 per start, the last state included."""
    T, N = traj.shape[:2]
    per = max(20, CHECKED // N)
    idx = np.unique(np.r_[np.linspace(0, T - 1, min(T, per)).astype(int), T - 1])
    return traj[idx]


def _spread(values: np.ndarray) -> str:
    """One number for one start; the median and the worst for several."""
    if values.size == 1:
        return f"{float(values[0]):.4f}"
    return f"median {float(np.median(values)):.4f}, worst {float(values.max()):.4f}"


def rollout_summary(tree, policy, traj: np.ndarray, params: dict | None = None) -> list[str]:
    """The summary lines of ``traj`` (T, dof) or (T, N starts, dof) rolled out by
    ``policy`` (of ``tree``) with ``params`` (name -> values; the defaults otherwise)."""
    params = params or {}
    traj = traj[:, None, :] if traj.ndim == 2 else traj
    lines = []
    if traj.shape[1] > MAX_STARTS:
        keep = np.linspace(0, traj.shape[1] - 1, MAX_STARTS).astype(int)
        lines.append(f"  (of {traj.shape[1]} starts, {MAX_STARTS} evenly chosen are "
                     "summarised)")
        traj = traj[:, keep]
    T, N, _ = traj.shape
    pvec = tree.params.pack(params) if params else tree.params.defaults
    for name, leaf in tree.leaves.items():
        if isinstance(leaf, Attractor):
            goal = leaf.goal.numeric(pvec)
            before = np.array([np.linalg.norm(policy.task(leaf.node, traj[0, i], **params)[0]
                                              - goal) for i in range(N)])
            after = np.array([np.linalg.norm(policy.task(leaf.node, traj[-1, i], **params)[0]
                                             - goal) for i in range(N)])
            lines.append(f"  {name}: distance to goal {_spread(before)} -> {_spread(after)}")
    checked = _states(traj)
    for name, leaf in tree.leaves.items():
        if leaf.type == "obstacle":
            d = min(float(policy.task(leaf.node, q, **params)[0][0])
                    for q in checked.reshape(-1, checked.shape[-1]))
            lines.append(f"  {name}: smallest distance {d:.4f} m (cutoff {leaf.spec.cutoff})")
    for name in tree.groups:
        pairs = policy.pair_names(name)
        best = (np.inf, "")
        for q in checked.reshape(-1, checked.shape[-1]):
            d = policy.distances(name, q, **params)[0]
            if d.size and d.min() < best[0]:
                best = (float(d.min()), pairs[int(np.argmin(d))])
        if np.isfinite(best[0]):
            lines.append(f"  {name}: smallest sphere clearance {best[0]:.4f} m ({best[1]})")
    lines += _mesh_check(tree, checked, pvec)
    lines.append(_limits(tree, traj))
    phi = np.array([[policy.potential(q, **params) for q in traj[:, i]] for i in range(N)])
    lines.append(f"  potential {_spread(phi[:, 0])} -> {_spread(phi[:, -1])}, largest step "
                 f"increase {float(np.diff(phi, axis=1).max(initial=0.0)):.2e}")
    rose = [i for i in range(N) if potential_rose(phi[i])]
    if rose:
        i = rose[0]
        k = int(np.argmax(np.diff(phi[i])))
        lines.append(f"  FAILED: the root potential rose along {len(rose)} of {N} rollouts "
                     f"(start {i}: by {phi[i, k + 1] - phi[i, k]:.3g} at step {k + 1}, "
                     f"{phi[i, k]:.4g} -> {phi[i, k + 1]:.4g}); the policy never raises it, "
                     "so the integration did: try a smaller --dt or rk4")
    return lines


RISE_TOLERANCE = 1e-6  # relative to 1 + |Phi(start)|: rounding, not a rise


def potential_rose(phi) -> bool:
    """Whether a rollout's root potential (one value per step) rose from one step to the
    next by more than rounding: the policy never raises it (the paper's stability), so a
    rise is the integration failing (a step too large where the metric is stiff)."""
    phi = np.asarray(phi, float)
    if not np.isfinite(phi).all():
        return True
    if len(phi) < 2:
        return False
    return bool((np.diff(phi) > RISE_TOLERANCE * (1.0 + np.abs(phi[:-1]))).any())


def _mesh_check(tree, checked: np.ndarray, pvec: np.ndarray) -> list[str]:
    """One verdict per scene object from the URDF's collision meshes of every link."""
    if not tree.scene or tree.robot.model is None:
        return []
    from .scene import CollisionChecker

    checker = CollisionChecker.from_tree(tree, pvec)
    n = checked.shape[1]
    worst: dict[str, tuple[float, str]] = {}
    hit: dict[str, set[int]] = {}
    for step in checked:
        for i, q in enumerate(step):
            for obj, (d, link) in checker.clearances(q).items():
                if obj not in worst or d < worst[obj][0]:
                    worst[obj] = (d, link)
                if d <= 0.0:
                    hit.setdefault(obj, set()).add(i)
    lines = []
    for obj, (d, link) in worst.items():
        starts = "" if n == 1 else f" in {len(hit.get(obj, ()))} of {n} starts"
        verdict = f"COLLIDES{starts}" if obj in hit else "clear"
        lines.append(f"  {obj}: {verdict}; smallest clearance {d:.4f} m ({link}), on the "
                     "URDF's collision meshes of every link")
    return lines


def _limits(tree, traj: np.ndarray) -> str:
    lo, hi = tree.robot.lower, tree.robot.upper
    below, above = lo - traj, traj - hi  # > 0 outside
    over = np.maximum(below, above)
    j = int(np.unravel_index(np.argmax(over), over.shape)[2])
    worst = float(over.max())
    name = tree.robot.joint_names[j]
    if worst > 1e-9:
        starts = int((over > 1e-9).any(axis=(0, 2)).sum())
        return (f"  joint limits: exceeded by {worst:.4f} ({name}) in {starts} of "
                f"{traj.shape[1]} starts")
    if not np.isfinite(worst):
        return "  joint limits: none"
    return f"  joint limits: kept (closest {-worst:.4f} from a limit, {name})"
