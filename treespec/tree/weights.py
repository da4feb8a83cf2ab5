"""Learned weights on disk: safetensors (never pickle), checked before use.

A weights file holds one float64 tensor per array, named ``<leaf>.<array>``
(see :func:`treespec.tree.leaves.learned.layout`), and metadata:

- ``format``: ``treespec-weights-2``;
- ``arrays_sha256``: a checksum over every tensor's name, shape and bytes, so a
  damaged file is refused instead of changing the policy;
- ``spec_key``: :func:`weights_key` of the tree it was trained for (the learned
  leaves and the nodes and robot above them, not the spec's text: comments and
  hand-designed leaves may change without invalidating the weights);
- ``mode``, ``leaves`` (JSON: each learned leaf's node, dimension and shapes),
  ``disabled`` (learned leaves the mode left out, e.g. ``single_link``; a file
  can only disable learned leaves, never a hand-designed one);
- ``run`` (which training run wrote it), ``complete`` (``false`` for a
  checkpoint of a run that has not finished) and ``epoch``.

Reading needs numpy and safetensors only, so trained policies compile without
torch. Files are written under a temporary name in the same folder and renamed,
so an interrupted write never leaves a file that reads as complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import WeightsError
from ..files import check_regular, printable

FORMAT = "treespec-weights-2"
MODES = ("end_to_end", "independent", "single_link", "joint_space", "saved")
KNOWN_META = ("format", "arrays_sha256", "spec_key", "spec_sha256", "mode", "leaves", "disabled",
              "run", "complete", "epoch")
# No trained network holds a weight near this: larger values are damage or mischief, and
# overflow the policy (exp of the coupling layers' scales) into NaN.
MAX_ABS = 1.0e6
MAX_BYTES = 1 << 30  # 1 GiB: the paper's leaves are about 100 kB each


@dataclass
class Weights:
    arrays: dict[str, np.ndarray]
    spec_key: str
    mode: str
    leaves: dict[str, dict]  # leaf -> {"node", "dim", "shapes"}
    disabled: list[str] = field(default_factory=list)
    extra: dict[str, str] = field(default_factory=dict)
    run: str = ""
    complete: bool = True
    epoch: int = 0

    def leaf(self, name: str) -> dict[str, np.ndarray]:
        prefix = name + "."
        return {k[len(prefix):]: v for k, v in self.arrays.items() if k.startswith(prefix)}


def weights_key(tree) -> str:
    """A hash of what learned weights depend on: each learned leaf's spec (less its
    initialisation), the nodes from it up to the root, the robot and its URDF's bytes."""
    spec = tree.source.spec
    robot = spec.robot.model_dump(mode="json")
    urdf = tree.robot.urdf_path
    if urdf is not None:
        robot["urdf_sha256"] = hashlib.sha256(Path(urdf).read_bytes()).hexdigest()
        robot.pop("urdf", None)  # the same file by name or by path
    learned = {}
    for name, lspec in sorted(spec.leaves.items()):  # the spec's: the same after disabling
        if lspec.type != "learned":
            continue
        chain, node = [], lspec.node
        while node != "root":
            nspec = spec.nodes[node]
            chain.append([node, nspec.parent, nspec.map.model_dump(mode="json")])
            node = nspec.parent
        leaf = lspec.model_dump(mode="json", exclude={"seed", "potential_length"})
        if leaf["metric_form"] == "cholesky":  # the only form before the field existed
            del leaf["metric_form"]
        learned[name] = {"leaf": leaf, "chain": chain}
    text = json.dumps({"robot": robot, "learned": learned}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def arrays_sha256(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name], dtype=np.float64)
        h.update(f"{name}:{a.shape}:".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_weights(path: str | Path, weights: Weights) -> Path:
    """Write ``weights`` to ``path`` atomically (a temporary file in the same folder)."""
    from safetensors.numpy import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in weights.arrays.items()}
    meta = {"format": FORMAT, "arrays_sha256": arrays_sha256(arrays),
            "spec_key": weights.spec_key, "mode": weights.mode,
            "leaves": json.dumps(weights.leaves, sort_keys=True),
            "disabled": json.dumps(weights.disabled), "run": weights.run,
            "complete": "true" if weights.complete else "false", "epoch": str(weights.epoch),
            **weights.extra}
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        save_file(arrays, tmp, metadata=meta)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load_weights(path: str | Path) -> Weights:
    """Read and check a weights file; every problem is a :class:`WeightsError` naming it."""
    try:
        from safetensors import safe_open
    except ImportError:
        raise WeightsError("reading weights needs safetensors: pip install safetensors") from None
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise WeightsError(f"{printable(path)}: no such weights file")
    check_regular(path, MAX_BYTES, "weights", WeightsError)  # no FIFO, device, huge file
    try:
        with safe_open(str(path), framework="numpy") as f:
            meta = f.metadata() or {}
            arrays = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open API)
    except Exception as exc:  # safetensors raises its own error types for corrupt files
        raise WeightsError(f"{path}: not a safetensors file ({exc})") from None
    return Weights(arrays=arrays, **_metadata(path, meta, arrays))


