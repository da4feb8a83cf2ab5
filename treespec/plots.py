"""Figures: the transform tree drawn as the paper's Fig. 3 does.

The root (configuration space) is at the bottom, task nodes above it with
their dimension and map type, and leaves at the top: hand-designed leaves in
grey, learnable ones in blue, their latent nodes in green. Needs the ``plot``
extra (matplotlib).
"""

from __future__ import annotations

from pathlib import Path

from .errors import TreespecError

COLORS = {"root": "#f4d58d", "node": "#ffffff", "fixed": "#d0d0d0", "learned": "#8ab6e8",
          "latent": "#9bd49b"}


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise TreespecError("drawing needs matplotlib: pip install 'treespec[plot]'") from None
    return plt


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
            boxes[f"leaf:{leaf_name}"] = (slot[0], depth + 1, f"{leaf_name}\n{leaf.type}", kind)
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
    plt = _pyplot()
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
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
