"""Property: randomly damaged specs and saved policies are refused cleanly or still work.

Hypothesis draws batches of mutations (byte edits, inserted and deleted spans,
swapped lines, numbers replaced by extremes) of valid specs and of a saved
policy's files, with the manifest's checksums recomputed for half of them (as a
hostile user would). One child process per batch, under the time and memory
limits of :mod:`hostile`, loads each: it must succeed or raise a TreespecError;
anything else (a traceback, a crash, a hang, a runaway allocation) fails.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

from hostile import run_limited
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import treespec

ROOT = Path(__file__).resolve().parents[1]
SPECS = [ROOT / "examples" / "planar_reach.yaml", ROOT / "examples" / "panda_reach.yaml",
         ROOT / "tasks" / "lasa.yaml"]
EXTREMES = [b".nan", b"-.inf", b"1e400", b"-1e308", b"0", b"-1", b"$x", b"[]", b"{}", b"*a",
            b"&a", b"<<", b"on", b"\xff", b"\x00", b"'", b'"', b"[[[[", b"- ", b":"]

# mostly text a user could type (the first bad byte is found at once; text goes deeper)
CHUNK = st.one_of(st.text(" \n-:,[]{}$&*#'\"0123456789.eE+abxyz_", min_size=1, max_size=6)
                  .map(str.encode), st.binary(min_size=1, max_size=3))
mutation = st.tuples(st.sampled_from(["extreme", "replace", "insert", "delete", "swap"]),
                     st.integers(0, 1 << 30), st.integers(0, 1 << 30), CHUNK)


def mutate(data: bytes, op: tuple) -> bytes:
    kind, a, b, chunk = op
    if not data:
        return chunk
    i, j = a % len(data), b % len(data)
    i, j = min(i, j), max(i, j)
    if kind == "replace":
        return data[:i] + chunk + data[i + len(chunk):]
    if kind == "insert":
        return data[:i] + chunk + data[i:]
    if kind == "delete":
        return data[:i] + data[min(j, i + 64):]
    if kind == "swap":
        lines = data.split(b"\n")
        x, y = a % len(lines), b % len(lines)
        lines[x], lines[y] = lines[y], lines[x]
        return b"\n".join(lines)
    extreme = EXTREMES[b % len(EXTREMES)]
    digits = [k for k in range(len(data)) if data[k:k + 1].isdigit()]
    k = digits[a % len(digits)] if digits else i
    return data[:k] + extreme + data[k + 1:]


CHILD = r"""
import sys, traceback
from pathlib import Path
import treespec
from treespec.errors import TreespecError
kind, paths = sys.argv[1], sys.argv[2:]
for p in paths:
    try:
        if kind == "spec":
            tree = treespec.load(p)
            if len(tree.leaves) < 12:
                tree.compile(native=False)
        else:
            treespec.load_policy(p, native=False)
        print("ok", p)
    except TreespecError as exc:
        print("refused", p, str(exc).splitlines()[0][:100])
    except Exception:
        print("FAILED", p)
        traceback.print_exc()
        sys.exit(1)
"""


def _run(kind: str, paths: list[Path], cwd: Path) -> list[str]:
    proc = run_limited([sys.executable, "-c", CHILD, kind, *map(str, paths)], cwd, timeout=600)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert len(lines) == len(paths)
    return lines


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.integers(0, len(SPECS) - 1), st.lists(mutation, min_size=1,
                                                                      max_size=3)),
                min_size=30, max_size=30))
def test_mutated_specs_are_refused_or_valid(tmp_path_factory, batch):
    folder = tmp_path_factory.mktemp("specs")
    shutil.copy(ROOT / "examples" / "planar3.urdf", folder)
    paths = []
    for n, (which, ops) in enumerate(batch):
        data = SPECS[which].read_bytes()
        for op in ops:
            data = mutate(data, op)
        path = folder / f"s{n}.yaml"
        path.write_bytes(data)
        paths.append(path)
    _run("spec", paths, folder)


@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.sampled_from(["spec.yaml", "robot.urdf", "manifest.json",
                                           "weights.safetensors"]), st.booleans(),
                          st.lists(mutation, min_size=1, max_size=3)),
                min_size=20, max_size=20))
def test_mutated_saved_policies_are_refused_or_load(tmp_path_factory, batch):
    base = tmp_path_factory.mktemp("saved")
    treespec.load(SPECS[0]).compile(native=False).save(base / "policy")
    lasa = treespec.load(SPECS[2])  # a learned leaf: a weights file in the folder
    lasa.compile(native=False).save(base / "learned")
    paths = []
    for n, (name, keep, ops) in enumerate(batch):
        folder = base / f"p{n}"
        source = "learned" if name == "weights.safetensors" or n % 3 == 0 else "policy"
        shutil.copytree(base / source, folder)
        target = folder / (name if (folder / name).exists() else "spec.yaml")
        resum = not keep or n % 4 != 0
        data = target.read_bytes()
        for op in ops:
            data = mutate(data, op)
        target.write_bytes(data)
        if resum and target.name != "manifest.json":  # a hostile edit keeps the checksums
            m = json.loads((folder / "manifest.json").read_text())
            m["files"][target.name] = hashlib.sha256(data).hexdigest()
            (folder / "manifest.json").write_text(json.dumps(m))
        paths.append(folder)
    _run("policy", paths, base)
