"""The C export: strict builds, agreement with Python, linking, the example and its builds."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLES, ROOT

from treespec import load
from treespec.backend.blocks import deploy_functions
from treespec.backend.codegen import STRICT_FLAGS
from treespec.backend.collision_c import fast_collisions
from treespec.backend.learned_c import fast_leaves
from treespec.cli import cli
from treespec.errors import NonFiniteError

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler")


def build_shared(directory, name):
    lib = directory / f"lib{name}.so"
    subprocess.run([CC, *STRICT_FLAGS, "-fPIC", "-shared", "-o", str(lib),
                    str(directory / f"{name}.c"), "-lm"], check=True)
    return lib


class Exported:
    """ctypes view of an exported policy."""

    def __init__(self, lib_path, name, nq):
        self.lib = ctypes.CDLL(str(lib_path))
        self.nq = nq
        self.policy = getattr(self.lib, f"{name}_policy")
        self.potential = getattr(self.lib, f"{name}_potential")
        for f in (self.policy, self.potential):
            f.argtypes = [ctypes.c_void_p] * 4
            f.restype = ctypes.c_int
        size = getattr(self.lib, f"{name}_workspace_size")
        size.restype = ctypes.c_ulong
        self.ws = ctypes.create_string_buffer(size())
        self.fill = getattr(self.lib, f"{name}_default_params")
        self.fill.argtypes = [ctypes.c_void_p]

    def __call__(self, q, params=None):
        q = np.ascontiguousarray(q, dtype=float)
        out = np.full(self.nq, 7.0)
        p = None if params is None else np.ascontiguousarray(params, dtype=float)
        rc = self.policy(q.ctypes.data, None if p is None else p.ctypes.data, out.ctypes.data,
                         ctypes.addressof(self.ws))
        return rc, out


@pytest.fixture(scope="module", params=EXAMPLES, ids=lambda p: p.stem)
def exported(request, tmp_path_factory):
    tree = load(request.param)
    policy = tree.compile(native=False)
    out = tmp_path_factory.mktemp(tree.name)
    result = policy.export_c(out)
    return tree, policy, out, result


@needs_cc
def test_export_builds_strictly_and_matches_python(exported, rng):
    tree, policy, out, result = exported
    assert result.built and "-Werror" in result.messages[0]
    c = Exported(build_shared(out, tree.name), tree.name, tree.robot.dof)
    P = tree.params.defaults
    Q = rng.uniform(tree.robot.lower + 0.05, tree.robot.upper - 0.05, size=(1000, tree.robot.dof))
    # the same graph evaluated by CasADi's virtual machine (calling the same hand-written C
    # for learned and collision leaves), and the single SX graph of the tree
    deployed = deploy_functions(tree, leaf_functions=fast_leaves(tree)[0],
                                collision_functions=fast_collisions(tree)[0])
    expected = np.asarray(deployed["c_policy"].map(len(Q))(Q.T, P)).T
    reference = policy.batch(Q)
    worst = 0.0
    for q, want, ref in zip(Q, expected, reference, strict=True):
        rc, got = c(q, P)
        assert rc == 0
        worst = max(worst, np.abs(got - want).max())
        assert np.linalg.norm(got - ref) <= 1e-10 * np.linalg.norm(ref)
    assert worst <= 1e-12
    rc, got = c(Q[0])  # NULL params: the defaults
    assert rc == 0 and np.abs(got - expected[0]).max() <= 1e-12
    assert policy.functions["c_policy"].name() == f"{tree.name}_casadi_policy"
    phi = np.zeros(1)
    q0 = np.ascontiguousarray(Q[0])
    assert c.potential(q0.ctypes.data, None, phi.ctypes.data, ctypes.addressof(c.ws)) == 0
    assert phi[0] == pytest.approx(policy.potential(Q[0]), rel=1e-12)


@needs_cc
def test_default_params_fill(exported):
    tree, _, out, _ = exported
    c = Exported(build_shared(out, tree.name), tree.name, tree.robot.dof)
    buf = np.full(max(tree.params.size, 1), np.nan)
    c.fill(buf.ctypes.data)
    assert np.array_equal(buf[:tree.params.size], tree.params.defaults)


@needs_cc
def test_non_finite_input_returns_nonzero_and_zeroes_qdot(exported):
    tree, _, out, _ = exported
    c = Exported(build_shared(out, tree.name), tree.name, tree.robot.dof)
    for bad in (np.nan, np.inf, -np.inf):
        q = np.zeros(tree.robot.dof)
        q[-1] = bad
        rc, qd = c(q)
        assert rc == 1 and np.array_equal(qd, np.zeros(tree.robot.dof))
    if tree.params.size:
        P = tree.params.defaults.copy()
        P[0] = np.nan
        rc, qd = c(np.zeros(tree.robot.dof), P)
        assert rc == 1 and np.array_equal(qd, np.zeros(tree.robot.dof))


@needs_cc
def test_every_exported_symbol_is_prefixed(exported):
    tree, _, out, _ = exported
    obj = out / "sym.o"
    subprocess.run([CC, *STRICT_FLAGS, "-c", "-o", str(obj), str(out / f"{tree.name}.c")],
                   check=True)
    nm = subprocess.run(["nm", "-g", "--defined-only", str(obj)], capture_output=True,
                        text=True, check=True).stdout
    symbols = [line.split()[-1] for line in nm.splitlines() if line.strip()]
    assert symbols and all(s.startswith(f"{tree.name}_") for s in symbols), symbols


@needs_cc
def test_header_documents_layout(exported):
    tree, _, out, _ = exported
    header = (out / f"{tree.name}.h").read_text()
    N = tree.name.upper()
    assert f"#define {N}_NQ {tree.robot.dof}" in header
    for i, joint in enumerate(tree.robot.joint_names):
        assert f"q[{i}]  {joint}" in header
    for p in tree.params.items.values():
        assert f"#define {N}_PARAM_{p.name.upper()}_OFFSET {p.offset}" in header
        assert f"{p.name} (size {p.size})" in header
    assert tree.source.sha256 in header


@needs_cc
def test_example_builds_with_make_and_cmake_and_agrees(exported):
    tree, policy, out, _ = exported
    q = 0.5 * (np.where(np.isfinite(tree.robot.lower), tree.robot.lower, -1)
               + np.where(np.isfinite(tree.robot.upper), tree.robot.upper, 1)) + 0.1
    args = [repr(float(x)) for x in q]
    builds = [out / "make"]
    shutil.copytree(out, builds[0], ignore=shutil.ignore_patterns("*.so", "*.o", "make"))
    subprocess.run(["make", "-s", "-C", str(builds[0])], check=True, capture_output=True)
    exes = [builds[0] / f"{tree.name}_example"]
    if shutil.which("cmake"):
        build = out / "cmake-build"
        subprocess.run(["cmake", "-S", str(out), "-B", str(build)], check=True,
                       capture_output=True)
        subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
        exes.append(build / f"{tree.name}_example")
    for exe in exes:
        proc = subprocess.run([str(exe), *args], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines())
        assert lines["rc"] == "0"
        qd = np.array([float(x) for x in lines["qdot"].split()])
        want = policy(q)  # the tree's one SX graph: rounding differs from the export's loops
        assert np.abs(qd - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
        assert float(lines["phi"]) == pytest.approx(policy.potential(q), rel=1e-12)
        bench = subprocess.run([str(exe), "--bench", "1000", *args], capture_output=True,
                               text=True)
        assert bench.returncode == 0 and "ns per call" in bench.stdout
        bad = subprocess.run([str(exe), "1.0"], capture_output=True, text=True)
        assert bad.returncode == 2 and "usage" in bad.stderr


@needs_cc
def test_two_policies_link_into_one_program(tmp_path):
    names = []
    for path in EXAMPLES:
        tree = load(path)
        tree.compile(native=False).export_c(tmp_path / tree.name, build=False)
        names.append((tree.name, tree.robot.dof))
    main = ['#include <stdio.h>'] + [f'#include "{n}.h"' for n, _ in names]
    main.append("int main(void) {\n  int rc = 0;")
    for n, dof in names:
        main.append(f"  {{ double q[{dof}] = {{0}}, qd[{dof}]; {n}_workspace ws;\n"
                    f"    rc |= {n}_policy(q, 0, qd, &ws); printf(\"{n} %g\\n\", qd[0]); }}")
    main.append("  return rc;\n}\n")
    (tmp_path / "both.c").write_text("\n".join(main))
    exe = tmp_path / "both"
    subprocess.run([CC, *STRICT_FLAGS, *[f"-I{tmp_path / n}" for n, _ in names], "-o", str(exe),
                    str(tmp_path / "both.c"), *[str(tmp_path / n / f"{n}.c") for n, _ in names],
                    "-lm"], check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True)
    assert proc.returncode == 0
    assert [line.split()[0] for line in proc.stdout.splitlines()] == [n for n, _ in names]


def test_without_compiler_sources_are_written(tmp_path, monkeypatch):
    import treespec.backend.codegen as codegen

    monkeypatch.setattr(codegen, "find_compiler", lambda: None)
    policy = load(ROOT / "examples" / "planar_reach.yaml").compile(native=False)
    result = policy.export_c(tmp_path)
    assert not result.built
    assert "could not be test-built" in result.messages[0]
    assert (tmp_path / "planar_reach.c").is_file() and (tmp_path / "planar_reach.h").is_file()


def test_cli_target_c(runner, tmp_path):
    out = tmp_path / "c"
    result = runner.invoke(cli, ["compile", str(ROOT / "examples" / "planar_reach.yaml"),
                                 "-o", str(out), "--target", "c"])
    assert result.exit_code == 0, result.output
    assert "planar_reach.h" in result.output
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["c"]["nq"] == 3 and "planar_reach_policy" in manifest["c"]["policy"]
    assert manifest["c"]["workspace"]["w"] >= 1
    assert "planar_reach_step_state *s" in manifest["c"]["step"]
    assert manifest["c"]["command_limits"] == {"velocity": [2.0, 2.0, 2.0],
                                               "acceleration": [None] * 3, "jerk": [None] * 3}


def test_cli_target_c_on_invalid_spec(runner, tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text("treespec: 1\nname: x\nrobot: {dof: 2}\nleaves:\n"
                    "  a: {node: nowhere, type: regularizer}\n")
    result = runner.invoke(cli, ["compile", str(spec), "-o", str(tmp_path / "o"), "--target", "c"])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"{spec}:5:13: leaves.a.node: unknown node 'nowhere'")
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None or CC is None, reason="needs valgrind")
def test_example_under_valgrind(exported):
    tree, _, out, _ = exported
    exe = out / "vg_example"
    subprocess.run([CC, "-std=c99", "-O0", "-g", "-o", str(exe), str(out / "example_main.c"),
                    str(out / f"{tree.name}.c"), "-lm"], check=True)
    args = ["0.1"] * tree.robot.dof
    proc = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full",
                           "--errors-for-leak-kinds=all", str(exe), *args],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


def test_the_export_of_a_saved_policy_is_the_export_of_its_spec(tmp_path):
    """The same spec (with a learned leaf and a collision leaf) exported from a fresh
    compile and from the policy saved and loaded back: every file byte for byte (the
    manifest holds no path of the machine that exported it)."""
    from treespec import load_policy

    policy = load(ROOT / "tasks" / "placing2.yaml").compile()  # learned and collision leaves
    policy.save(tmp_path / "saved")
    again = load_policy(tmp_path / "saved")
    policy.export_c(tmp_path / "fresh", build=False)
    again.export_c(tmp_path / "loaded", build=False)
    names = sorted(p.name for p in (tmp_path / "fresh").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "loaded").iterdir()) and len(names) >= 6
    for name in names:
        assert (tmp_path / "fresh" / name).read_bytes() == \
            (tmp_path / "loaded" / name).read_bytes(), name
    assert str(tmp_path) not in (tmp_path / "fresh" / "manifest.json").read_text()


def test_the_export_is_the_same_without_a_compiler(tmp_path):
    """``treespec compile --target c`` in a process that finds no compiler (PATH holds
    nothing, CC unset) writes the files this process writes with one: the export is
    text generation; a learned and a collision leaf are their hand-written C either way."""
    spec = ROOT / "tasks" / "placing2.yaml"
    here = load(spec).compile()  # with a compiler: the native library is built first
    result = here.export_c(tmp_path / "with", build=CC is not None)
    assert CC is None or result.built
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "PATH")}
    env.update(PATH=str(tmp_path / "empty"), TREESPEC_CACHE=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-c", "from treespec.cli import cli; cli()",
                           "compile", str(spec), "-o", str(tmp_path / "without"),
                           "--target", "c"], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "no C compiler found" in proc.stdout
    names = sorted(p.name for p in (tmp_path / "with").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "without").iterdir())
    for name in names:
        assert (tmp_path / "with" / name).read_bytes() == \
            (tmp_path / "without" / name).read_bytes(), name
    source = (tmp_path / "without" / "placing2.c").read_text()
    for leaf in ("leaf_learned_hand", "leaf_learned_left", "collision_keep_out"):
        assert f"  return placing2_{leaf}(arg, res, iw, w, mem);" in source, leaf
    assert not (tmp_path / "cache").exists()  # nothing was built


@needs_cc
def test_null_pointers_are_status_3_and_write_nothing(exported):
    tree, policy, out, _ = exported
    c = Exported(build_shared(out, tree.name), tree.name, policy.dof)
    q = np.zeros(policy.dof)
    qd = np.full(policy.dof, 7.0)
    ws = ctypes.addressof(c.ws)
    for f in (c.policy, c.potential):
        assert f(None, None, qd.ctypes.data, ws) == 3
        assert f(q.ctypes.data, None, None, ws) == 3
        assert f(q.ctypes.data, None, qd.ctypes.data, None) == 3
    assert np.all(qd == 7.0)


@needs_cc
def test_qdot_may_be_q_and_params_may_share_the_output(exported, rng):
    tree, policy, out, _ = exported
    c = Exported(build_shared(out, tree.name), tree.name, policy.dof)
    lo, hi = policy._tree.robot.lower, policy._tree.robot.upper
    for _ in range(5):
        q = rng.uniform(np.maximum(lo, -2), np.minimum(hi, 2))
        rc, want = c(q)
        assert rc == 0
        buf = q.copy()  # the result replaces q
        assert c.policy(buf.ctypes.data, None, buf.ctypes.data, ctypes.addressof(c.ws)) == 0
        assert np.array_equal(buf, want)
        if policy.params.size >= policy.dof:  # params read from the array qdot overwrites
            both = policy.params.defaults.copy()
            assert c.policy(q.ctypes.data, both.ctypes.data, both.ctypes.data,
                            ctypes.addressof(c.ws)) == 0
            assert np.array_equal(both[:policy.dof], want)


@needs_cc
@pytest.mark.parametrize("value", [1e308, -1e308, 1e200, 1e154, 5e-324, -1e-300])
def test_extreme_parameters_give_the_same_status_in_python_and_c(exported, value):
    """Every parameter entry set to ``value``: the exported C, Python's C path and the
    CasADi path give the same status (and the same qd where it is 0)."""
    tree, policy, out, _ = exported
    if policy.params.size == 0:
        pytest.skip("no parameters")
    c = Exported(build_shared(out, tree.name), tree.name, policy.dof)
    q = np.clip(np.full(policy.dof, 0.3), policy._tree.robot.lower, policy._tree.robot.upper)
    for p in policy.params.items.values():
        pv = policy.params.defaults.copy()
        pv[p.offset:p.offset + p.size] = value
        if p.name in policy.params.poses:
            continue  # a pose's quaternion must be of unit length: refused before any call
        rc, qd_c = c(q, pv)
        statuses = []
        for native in (True, False):
            py = policy if not native else tree.compile()
            P = py.parameters(**{p.name: pv[p.offset:p.offset + p.size]})
            try:
                qd = py(q, P)
                statuses.append(0)
                assert np.allclose(qd, qd_c, rtol=1e-9, atol=1e-12), (p.name, qd, qd_c)
            except NonFiniteError as exc:
                statuses.append(exc.status)
        assert statuses == [rc, rc], (p.name, value, statuses, rc)


def test_a_formula_outside_its_domain_is_status_2_everywhere(tmp_path):
    """log(0) in an expression map makes the metric infinite and the solve 0: status 2 on
    the C path, the CasADi path and in the exported C, not a quiet qd of 0."""
    (tmp_path / "s.yaml").write_text(
        "treespec: 1\nname: logz\nrobot: {dof: 2}\nnodes:\n  e: {parent: root, map: {type: "
        "expression, expr: ['log(x[0])']}}\nleaves:\n  r: {node: e, type: regularizer}\n"
        "  a: {node: root, type: posture}\n")
    tree = load(tmp_path / "s.yaml")
    for native in (True, False):
        policy = tree.compile(native=native)
        with pytest.raises(NonFiniteError) as err:
            policy(np.zeros(2))
        assert err.value.status == 2
        with pytest.raises(NonFiniteError):
            policy.terms(np.zeros(2))
        assert np.isfinite(policy(np.array([0.5, 0.1]))).all()
    if CC is not None:
        policy.export_c(tmp_path / "c")
        c = Exported(build_shared(tmp_path / "c", "logz"), "logz", 2)
        assert c(np.zeros(2))[0] == 2
        assert c(np.array([0.5, 0.1]))[0] == 0
