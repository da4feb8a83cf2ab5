"""The hand-written C of learned leaves equals their CasADi MX mirror."""

from __future__ import annotations

import ctypes
import platform
import shutil
import subprocess

import numpy as np
import pytest
from conftest import tree_from_text
from test_learn_modules import random_weights

from treespec.backend.ctext import TEMPLATES
from treespec.backend.learned_c import fast_leaves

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


def test_goal_cache_gives_the_goal_of_each_call():
    """A parameter goal's latent image is kept per thread between calls: calls that repeat,
    change and return to a goal (and change only the state) each equal the MX leaf."""
    tree = tree_from_text(ISOTROPIC)
    for i, leaf in enumerate(tree.leaves.values()):
        if leaf.learnable:
            leaf.set_weights(random_weights(leaf.spec, leaf.dim, i))
    functions, _ = fast_leaves(tree)
    P0 = tree.params.defaults
    P1 = P0 + 0.3
    P2 = P0.copy()
    P2[-1] += 0.2  # the last coordinate only
    rng = np.random.default_rng(5)
    f, ref = functions["l3"], tree.leaves["l3"]._function(len(P0))
    for Pk in (P0, P0, P1, P1, P0, P2, P0, P1):
        z = rng.normal(size=3)
        for got, want in zip(f(z, Pk), ref(z, Pk), strict=True):
            got, want = np.asarray(got), np.asarray(want)
            assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


def test_goal_cache_in_a_batch_on_several_threads():
    """A batch split over 3 threads with the parameter goal changing along it equals the
    one-thread batch to the bit, and the CasADi MX policy state by state."""
    tree = tree_from_text(ISOTROPIC)
    for i, leaf in enumerate(tree.leaves.values()):
        if leaf.learnable:
            leaf.set_weights(random_weights(leaf.spec, leaf.dim, i))
    policy = tree.compile(native=True)
    assert policy.backend == "c"
    rng = np.random.default_rng(7)
    n = 3 * 2048 + 5
    Q = rng.normal(size=(n, 6))
    # two goals in random order: each thread's cache hits about half the time (with the
    # cache shared by the threads instead, this failed in 1 of 3 runs: a race, so the
    # test can only catch it sometimes)
    G = rng.normal(scale=0.3, size=(2, 3))[rng.integers(0, 2, size=n)]
    policy.threads = 1
    try:
        one = policy.batch(Q, g3=G)
        policy.threads = 3
        split = policy.batch(Q, g3=G)
    finally:
        policy.threads = None
    assert np.array_equal(one, split)
    mx = policy.functions["c_policy"]
    for i in rng.choice(n, size=40, replace=False):
        want = np.asarray(mx(Q[i], G[i])).ravel()
        assert np.abs(split[i] - want).max() <= 1e-11 * max(1.0, np.abs(want).max())


def _compilers():
    found = [c for c in ("cc", "clang") if shutil.which(c)]
    return found


# the flag sets a user may build with: the vector kernels (with AVX2 dispatch at -O2 on
# x86-64 Linux), the same without dispatch, the plain C loops, the host's own SIMD (64-byte
# vectors where it has AVX-512), and the other vector widths chosen whatever the host has
FLAG_SETS = [["-O0"], ["-O2"], ["-O2", "-DTREESPEC_NO_DISPATCH"], ["-O2", "-DTREESPEC_SCALAR"],
             ["-O3", "-march=native"], ["-O2", "-DTREESPEC_VEC_BYTES=16"],
             ["-O2", "-DTREESPEC_VEC_BYTES=64"]]


def _build(tmp_path, name, source, compiler, flags):
    (tmp_path / f"{name}.c").write_text(source)
    lib = tmp_path / f"{name}.so"
    subprocess.run([compiler, "-std=c99", *flags, "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-fPIC", "-shared", "-o", str(lib), str(tmp_path / f"{name}.c"), "-lm"],
                   check=True)
    return lib


def _kernels_text() -> str:
    """The kernels' C (sincos.c.in, prefix ``t``) after ``#include <math.h>``."""
    return "#include <math.h>\n" + (TEMPLATES / "sincos.c.in").read_text().replace("@PREFIX@", "t")


