"""The hand-written C of learned leaves equals their CasADi MX mirror."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import numpy as np
import pytest
from conftest import tree_from_text
from test_learn_modules import random_weights

from treespec.backend.learned_c import TEMPLATES, fast_leaves

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

SPEC = """
treespec: 1
name: fastleaf
robot: {dof: 6}
parameters: {g3: [0.1, -0.2, 0.3]}
nodes:
  two: {parent: root, map: {type: joints, joints: [0, 1]}}
  three: {parent: root, map: {type: affine, A: [[1, 0, 0, 0, 0, 1], [0, 1, 0, 0, 1, 0],
          [0, 0, 1, 1, 0, 0]]}}
leaves:
  l2: {node: two, type: learned, goal: [0.2, 0.1], layers: 3, features: 17, hidden: [9, 5]}
  l3: {node: three, type: learned, goal: $g3, layers: 4, features: 23, hidden: [8],
       potential: soft, potential_length: 0.2}
  l6: {node: root, type: learned, goal: [0, 0, 0, 0, 0, 0], layers: 2, features: 30}
  one: {node: root, type: regularizer}
"""


# the goal-isotropic metric with a parameter goal (l3: L(w*) from the goal's chain each
# call) and a constant one (l6: L(w*) a table)
ISOTROPIC = SPEC.replace("potential: soft,", "potential: soft, metric_form: goal_isotropic,") \
    .replace("layers: 2, features: 30}", "layers: 2, features: 30, metric_form: goal_isotropic}")


@pytest.mark.parametrize("text", [SPEC, ISOTROPIC], ids=["cholesky", "goal_isotropic"])
def test_c_leaves_equal_mx_leaves(text):
    tree = tree_from_text(text)
    forms = {k: leaf.spec.metric_form for k, leaf in tree.leaves.items() if leaf.learnable}
    assert list(forms.values()).count("goal_isotropic") == (2 if text is ISOTROPIC else 0)
    for i, leaf in enumerate(tree.leaves.values()):
        if leaf.learnable:
            leaf.set_weights(random_weights(leaf.spec, leaf.dim, i))
    functions, source = fast_leaves(tree)
    assert sorted(functions) == ["l2", "l3", "l6"]
    assert "fastleaf_leaf_l3_sincos" in source
    P = tree.params.defaults
    rng = np.random.default_rng(0)
    for name, f in functions.items():
        leaf = tree.leaves[name]
        ref = leaf._function(len(P))
        for _ in range(20):
            z = rng.normal(scale=1.5, size=leaf.dim)
            Pr = P + rng.normal(scale=0.1, size=P.shape)
            for got, want in zip(f(z, Pr), ref(z, Pr), strict=True):
                got, want = np.asarray(got), np.asarray(want)
                assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
    policy = tree.compile(native=True)
    assert policy.deployed_c().native and policy.backend == "c"
    Q = rng.normal(size=(30, 6))
    mx = np.asarray(policy.functions["c_policy"].map(30)(Q.T, P)).T
    # through the resolve (a Cholesky of the summed metrics) the leaves' 1e-12 differences
    # (the C kernel sums in another order) grow by the metric's conditioning: 1e-11 here
    assert np.abs(policy.batch(Q) - mx).max() <= 1e-11 * max(1.0, np.abs(mx).max())


def test_sincos_kernel_against_libm(tmp_path):
    src = (TEMPLATES / "sincos.c.in").read_text().replace("@PREFIX@", "t")
    (tmp_path / "k.c").write_text("#include <math.h>\n" + src +
                                  "void run(const double *x, double *s, double *c, int n)"
                                  " { t_sincos(x, s, c, n); }\n")
    lib = tmp_path / "k.so"
    subprocess.run(["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC",
                    "-shared", "-o", str(lib), str(tmp_path / "k.c"), "-lm"], check=True)
    run = ctypes.CDLL(str(lib)).run
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-10, 10, 5000), rng.uniform(-1e4, 1e4, 5000),
                        [0.0, -0.0, np.pi / 4, np.pi / 2, np.pi, 3e5, -7e6],
                        np.arange(-20, 21) * np.pi / 2])
    s, c = np.empty_like(x), np.empty_like(x)
    ptr = ctypes.c_void_p
    run(ptr(x.ctypes.data), ptr(s.ctypes.data), ptr(c.ctypes.data), ctypes.c_int(x.size))
    assert np.abs(s - np.sin(x)).max() <= 4e-16
    assert np.abs(c - np.cos(x)).max() <= 4e-16


def test_fast_math_is_refused(tmp_path):
    src = "#include <math.h>\n" + (TEMPLATES / "sincos.c.in").read_text().replace("@PREFIX@", "t")
    (tmp_path / "k.c").write_text(src)
    proc = subprocess.run(["cc", "-O2", "-ffast-math", "-c", "-o", str(tmp_path / "k.o"),
                           str(tmp_path / "k.c")], capture_output=True, text=True)
    assert proc.returncode != 0 and "without -ffast-math" in proc.stderr
