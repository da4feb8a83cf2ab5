"""Saved policies: a folder of data that :func:`treespec.load_policy` rebuilds the policy from.

A saved policy holds

- ``spec.yaml``: the spec's text; ``robot.urdf``: a copy of its URDF (URDF robots);
- ``weights.safetensors``: the learned leaves' weights (policies with learned leaves);
- ``<role>.casadi``: every CasADi Function, for loading with CasADi alone;
- ``manifest.json``: the layout (joints, parameters, nodes, leaves) and the sha256
  of every file.

Loading checks every file against the manifest's checksums before reading any,
then rebuilds the policy from the spec, URDF and weights, which are data, and
cross-checks the result against the manifest. It never deserialises the
``.casadi`` files: CasADi's deserialiser loads the shared library that an
``external`` function names while it reads, so a crafted file could run code.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from ..errors import TreespecError
from ..files import OutputFolder, open_regular, read_regular
from ..spec import load_spec_text
from ..spec.source import load_yaml, read_text
from ..tree.build import build_tree
from ..tree.weights import apply_weights, load_weights, save_weights, tree_weights

MANIFEST = "manifest.json"
SPEC, URDF, WEIGHTS = "spec.yaml", "robot.urdf", "weights.safetensors"
_ROLE = re.compile(r"^[A-Za-z0-9_]{1,200}\.casadi$")
MAX_MANIFEST = 1 << 20


class SavedPolicyError(TreespecError):
    """A saved policy's folder is incomplete, damaged or inconsistent."""


MAX_FILE = 1 << 30  # bytes of any one file of a saved policy (weights are bounded the same)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open_regular(path, MAX_FILE, "saved policy", SavedPolicyError) as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_policy(policy, directory: str | Path, force: bool = False, inputs=()) -> Path:
    """Write ``policy`` into ``directory`` (see the module's docstring): a new or empty
    folder, or one treespec wrote before (``force``); it is written whole or not at all,
    and never over the files the policy was read from (or ``inputs``)."""
    tree = policy._tree
    if tree is None:
        raise TreespecError("this policy was not compiled from a tree and cannot be saved")
    target = Path(directory)
    with OutputFolder(target, "treespec compile", [*tree.input_files(), *inputs],
                      force) as directory:
        (directory / SPEC).write_text(tree.source.text, encoding="utf-8")
        files = [SPEC]
        if tree.robot.urdf_path is not None:
            (directory / URDF).write_bytes(read_regular(tree.robot.urdf_path, MAX_FILE,
                                                        "URDF", SavedPolicyError))
            files.append(URDF)
        if any(leaf.learnable for leaf in tree.leaves.values()) or any(
                s.type == "learned" for s in tree.source.spec.leaves.values()):
            save_weights(directory / WEIGHTS, tree_weights(tree))
            files.append(WEIGHTS)
        for role, f in policy.functions.items():
            f.save(str(directory / f"{role}.casadi"))
            files.append(f"{role}.casadi")
        manifest = dict(policy.manifest, functions=sorted(policy.functions),
                        files={name: _sha256(directory / name) for name in files})
        (directory / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return target


def _manifest(directory: Path) -> dict:
    path = directory / MANIFEST
    try:
        raw = read_regular(path, MAX_MANIFEST, "manifest", SavedPolicyError)
    except SavedPolicyError as exc:
        raise SavedPolicyError(f"{directory}: not a saved treespec policy ({exc})") from None
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise SavedPolicyError(f"{directory}: not a saved treespec policy (manifest.json: "
                               f"{exc})") from None
    if not isinstance(manifest, dict):
        raise SavedPolicyError(f"{path}: not a JSON object")
    if manifest.get("format") != 2:
        raise SavedPolicyError(f"{path}: format {manifest.get('format')!r}; this treespec reads "
                               "saved policies of format 2 (re-save older ones from their spec)")
    files = manifest.get("files")
    if not isinstance(files, dict) or SPEC not in files:
        raise SavedPolicyError(f"{path}: no 'files' with checksums, or no {SPEC} among them")
    return manifest


def _check_files(directory: Path, files: dict) -> None:
    """Every file the manifest lists: a plain file of this folder, matching its sha256."""
    for name, digest in files.items():
        if not isinstance(name, str) or not (name in (SPEC, URDF, WEIGHTS) or _ROLE.match(name)):
            raise SavedPolicyError(f"{directory / MANIFEST}: unexpected file name {name!r} (a "
                                   "saved policy holds only its own files, no paths)")
        path = directory / name
        if path.is_symlink() or not path.is_file():
            raise SavedPolicyError(f"{path}: missing, or not a plain file")
        if not isinstance(digest, str) or _sha256(path) != digest:
            raise SavedPolicyError(f"{path}: does not match its checksum in {MANIFEST} (the "
                                   "folder is damaged or was edited); save the policy again")


def read_saved(directory: str | Path):
    """The tree of a policy written by :meth:`Policy.save` (its files checked against the
    manifest first), and the manifest; :func:`treespec.load_policy` compiles it and
    :func:`cross_check` s the result."""
    directory = Path(directory)
    manifest = _manifest(directory)
    files = manifest["files"]
    _check_files(directory, files)
    text = read_text(directory / SPEC)
    data, _ = load_yaml(text, str(directory / SPEC))
    if isinstance(data, dict) and "include" in data:  # save_policy merges the includes
        raise SavedPolicyError(f"{directory / SPEC}: a saved spec includes no other files (its "
                               "includes are merged when it is saved); save the policy again")
    loaded = load_spec_text(text, str(directory / SPEC), directory)
    is_urdf = hasattr(loaded.spec.robot, "urdf")
    if is_urdf and URDF not in files:
        raise SavedPolicyError(f"{directory}: the spec names a URDF robot but {URDF} is not "
                               f"listed in {MANIFEST}")
    learned = sorted(n for n, s in loaded.spec.leaves.items() if s.type == "learned")
    if learned and WEIGHTS not in files:
        raise SavedPolicyError(f"{directory}: the spec has learned leaves ({', '.join(learned)}) "
                               f"but {MANIFEST} lists no {WEIGHTS}; save the policy again")
    tree = build_tree(loaded, directory / URDF if is_urdf else None)
    if WEIGHTS in files:
        tree = tree.copy()
        apply_weights(tree, load_weights(directory / WEIGHTS), directory / WEIGHTS)
    return tree, manifest


def cross_check(directory: Path, manifest: dict, policy) -> None:
    """The rebuilt policy must be the one the manifest describes."""
    ours = policy.manifest
    for key in ("name", "dof", "joint_names", "parameters", "nodes", "leaves"):
        if manifest.get(key) != ours.get(key):
            raise SavedPolicyError(f"{directory / MANIFEST}: '{key}' does not match the saved "
                                   f"spec ({manifest.get(key)!r:.80} vs {ours.get(key)!r:.80})")