def _metadata(path: Path, meta: dict, arrays: dict) -> dict:
    if meta.get("format") == "treespec-weights-1":
        raise WeightsError(f"{path}: written by an older treespec, without a checksum; "
                           "retrain to write a current file")
    if meta.get("format") != FORMAT:
        raise WeightsError(f"{path}: not a treespec weights file (no treespec metadata)")
    missing = [k for k in ("arrays_sha256", "spec_key", "mode", "leaves", "disabled")
               if not isinstance(meta.get(k), str)]
    if missing:
        raise WeightsError(f"{path}: the metadata lacks {', '.join(missing)}")
    for name, a in arrays.items():
        if a.dtype != np.float64:
            raise WeightsError(f"{path}: tensor '{name}' is {a.dtype}, not float64")
    if arrays_sha256(arrays) != meta["arrays_sha256"]:
        raise WeightsError(f"{path}: the tensors do not match their checksum (the file is "
                           "damaged); retrain or restore it")
    for name, a in arrays.items():
        if not np.isfinite(a).all() or (a.size and np.abs(a).max() > MAX_ABS):
            raise WeightsError(f"{path}: tensor '{name}' holds NaN, infinity or values beyond "
                               f"{MAX_ABS:g}")
    if meta["mode"] not in MODES:
        raise WeightsError(f"{path}: unknown mode {meta['mode']!r}; known: {', '.join(MODES)}")
    leaves = _json(path, meta, "leaves", dict)
    for name, info in leaves.items():
        if not (isinstance(info, dict) and isinstance(info.get("node"), str)):
            raise WeightsError(f"{path}: metadata 'leaves': entry {name!r} has no node name")
    disabled = _json(path, meta, "disabled", list)
    if not all(isinstance(d, str) for d in disabled):
        raise WeightsError(f"{path}: metadata 'disabled' must be a list of leaf names")
    try:
        epoch = int(meta.get("epoch", "0"))
    except ValueError:
        raise WeightsError(f"{path}: metadata 'epoch' is not a number") from None
    return {"spec_key": meta["spec_key"], "mode": meta["mode"], "leaves": leaves,
            "disabled": disabled, "run": str(meta.get("run", "")),
            "complete": meta.get("complete", "true") != "false", "epoch": epoch,
            "extra": {k: v for k, v in meta.items() if k not in KNOWN_META}}


def _json(path: Path, meta: dict, key: str, kind: type):
    try:
        value = json.loads(meta[key])
    except (ValueError, RecursionError):  # deeply nested JSON exhausts the parser's stack
        raise WeightsError(f"{path}: metadata '{key}' is not JSON") from None
    if not isinstance(value, kind):
        raise WeightsError(f"{path}: metadata '{key}' must be a JSON {kind.__name__}")
    return value


