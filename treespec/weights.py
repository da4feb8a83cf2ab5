"""Learned weights on disk: safetensors (never pickle) with the spec's hash and layout.

A weights file holds one tensor per array, named ``<leaf>.<array>`` (see
:func:`treespec.leaves.learned.layout`), and metadata: ``spec_sha256``,
``mode``, ``leaves`` (JSON: each learned leaf's node, dimension and shapes)
and ``disabled`` (learned leaves the mode left out, e.g. ``single_link``).
Reading needs numpy only, so trained policies compile without torch.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import WeightsError


@dataclass
class Weights:
    arrays: dict[str, np.ndarray]
    spec_sha256: str
    mode: str
    leaves: dict[str, dict]  # leaf -> {"node", "dim", "shapes"}
    disabled: list[str] = field(default_factory=list)
    extra: dict[str, str] = field(default_factory=dict)

    def leaf(self, name: str) -> dict[str, np.ndarray]:
        prefix = name + "."
        return {k[len(prefix):]: v for k, v in self.arrays.items() if k.startswith(prefix)}


def save_weights(path: str | Path, weights: Weights) -> Path:
    from safetensors.numpy import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": "treespec-weights-1", "spec_sha256": weights.spec_sha256,
            "mode": weights.mode, "leaves": json.dumps(weights.leaves, sort_keys=True),
            "disabled": json.dumps(weights.disabled), **weights.extra}
    arrays = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in weights.arrays.items()}
    save_file(arrays, str(path), metadata=meta)
    return path


def load_weights(path: str | Path) -> Weights:
    try:
        from safetensors import safe_open
    except ImportError:
        raise WeightsError("reading weights needs safetensors: pip install safetensors") from None
    path = Path(path)
    if not path.is_file():
        raise WeightsError(f"{path}: no such weights file")
    try:
        with safe_open(str(path), framework="numpy") as f:
            meta = f.metadata() or {}
            arrays = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open API)
    except Exception as exc:  # safetensors raises its own error types for corrupt files
        raise WeightsError(f"{path}: not a safetensors file ({exc})") from None
    if meta.get("format") != "treespec-weights-1":
        raise WeightsError(f"{path}: not a treespec weights file (no treespec metadata)")
    extra = {k: v for k, v in meta.items()
             if k not in ("format", "spec_sha256", "mode", "leaves", "disabled")}
    return Weights(arrays, meta["spec_sha256"], meta["mode"], json.loads(meta["leaves"]),
                   json.loads(meta["disabled"]), extra)


def apply_weights(tree, weights: Weights, path: str | Path, check_hash: bool = True) -> None:
    """Set every learned leaf's weights; drop the ones the file disables.

    Errors name the file and what does not match: the spec's hash, a learned
    leaf missing from the file or absent from the spec, a node, a shape.
    """
    from .leaves.learned import layout

    if weights.mode == "joint_space":
        raise WeightsError(f"{path}: joint_space weights are a plain MLP, not leaves of this "
                           "tree; load them with treespec.learn.load_joint_space")
    if check_hash and weights.spec_sha256 != tree.source.sha256:
        raise WeightsError(f"{path}: the weights were trained for another version of the spec "
                           f"(sha256 {weights.spec_sha256[:12]}..., this spec "
                           f"{tree.source.sha256[:12]}...); retrain, or pass check_hash=False")
    learned = {n: leaf for n, leaf in tree.leaves.items() if leaf.learnable}
    unknown = sorted(set(weights.leaves) - set(learned))
    missing = sorted(set(learned) - set(weights.leaves) - set(weights.disabled))
    if unknown or missing:
        raise WeightsError(f"{path}: learned leaves do not match the spec: "
                           f"in the file only {unknown}, in the spec only {missing}")
    for name, info in weights.leaves.items():
        leaf = learned[name]
        want = {k: tuple(s) for k, s in layout(leaf.spec, leaf.dim).items()}
        got = {k: tuple(v.shape) for k, v in weights.leaf(name).items()}
        if info.get("node") != leaf.node or want != got:
            diff = sorted(k for k in set(want) | set(got) if want.get(k) != got.get(k))
            raise WeightsError(f"{path}: leaf '{name}' does not match the spec (node "
                               f"{info.get('node')!r} vs {leaf.node!r}; arrays differing: "
                               f"{diff[:5]})")
        leaf.set_weights(weights.leaf(name))
    for name in weights.disabled:
        leaf = tree.leaves.pop(name)
        tree.nodes[leaf.node].leaves.remove(name)