def _kernel(tmp_path, name, ctype, compiler, flags):
    """The sin/cos kernel built alone: a function x -> (sin x, cos x) on ``ctype`` arrays."""
    lib = _build(tmp_path, name, _kernels_text() +
                 f"void run(const {ctype} *x, {ctype} *s, {ctype} *c, int n)"
                 " { t_sincos(x, s, c, n, 1); }\n", compiler, flags)
    run = ctypes.CDLL(str(lib)).run

    def sincos(x):
        s, c = np.empty_like(x), np.empty_like(x)
        ptr = ctypes.c_void_p
        run(ptr(x.ctypes.data), ptr(s.ctypes.data), ptr(c.ctypes.data), ctypes.c_int(x.size))
        return s, c
    return sincos


def _leaves_source():
    """The ISOTROPIC tree with random weights, its three learned leaves' names and C
    prefixes, and their C: the Cholesky metric with a constant goal (l2), the
    goal-isotropic one with a parameter goal (l3, uneven splits) and with a constant
    goal (l6)."""
    from treespec.backend.learned_c import leaf_prefix, leaf_source

    tree = tree_from_text(ISOTROPIC)
    for i, leaf in enumerate(tree.leaves.values()):
        if leaf.learnable:
            leaf.set_weights(random_weights(leaf.spec, leaf.dim, i))
    names = ("l2", "l3", "l6")
    prefixes = {name: leaf_prefix(tree, name) for name in names}
    source = "#include <math.h>\n" + "".join(
        leaf_source(prefixes[name], tree.leaves[name], tree.params.size) for name in names)
    return tree, names, prefixes, source


@pytest.mark.parametrize("compiler", _compilers())
@pytest.mark.parametrize("flags", FLAG_SETS, ids=" ".join)
def test_sincos_kernel_against_libm(tmp_path, flags, compiler):
    """Over the reduction's whole range (to 1e5, where libm takes over) and at its edges:
    the quadrant boundaries (2k + 1) pi/4 a few ulps either side, multiples of pi/2, and
    the 1e5 switch; n = 4k + 3 leaves a tail of 3 for the scalar loop."""
    sincos = _kernel(tmp_path, "k", "double", compiler, flags)
    rng = np.random.default_rng(1)
    edges = (2 * np.arange(-2000, 2000) + 1) * (np.pi / 4)
    edges = np.concatenate([np.nextafter(edges, np.inf), edges, np.nextafter(edges, -np.inf),
                            edges * (1 + 4e-16), edges * (1 - 4e-16)])
    x = np.concatenate([rng.uniform(-10, 10, 5000), rng.uniform(-1e4, 1e4, 5000),
                        rng.uniform(-1e5, 1e5, 5000), edges,
                        [0.0, -0.0, np.pi / 4, np.pi / 2, np.pi, 3e5, -7e6, 1e5, -1e5,
                         np.nextafter(1e5, 2e5), np.nextafter(-1e5, -2e5)],
                        np.arange(-20, 21) * np.pi / 2])
    x = np.concatenate([x, rng.uniform(-3, 3, 3 + (-x.size) % 4)])
    assert x.size % 4 == 3
    s, c = sincos(x)
    # absolute error (one or two ulps of 1; measured 1.1e-16 below |x| = 1e4, 2.2e-16 to
    # 1e5): |r| <= pi/4, the Taylor tail is below 1e-17, k pi/2 is in three parts
    assert np.abs(s - np.sin(x)).max() <= 3e-16
    assert np.abs(c - np.cos(x)).max() <= 3e-16
    s, c = sincos(np.array([np.nan, np.inf, -np.inf, 1.0, 2.0]))
    assert np.isnan(s[:3]).all() and np.isnan(c[:3]).all()


@pytest.mark.parametrize("compiler", _compilers())
def test_leaf_c_is_the_same_at_every_flag_set(tmp_path, compiler):
    """The leaves' C built with each flag set (and compiler) equals their MX to 1e-12:
    the Cholesky metric with a constant goal, the goal-isotropic one with a parameter
    goal (n = 3: uneven splits) and with a constant goal (n = 6)."""
    import casadi as ca

    tree, names, prefixes, source = _leaves_source()
    P = tree.params.defaults
    rng = np.random.default_rng(3)
    Z = {name: rng.normal(scale=1.5, size=(10, tree.leaves[name].dim)) for name in names}
    for k, flags in enumerate(FLAG_SETS):
        lib = _build(tmp_path, f"leaves{k}", source, compiler, flags)
        if flags == ["-O2"] and platform.machine() == "x86_64":
            symbols = subprocess.run(["nm", str(lib)], capture_output=True, text=True).stdout
            for prefix in prefixes.values():  # the AVX2 + FMA copy is there
                assert f"{prefix}_eval_avx2" in symbols
        for name in names:
            f, ref = ca.external(prefixes[name], str(lib)), tree.leaves[name]._function(len(P))
            for z in Z[name]:
                for got, want in zip(f(z, P), ref(z, P), strict=True):
                    got, want = np.asarray(got), np.asarray(want)
                    assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