def apply_weights(tree, weights: Weights, path: str | Path, check_spec: bool = True) -> None:
    """Set every learned leaf's weights; drop the learned leaves the file disables.

    Errors name the file and what does not match: the tree the weights were
    trained for (``check_spec=False`` uses them anyway, when the shapes fit), a
    learned leaf missing from the file or absent from the spec, a node, a shape,
    a disabled leaf that is not a learned one.
    """
    from .leaves.learned import layout

    if weights.mode == "joint_space":
        raise WeightsError(f"{path}: joint_space weights are a plain MLP, not leaves of this "
                           "tree; load them with treespec.learn.load_joint_space")
    key = weights_key(tree)
    if check_spec and weights.spec_key != key:
        raise WeightsError(f"{path}: the weights were trained for other learned leaves or "
                           f"another tree above them (key {weights.spec_key[:12]}..., this "
                           f"spec {key[:12]}...); retrain, or use them anyway with "
                           "check_spec=False (command line: --no-check-spec)")
    learned = {n: leaf for n, leaf in tree.leaves.items() if leaf.learnable}
    fixed = sorted(d for d in weights.disabled if d not in learned)
    if fixed:
        kinds = [f"'{d}' ({tree.leaves[d].type})" if d in tree.leaves else f"'{d}' (unknown)"
                 for d in fixed]
        raise WeightsError(f"{path}: the file disables {', '.join(kinds)}; a weights file may "
                           "only leave out learned leaves")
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
    tree.weights_from = None if weights.extra.get("initial") == "true" else {
        "sha256": arrays_sha256({k: np.ascontiguousarray(v, dtype=np.float64)
                                 for k, v in weights.arrays.items()}),
        "run": weights.run, "epoch": weights.epoch, "complete": weights.complete}


def untrained_leaves(tree) -> list[str]:
    """The learned leaves of ``tree`` when they hold their initial weights, else []."""
    if tree.weights_from is not None:
        return []
    return [n for n, leaf in tree.leaves.items() if leaf.learnable]


def weights_record(tree) -> dict | None:
    """Which weights the learned leaves hold, for a manifest: {"state": "initial"}, or
    {"state": "trained", "sha256" (of the tensors), "run", "epoch", "complete"}; None
    without learned leaves."""
    if not any(leaf.learnable for leaf in tree.leaves.values()):
        return None
    if tree.weights_from is None:
        return {"state": "initial"}
    return {"state": "trained", **tree.weights_from}


def describe_weights(record: dict | None) -> str:
    """A :func:`weights_record` as one line (the C header's)."""
    if record is None:
        return "none (no learned leaves)"
    if record.get("state") != "trained":
        return "initial (untrained)"
    state = "" if record.get("complete", True) else ", an unfinished run's checkpoint"
    return (f"trained, tensors sha256 {record.get('sha256', '')}, run "
            f"{record.get('run') or '(unnamed)'}, epoch {record.get('epoch')}{state}")


def tree_weights(tree, mode: str = "saved") -> Weights:
    """The weights a tree's learned leaves hold now (e.g. for a saved policy); the
    spec's learned leaves that the tree no longer has are listed as disabled."""
    disabled = [n for n, s in tree.source.spec.leaves.items()
                if s.type == "learned" and n not in tree.leaves]
    arrays, leaves = {}, {}
    for name, leaf in tree.leaves.items():
        if leaf.learnable:
            arrays.update({f"{name}.{k}": v for k, v in leaf.weights.items()})
            leaves[name] = {"node": leaf.node, "dim": leaf.dim,
                            "shapes": {k: list(v.shape) for k, v in leaf.weights.items()}}
    w = tree.weights_from
    if w is None:  # a saved policy keeps saying that its leaves were never trained
        return Weights(arrays, weights_key(tree), mode, leaves, list(disabled),
                       extra={"initial": "true"})
    return Weights(arrays, weights_key(tree), mode, leaves, list(disabled), run=w["run"],
                   complete=w["complete"], epoch=w["epoch"])
