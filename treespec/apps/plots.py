"""Figures: the transform tree drawn as the paper's Fig. 3 does.

The root (configuration space) is at the bottom, task nodes above it with
their dimension and map type, and leaves at the top: hand-designed leaves in
grey, learnable ones in blue, their latent nodes in green. Needs the ``plot``
extra (matplotlib).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import pyplot, save_figure

COLORS = {"root": "#f4d58d", "node": "#ffffff", "fixed": "#d0d0d0", "learned": "#8ab6e8",
          "latent": "#9bd49b"}


def tree_layout(tree) -> dict[str, tuple[float, float, str, str]]:
    """Boxes: key -> (x, y, label, color). Leaves are the slots; parents centre on children."""
    boxes: dict[str, tuple[float, float, str, str]] = {}
    slot = [0.0]

    def place(name: str, depth: int) -> float:
        node = tree.nodes[name]
        xs = [place(c, depth + 1) for c in node.children]
        for leaf_name in node.leaves:
            leaf = tree.leaves[leaf_name]
            kind = "learned" if leaf.learnable else "fixed"
            label = f"{leaf_name}\n{leaf.type}"
            if leaf_name in tree.groups:  # a collision leaf: its counts, not its pairs
                g = tree.groups[leaf_name]
                label += f"\n{len(g.spheres)} spheres x {len(g.obstacles)} objects"
            boxes[f"leaf:{leaf_name}"] = (slot[0], depth + 1, label, kind)
            if leaf.learnable:  # the latent child d_k reached by phi (paper Fig. 3)
                boxes[f"latent:{leaf_name}"] = (slot[0], depth + 2,
                                                f"latent\nR^{leaf.dim}, phi", "latent")
            xs.append(slot[0])
            slot[0] += 1
        if not xs:
            xs, slot[0] = [slot[0]], slot[0] + 1
        x = sum(xs) / len(xs)
        label = f"root\nq in R^{node.dim}" if name == "root" else \
            f"{name}\nR^{node.dim}, {node.map.type}"
        boxes[f"node:{name}"] = (x, depth, label, "root" if name == "root" else "node")
        return x

    place("root", 0)
    return boxes


def draw_tree(tree, path: str | Path) -> Path:
    plt = pyplot()
    boxes = tree_layout(tree)
    width = max(x for x, *_ in boxes.values()) + 1
    height = max(y for _, y, *_ in boxes.values()) + 1
    fig, ax = plt.subplots(figsize=(max(4, 1.9 * width), max(3, 1.3 * height)))
    for key, (x, y, _, _) in boxes.items():
        kind, name = key.split(":", 1)
        if kind == "latent":
            parent_key: str | None = f"leaf:{name}"
        elif kind == "leaf":
            parent_key = f"node:{tree.leaves[name].node}"
        else:
            parent_key = f"node:{tree.nodes[name].parent}" if tree.nodes[name].parent else None
        if parent_key is not None:
            px, py, *_ = boxes[parent_key]
            ax.plot([px, x], [py, y], color="#555555", lw=1, zorder=1)
    for x, y, label, kind in boxes.values():
        ax.text(x, y, label, ha="center", va="center", fontsize=8, zorder=2,
                bbox={"boxstyle": "round,pad=0.4", "fc": COLORS[kind], "ec": "#333333"})
    ax.set_xlim(-0.7, width - 0.3)
    ax.set_ylim(-0.6, height - 0.4)
    from matplotlib.patches import Patch

    legend = [Patch(fc=COLORS[k], ec="#333333", label=t) for k, t in
              (("fixed", "hand-designed leaf"), ("learned", "learnable leaf"),
               ("latent", "latent node"))]
    ax.legend(handles=legend, loc="lower left", fontsize=7, frameon=False)
    ax.axis("off")
    ax.set_title(f"{tree.name}: transform tree", fontsize=10)
    return save_figure(fig, path, 130)


def plot_paths(positions: np.ndarray, path: str | Path, demos: list[np.ndarray] | None = None,
               scene=None, title: str = "", pvec: np.ndarray | None = None) -> Path:
    """End-effector paths in 3-D: rollouts (T, N, 3) solid with their starts marked,
    demonstrations (each (T, 3)) dashed, and the scene: the tree's objects (name ->
    SceneObject) drawn at their pose for the parameter vector ``pvec``."""
    plt = pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    draw_paths(ax, positions, demos, scene, pvec)
    ax.set_title(title or "end-effector paths (dashed: demonstrations, dots: starts)",
                 fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def draw_paths(ax, positions: np.ndarray, demos=None, scene=None, pvec=None,
               colors=None) -> None:
    """Onto a 3-D axis: the rollouts (T, N, 3), each in ``colors[i]`` when given, their
    starts as dots, the demonstrations dashed and the scene's objects."""
    for d in demos or []:
        ax.plot(d[:, 0], d[:, 1], d[:, 2], "--", color="#999999", lw=1)
    for i in range(positions.shape[1]):
        p = positions[:, i]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.5, **({"color": colors[i]} if colors else {}))
        ax.scatter(*p[0], marker="o", s=25, color="black")
    if scene:
        from .view import draw_object

        for obj in scene.values():
            draw_object(ax, obj, pvec if pvec is not None else np.zeros(0))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def plot_joints(t: np.ndarray, Q: np.ndarray, names: list[str], path: str | Path,
                lower=None, upper=None) -> Path:
    """Joint trajectories (T, N, dof), one panel per joint, limits dotted."""
    plt = pyplot()
    dof = Q.shape[-1]
    cols = min(dof, 4)
    rows = (dof + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 2.2 * rows), squeeze=False)
    for j in range(rows * cols):
        ax = axes[j // cols][j % cols]
        if j >= dof:
            ax.axis("off")
            continue
        ax.plot(t, Q[:, :, j], lw=1)
        for lim in (lower, upper):
            if lim is not None and np.isfinite(lim[j]):
                ax.axhline(lim[j], ls=":", color="gray")
        ax.set_title(names[j], fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_explain(t: np.ndarray, share: np.ndarray, leaves: list[str], dist: np.ndarray,
                 goals: list[str], path: str | Path) -> Path:
    """Each leaf's share of the root metric (top) and each goal's distance (bottom)."""
    plt = pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for j, name in enumerate(leaves):
        a.plot(t, share[:, j], label=name, lw=1.2)
    a.set_ylabel("share of tr(M_r)")
    a.set_yscale("symlog", linthresh=1e-3)
    a.legend(fontsize=7, ncol=3)
    for j, name in enumerate(goals):
        b.plot(t, dist[:, j], label=name, lw=1.2)
    b.set_ylabel("distance to goal")
    b.set_xlabel("t (s)")
    b.set_yscale("log")
    if goals:
        b.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return save_figure(fig, path)