@pytest.mark.parametrize("compiler", _compilers())
def test_dots_and_matvec_kernels_against_numpy(tmp_path, compiler):
    """The written-out dots (rows in blocks, inputs in groups of four: 6 rows x 5 inputs
    takes two groups, 4 x 2 one block of eight sums, 3 x 1 an odd number of sums for the
    pairwise lane sums) and the metric network's
    matrix-vector product (8-vector blocks, single vectors, the scalar rest; the inputs
    that are 0 skipped, as a ReLU layer's are) against numpy at every flag set, with
    lengths that leave tails."""
    from treespec.backend.learned_c import dots_source

    src = (_kernels_text() + dots_source("t_dots65", 6, 5, 13) +
           dots_source("t_dots42", 4, 2, 203) + dots_source("t_dots31", 3, 1, 29) +
           "void dots65(const double *R, const double *X, double *out) {\n"
           "  const double *P[5] = {X, X + 13, X + 26, X + 39, X + 52};\n"
           "  t_dots65(R, P, out);\n}\n"
           "void dots42(const double *R, const double *X, double *out) {\n"
           "  const double *P[2] = {X, X + 203};\n  t_dots42(R, P, out);\n}\n"
           "void dots31(const double *R, const double *X, double *out) {\n"
           "  const double *P[1] = {X};\n  t_dots31(R, P, out);\n}\n"
           "void matvec(double *y, const double *W, const double *x, int n, int m) {\n"
           "  int nz[128];\n  treespec_matvec_t(y, W, x, n, m, nz);\n}\n")
    rng = np.random.default_rng(5)
    ptr = ctypes.c_void_p
    for k, flags in enumerate(FLAG_SETS):
        lib = ctypes.CDLL(str(_build(tmp_path, f"dots{k}", src, compiler, flags)))
        for fn, rows, nx, n in ((lib.dots65, 6, 5, 13), (lib.dots42, 4, 2, 203),
                                (lib.dots31, 3, 1, 29)):
            R, X = rng.normal(size=(rows, n)), rng.normal(size=(nx, n))
            out = np.zeros(nx * rows)
            fn(ptr(R.ctypes.data), ptr(X.ctypes.data), ptr(out.ctypes.data))
            want = (X @ R.T).ravel()  # out[x rows + k] = R[k] . X[x]
            assert np.abs(out - want).max() <= 1e-13 * np.abs(want).max()
        for n, m, zeros in ((5, 70, 0), (128, 64, 0), (128, 64, 70), (3, 3, 3), (7, 36, 6)):
            W, x, y0 = rng.normal(size=(n, m)), rng.normal(size=n), rng.normal(size=m)
            x[rng.permutation(n)[:zeros]] = 0.0
            y = y0.copy()
            lib.matvec(ptr(y.ctypes.data), ptr(W.ctypes.data), ptr(x.ctypes.data),
                       ctypes.c_int(n), ctypes.c_int(m))
            want = y0 + W.T @ x
            assert np.abs(y - want).max() <= 1e-13 * np.abs(want).max()


# libm's sin and cos counted: the leaves call them only when an argument may pass the
# kernel's limit
COUNTED_LIBM = """#include <math.h>
int libm_calls;
static double counted_sin(double x) { ++libm_calls; return sin(x); }
static double counted_cos(double x) { ++libm_calls; return cos(x); }
"""


@pytest.mark.parametrize("flags", [["-O2"], ["-O2", "-DTREESPEC_SCALAR"]], ids=" ".join)
def test_libm_only_where_an_argument_may_pass_the_limit(tmp_path, flags):
    """The chain bounds each layer's |arguments| by the tables' largest |alpha| and |beta|
    and the state, and the kernel's vector loop has no test of its own: states of a
    normal size never reach libm, states of 1e6 do (their outputs finite; not compared with
    MX: through ten layers of exp the chain is chaotic there, each argument's last bit
    moving the outputs by percents). The fallback's values are the kernel test's."""
    import casadi as ca

    tree, names, prefixes, source = _leaves_source()
    lib_path = _build(tmp_path, "counted", COUNTED_LIBM + source, "cc",
                      [*flags, "-DTREESPEC_LIBM_SIN=counted_sin",
                       "-DTREESPEC_LIBM_COS=counted_cos"])
    calls = ctypes.c_int.in_dll(ctypes.CDLL(str(lib_path)), "libm_calls")
    P = tree.params.defaults
    rng = np.random.default_rng(6)
    for name in names:
        f, dim = ca.external(prefixes[name], str(lib_path)), tree.leaves[name].dim
        for z in rng.normal(scale=1.5, size=(5, dim)):
            f(z, P)
        assert calls.value == 0, name
        for z in rng.normal(scale=1e6, size=(3, dim)):
            assert all(np.isfinite(np.asarray(got)).all() for got in f(z, P))
        assert calls.value > 0, name
        calls.value = 0


