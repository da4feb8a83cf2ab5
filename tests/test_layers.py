"""The package's layers import only downward, and no module imports itself round a
circle: every import statement of every module (at module level or inside a function,
so a lazy import cannot hide one), read from the source."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest
from conftest import ROOT

PACKAGE = ROOT / "treespec"
# spec -> tree IR -> back end -> policy -> learning -> applications -> CLI
LAYERS = [
    ("spec", ["errors", "_version", "files", "arrays", "spec"]),
    ("tree IR", ["tree"]),
    ("back end", ["backend"]),
    ("policy", ["policy"]),
    ("learning", ["learn"]),
    ("applications", ["apps"]),
    ("CLI", ["cli", ""]),
]


def modules() -> dict[str, object]:
    """Module name (relative to the package, "" for the package) -> its path."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def layer_of(name: str) -> int:
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if name == p or (p and name.startswith(p + ".")):
                return i
    raise AssertionError(f"treespec.{name} is in no layer: add it to LAYERS")


def imports(name: str, path, known: dict) -> set[str]:
    """The package's modules that ``name`` imports."""
    is_package = path.name == "__init__.py"
    here = name.split(".") if name else []
    base = here if is_package else here[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parent = base[:len(base) - (node.level - 1)]
                target = ".".join(parent + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("treespec"):
                target = node.module[len("treespec."):] if node.module != "treespec" else ""
            else:
                continue
            subs = [f"{target}.{a.name}".lstrip(".") for a in node.names]
            named = [s for s in subs if s in known]
            if named and node.module is None:  # from . import x: the submodules only
                found.update(named)
                continue
            while target not in known:
                target = target.rsplit(".", 1)[0] if "." in target else ""
            found.add(target)
            found.update(named)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("treespec."):
                    found.add(a.name[len("treespec."):])
    return found - {name}


def graph() -> dict[str, set[str]]:
    known = modules()
    return {m: imports(m, p, known) for m, p in known.items()}


def test_layers_import_only_downward():
    bad = [f"treespec.{m} ({LAYERS[layer_of(m)][0]}) imports treespec.{t} "
           f"({LAYERS[layer_of(t)][0]})"
           for m, targets in graph().items() for t in targets if layer_of(t) > layer_of(m)]
    assert not bad, "\n".join(bad)


def test_no_import_circle():
    g = graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(g[m]):
            if state.get(t) == 1:
                return path[path.index(t):] + [t]
            if t not in state:
                found = visit(t)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state:
            circle = visit(m)
            assert circle is None, " -> ".join(f"treespec.{c}" for c in circle)


def test_the_scanner_sees_a_lazy_import(tmp_path):
    """An import inside a function counts: a lazy import cannot hide a circle."""
    path = tmp_path / "tree.py"
    path.write_text("import numpy\n\ndef f():\n    from .policy import compile_policy\n")
    found = imports("tree", path, {"tree": path, "policy": PACKAGE / "policy.py", "": None})
    assert found == {"policy"}
    assert layer_of("policy") > layer_of("tree")


def test_each_layer_imports_without_the_layers_above():
    """In a fresh interpreter that refuses the modules of the layers above, each layer's
    modules import (the static check above, confirmed by Python itself)."""
    known = sorted(m for m in modules() if m)
    for i, (label, _) in enumerate(LAYERS[:-1]):
        mine = [m for m in known if layer_of(m) == i]
        above = [m for m in known if layer_of(m) > i]
        code = (  # the package itself (its __init__, the top layer) is not run
            "import sys, types\n"
            "package = types.ModuleType('treespec')\n"
            f"package.__path__ = [{str(PACKAGE)!r}]\n"
            "sys.modules['treespec'] = package\n"
            f"above = {above!r}\n"
            "class Refuse:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.startswith('treespec.') and name[9:] in above:\n"
            "            raise ImportError('layer above: ' + name)\n"
            "sys.meta_path.insert(0, Refuse())\n"
            "import importlib\n"
            f"for m in {mine!r}:\n"
            "    importlib.import_module('treespec.' + m)\n"
        )
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, f"{label}: {proc.stderr[-2000:]}"
        assert mine, label


HEAVY = ("numpy", "casadi", "pinocchio", "pydantic", "yaml", "rich", "torch", "matplotlib",
         "mujoco", "viser", "ray", "rosbags", "treespec.backend", "treespec.learn")
PROBE = """
import json, sys
sys.argv = ["treespec", *{argv!r}]
import treespec
from treespec.cli import cli
try:
    cli(prog_name="treespec")
except SystemExit as exc:
    assert exc.code in (0, None), exc.code
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


@pytest.mark.parametrize("argv,allowed", [
    ([], ()), (["--help"], ()), (["schema"], ()), (["train", "--help"], ()),
    (["validate", "examples/planar_reach.yaml"], ("numpy", "casadi", "pinocchio", "pydantic",
                                                   "yaml")),
])
def test_light_commands_import_only_what_they_use(argv, allowed):
    """Start-up time: `import treespec`, --help and schema import none of the heavy
    modules (docs/performance.md#start-up); validate needs no back end, torch or plots."""
    import json

    code = PROBE.format(argv=argv, heavy=HEAVY) if argv else \
        f"import sys, json, treespec; print(json.dumps(sorted(m for m in {HEAVY!r} " \
        "if m in sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(loaded) <= set(allowed), loaded