def test_fast_math_is_refused(tmp_path):
    src = _kernels_text()
    (tmp_path / "k.c").write_text(src)
    proc = subprocess.run(["cc", "-O2", "-ffast-math", "-c", "-o", str(tmp_path / "k.o"),
                           str(tmp_path / "k.c")], capture_output=True, text=True)
    assert proc.returncode != 0 and "without -ffast-math" in proc.stderr


FLOAT32 = "-DTREESPEC_LEARNED_FLOAT32"
FLOAT_SETS = [["-O0", FLOAT32], ["-O2", FLOAT32], ["-O2", "-DTREESPEC_SCALAR", FLOAT32],
              ["-O3", "-march=native", FLOAT32], ["-O2", "-DTREESPEC_VEC_BYTES=64", FLOAT32]]


@pytest.mark.parametrize("compiler", _compilers())
@pytest.mark.parametrize("flags", FLOAT_SETS, ids=" ".join)
def test_float32_sincos_kernel_against_libm(tmp_path, flags, compiler):
    """The float kernel (8 lanes per vector) over its range, to 4000 where libm's sinf
    takes over, at the quadrant boundaries and the switch, against double sin and cos
    of the same float arguments."""
    sincos = _kernel(tmp_path, "kf", "float", compiler, flags)
    rng = np.random.default_rng(2)
    edges = ((2 * np.arange(-1000, 1000) + 1) * (np.pi / 4)).astype(np.float32)
    edges = np.concatenate([np.nextafter(edges, np.float32(np.inf)), edges,
                            np.nextafter(edges, np.float32(-np.inf))])
    x = np.concatenate([rng.uniform(-10, 10, 5000), rng.uniform(-4000, 4000, 5000), edges,
                        [0.0, np.pi / 2, 3999.9, 4000.0, 4000.5, -4000.5, 1e5, -3e6],
                        np.arange(-20, 21) * np.pi / 2]).astype(np.float32)
    x = np.concatenate([x, rng.uniform(-3, 3, 5 + (-x.size) % 8).astype(np.float32)])
    assert x.size % 8 == 5
    s, c = sincos(x)
    exact = x.astype(np.float64)
    # about one float ulp of 1 (measured 8.4e-8; 2^-24 = 6e-8): the reduction's k pi/2 is
    # exact in its first two parts, the polynomials' tails are below 2e-9, the rest is
    # float rounding
    assert np.abs(s - np.sin(exact)).max() <= 1.5e-7
    assert np.abs(c - np.cos(exact)).max() <= 1.5e-7
    s, c = sincos(np.array([np.nan, np.inf, -np.inf, 1.0, 2.0], dtype=np.float32))
    assert np.isnan(s[:3]).all() and np.isnan(c[:3]).all()


@pytest.mark.parametrize("compiler", _compilers())
def test_float32_leaves_against_double(tmp_path, compiler):
    """The leaves' C in float (-DTREESPEC_LEARNED_FLOAT32) at each flag set against their
    MX in double: p, M and Phi within 1e-4 of the largest entry (docs/deploy.md has the
    measured error)."""
    import casadi as ca

    tree, names, prefixes, source = _leaves_source()
    P = tree.params.defaults
    rng = np.random.default_rng(4)
    Z = {name: rng.normal(scale=1.5, size=(10, tree.leaves[name].dim)) for name in names}
    worst = 0.0
    for k, flags in enumerate(FLOAT_SETS):
        lib = _build(tmp_path, f"leavesf{k}", source, compiler, flags)
        for name in names:
            f, ref = ca.external(prefixes[name], str(lib)), tree.leaves[name]._function(len(P))
            for z in Z[name]:
                for got, want in zip(f(z, P), ref(z, P), strict=True):
                    got, want = np.asarray(got), np.asarray(want)
                    scale = max(1.0, np.abs(want).max())
                    err = np.abs(got - want).max() / scale
                    assert err <= 1e-4
                    worst = max(worst, err)
    assert worst > 1e-9  # float arithmetic (the double build is within 1e-12)
