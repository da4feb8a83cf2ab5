"""Hand-written C for learned leaves, with the CasADi external-function ABI.

CasADi's MX code for a learned leaf calls libm's ``sin`` and ``cos`` one
element at a time (about 80 us per 10 x 200 leaf here). This module emits the
same leaf, (z, params) -> (p, M, Phi) exactly as :mod:`treespec.tree.leaves.learned`
defines it, as plain C99 loops: the weights are ``static const`` tables, each
layer's sin and cos come from one vectorisable kernel on the shared argument
(``templates/sincos.c.in``), and all scratch memory is on the stack (about
``(3 + n/2) D + 4 n^2`` values). It computes in ``treespec_lr``: double, or float when the
file is built with ``-DTREESPEC_LEARNED_FLOAT32`` (docs/deploy.md; inputs and outputs
stay double). The deployed policy calls it through a stand-in
(:func:`treespec.backend.codegen.deployed_c`), so its C is text on every machine;
:func:`fast_leaves` builds it into CasADi external Functions, which the tests
compare with the leaf's MX code.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .ctext import CText, code, comment, fill_template, identifier, number, numbers
from .native import compile_shared


def leaf_prefix(tree, name: str) -> str:
    """The C name of learned leaf ``name``'s entry point (and of its tables)."""
    return f"{tree.name}_leaf_{name}"


def supported(leaf) -> bool:
    """Coupling-layer leaves (n >= 2); the scalar layers of n = 1 stay in MX."""
    return leaf.learnable and leaf.dim >= 2


def c_table(name: str, values, ctype: str = "double") -> CText:
    """``static const ctype name[] = {...};`` (at least one element)."""
    flat = np.asarray(values).ravel()
    body = numbers(flat, integer=ctype == "int") if flat.size else "0"
    return code(f"static const {identifier(ctype)} {identifier(name)}[{max(flat.size, 1)}] = "
                f"{{{body}}};\n")


def sparsity_text(rows: int, cols: int) -> CText:
    """A dense rows x cols pattern in CasADi's sparsity format, as a C initialiser."""
    return numbers(dense_sparsity(rows, cols), integer=True)


def dense_sparsity(rows: int, cols: int) -> list[int]:
    return [rows, cols, *[c * rows for c in range(cols + 1)], *list(range(rows)) * cols]


def dots_source(name: str, rows: int, nx: int, n: int) -> str:
    """C of ``name(R, X, out)``: out[x rows + k] = R[k] . X[x] for the ``rows`` rows of R
    (rows x n, row-major) and the ``nx`` inputs X[x] of length n, in one pass over R.

    Written out for these sizes, each partial sum (row, input, lane) a variable of its
    own, so compilers keep them in registers at -O2 (they do not unroll loops over an
    array of accumulators there): rows in blocks, at most 8 sums at once. The lanes'
    sums are added pairwise, then the tail, in the same order with and without vectors.
    """
    groups = [list(range(x0, min(x0 + 4, nx))) for x0 in range(0, nx, 4)]
    body = [f"TREESPEC_INLINE void {name}(const treespec_lr *R, const treespec_lr *const *X, "
            "treespec_lr *out) {\n"]
    for xs in groups:
        block = 4 if len(xs) <= 2 else 2
        for k0 in range(0, rows, block):
            ks = list(range(k0, min(k0 + block, rows)))
            pairs = [(k, x) for k in ks for x in xs]
            acc = {kx: f"a{i}" for i, kx in enumerate(pairs)}
            body.append(f"  {{ /* rows {ks[0]}..{ks[-1]}, inputs {xs[0]}..{xs[-1]} */\n"
                        "    int i = 0;\n#ifdef TREESPEC_PAIRSUM\n"
                        f"    treespec_lr sums[{len(pairs)} + TREESPEC_LANES];\n#else\n"
                        f"    treespec_lr lanes[{len(pairs)}][TREESPEC_LANES];\n#endif\n"
                        "#ifdef TREESPEC_VEC\n"
                        f"    treespec_vr {', '.join(v + ' = {0}' for v in acc.values())};\n"
                        f"    treespec_vr {', '.join(f'x{x}' for x in xs)}, r;\n"
                        f"    for (; i + TREESPEC_LANES <= {n}; i += TREESPEC_LANES) {{\n")
            body += [f"      memcpy(&x{x}, X[{x}] + i, sizeof r);\n" for x in xs]
            for k in ks:
                body.append(f"      memcpy(&r, R + {k * n} + i, sizeof r);\n")
                body += [f"      {acc[k, x]} += r * x{x};\n" for x in xs]
            body.append("    }\n")
            body.append(_pairwise_sums(list(acc.values())))
            body.append("#else\n    {\n      int l, p;\n"
                        f"      for (p = 0; p < {len(pairs)}; ++p)\n"
                        "        for (l = 0; l < TREESPEC_LANES; ++l) lanes[p][l] = 0;\n"
                        f"      for (; i + TREESPEC_LANES <= {n}; i += TREESPEC_LANES)\n"
                        "        for (l = 0; l < TREESPEC_LANES; ++l) {\n")
            body += [f"          lanes[{i}][l] += R[{k * n} + i + l] * X[{x}][i + l];\n"
                     for i, (k, x) in enumerate(pairs)]
            body.append("        }\n    }\n#endif\n")
            body.append("#ifndef TREESPEC_PAIRSUM\n")
            body += [f"    out[{x * rows + k}] = treespec_lane_sum(lanes[{i}]);\n"
                     for i, (k, x) in enumerate(pairs)]
            body.append("#else\n")
            body += [f"    out[{x * rows + k}] = sums[{i}];\n" for i, (k, x) in enumerate(pairs)]
            body.append("#endif\n")
            body.append(f"    for (; i < {n}; ++i) {{\n")
            body += [f"      out[{x * rows + k}] += R[{k * n} + i] * X[{x}][i];\n"
                     for k, x in pairs]
            body.append("    }\n  }\n")
    body.append("}\n")
    return "".join(body)


def _pairwise_sums(acc: list[str]) -> str:
    """C that leaves each vector accumulator's lanes added pairwise, as treespec_lane_sum
    adds them (the same order, so the same sums): with the compilers' shuffles
    (TREESPEC_PAIRSUM), log2(lanes) levels that each add the adjacent lanes of two vectors
    into one, the sum of accumulator p in sums[p] at the end; else each accumulator stored
    in ``lanes`` for treespec_lane_sum."""
    lines = ["#ifdef TREESPEC_PAIRSUM\n    {\n      const treespec_vr z = {0};\n"]
    names = list(acc)
    for level, lanes in enumerate((2, 4, 8, 16)):
        pairs = [(names[i], names[i + 1] if i + 1 < len(names) else "z")
                 for i in range(0, len(names), 2)]
        out = [f"v{i}" for i in range(len(pairs))]
        sums = [f"{o} = TREESPEC_PAIRSUM({a}, {b})" for o, (a, b) in zip(out, pairs, strict=True)]
        if level == 0:
            lines.append(f"      treespec_vr {', '.join(sums)};\n")
        else:
            lines += [f"#if TREESPEC_LANES >= {lanes}\n", *(f"      {t};\n" for t in sums),
                      "#endif\n"]
        names = out
    # vector k holds accumulators k L .. k L + L - 1 once the levels for L lanes are done
    lines.append("      memcpy(sums, &v0, sizeof z);\n")
    for k in range(1, (len(acc) + 1) // 2):
        lines.append(f"#if {k} * TREESPEC_LANES < {len(acc)}\n"
                     f"      memcpy(sums + {k} * TREESPEC_LANES, &v{k}, sizeof z);\n#endif\n")
    lines.append("    }\n#else\n")
    lines += [f"    memcpy(lanes[{i}], &{a}, sizeof r);\n" for i, a in enumerate(acc)]
    lines.append("#endif\n")
    return "".join(lines)


def leaf_source(prefix: str, leaf, n_par: int) -> str:
    """C source of one learned leaf; the entry point is ``prefix`` (CasADi's ABI)."""
    from ..tree.leaves.learned import metric_factor, soft_length, split

    spec, n, W = leaf.spec, leaf.dim, leaf.weights
    D, M, na = spec.features, spec.layers, n // 2
    nb = n - na
    hidden = list(spec.hidden)
    src: list[str] = [fill_template("sincos.c.in", {"PREFIX": identifier(prefix)})]
    ia = [split(n, m)[0] for m in range(M)]
    ib = [split(n, m)[1] for m in range(M)]
    src.append(c_table(f"{prefix}_ia", ia, "int") + c_table(f"{prefix}_ib", ib, "int"))
    real = "treespec_lr"  # double, or float with -DTREESPEC_LEARNED_FLOAT32 (sincos.c.in)
    src.append(c_table(f"{prefix}_alpha", [W[f"chain.{m}.alpha"] for m in range(M)], real))
    src.append(c_table(f"{prefix}_beta", [W[f"chain.{m}.beta"] for m in range(M)], real))
    # per layer max |beta| and max_i |alpha_ji| for each j: the chain's bound on |arg_i|
    src.append(c_table(f"{prefix}_amax", [
        [np.abs(W[f"chain.{m}.beta"]).max(initial=0.0),
         *np.abs(np.reshape(W[f"chain.{m}.alpha"], (na, D))).max(axis=1, initial=0.0)]
        for m in range(M)], real))
    # per layer the rows theta_s^T (nb, D) then theta_t^T (nb, D), stored [k][i]
    src.append(c_table(f"{prefix}_th", [np.vstack([W[f"chain.{m}.theta_s"].T,
                                                   W[f"chain.{m}.theta_t"].T])
                                        for m in range(M)], real))
    for i in range(len(hidden)):  # transposed, [in][out]: the loops run along outputs
        src.append(c_table(f"{prefix}_W{i}", W[f"metric.W{i}"].T, real) +
                   c_table(f"{prefix}_b{i}", W[f"metric.b{i}"], real))
    for k in ("Wd", "bd", "Wo", "bo"):
        src.append(c_table(f"{prefix}_{k}", W[f"metric.{k}"], real))
    goal_const = leaf.goal.param is None
    isotropic = spec.metric_form == "goal_isotropic"
    if goal_const:
        w_goal = leaf.latent(leaf.goal.const)
        src.append(c_table(f"{prefix}_wgoal", w_goal, real))
        if isotropic:  # L(w*), row-major
            src.append(c_table(f"{prefix}_Lg", np.asarray(
                metric_factor(ca.DM(w_goal), W, spec, n)), real))
    sizes = [n, *hidden]
    # M_d = L L^T, or a I + B B^T with B = L - L(w*) and a = |L(w*)|_F^2 / n: for the
    # second, L becomes B and a goes on the diagonal of the one product loop below
    metric = "  {\n    treespec_lr a = 0.0;\n"
    if isotropic:
        if goal_const:  # else Lg comes from the goal's latent image (GOAL)
            metric += f"    const treespec_lr *Lg = {prefix}_Lg;\n"
        metric += (f"    for (r = 0; r < {n * n}; ++r) {{ a += Lg[r] * Lg[r]; L[r] -= Lg[r]; }}\n"
                   f"    a /= {n}.0;\n")
    metric += (f"    for (r = 0; r < {n}; ++r)\n      for (c = 0; c < {n}; ++c) {{\n"
               f"        treespec_lr acc = r == c ? a : 0.0;\n"
               f"        for (k = 0; k < {n}; ++k) acc += L[r * {n} + k] * L[c * {n} + k];\n"
               f"        Md[r * {n} + c] = acc;\n      }}\n  }}\n")
    mlp = []
    for i in range(len(hidden)):
        inp = "w" if i == 0 else f"h{i - 1}"
        out_n = sizes[i + 1]
        mlp.append(f"  for (r = 0; r < {out_n}; ++r) h{i}[r] = {prefix}_b{i}[r];\n"
                   f"  treespec_matvec_t(h{i}, {prefix}_W{i}, {inp}, {sizes[i]}, {out_n}, nz);\n"
                   f"  for (r = 0; r < {out_n}; ++r) h{i}[r] = h{i}[r] > 0.0 ? h{i}[r] : 0.0;\n")
    last = f"h{len(hidden) - 1}"
    if goal_const:
        goal = f"  for (r = 0; r < {n}; ++r) e[r] = w[r] - {prefix}_wgoal[r];\n"
    else:  # a parameter goal: its latent image (and L there) through the goal cache
        lg = "Lg" if isotropic else "0"
        if hasattr(leaf.goal, "c_code"):  # a goal in a pose parameter: computed, then mapped
            goal = (f"  {{ double zg[{n}];\n" + leaf.goal.c_code("zg", "arg[1]") +
                    f"  {prefix}_goal(zg, wg, {lg}); }}\n")
        else:
            goal = f"  {prefix}_goal(arg[1] + {leaf.goal.param.offset}, wg, {lg});\n"
        goal += f"  for (r = 0; r < {n}; ++r) e[r] = w[r] - wg[r];\n"
    if spec.potential == "soft":
        length = soft_length(W)
        potential = (f"    const treespec_lr rad = TREESPEC_SQRT(acc + (treespec_lr) "
                     f"{number(length**2)});\n"
                     f"    phi = rad - (treespec_lr) {number(length)};\n"
                     f"    for (r = 0; r < {n}; ++r) g[r] = e[r] / rad;\n")
    else:
        potential = (f"    phi = 0.5 * acc;\n"
                     f"    for (r = 0; r < {n}; ++r) g[r] = e[r];\n")
    values = {
        "P": identifier(prefix), "N": number(n), "D": number(D), "M": number(M),
        "NA": number(na), "NB": number(nb),
        "SCALE": number(float(np.sqrt(2.0 / D))), "EPS": number(float(spec.metric_eps)),
        "HIDDEN_DECL": code(" ".join(f"treespec_lr h{i}[{h}];" for i, h in enumerate(hidden)) +
                            f" int nz[{max(sizes[:-1])}];"),
        "MLP": code("".join(mlp)), "LAST": identifier(last), "HLAST": number(hidden[-1]),
        "GOAL": code(goal), "POTENTIAL": code(potential), "METRIC": code(metric),
        "METRIC_FORM": comment("a I + B B^T, B = L - L(w*), a = |L(w*)|^2 / n" if isotropic
                               else "L L^T"),
        "LG_DECL": code(f"treespec_lr Lg[{n * n}];" if isotropic and not goal_const else ""),
        "GOAL_FN": code("") if goal_const else fill_template("learned_goal.c.in", {
            "P": identifier(prefix), "N": number(n), "ISO": number(1 if isotropic else 0)}),
        "NPAR": number(n_par),
        "SP_Z": sparsity_text(n, 1), "SP_P": sparsity_text(n_par, 1),
        "SP_PO": sparsity_text(n, 1), "SP_M": sparsity_text(n, n),
        "SP_PHI": sparsity_text(1, 1),
    }
    # each layer's rows [theta_s^T; theta_t^T] against cos (and, for the Jacobian, the
    # na products sin alpha_j)
    src.append(dots_source(f"{prefix}_dots1", 2 * nb, 1, D) +
               dots_source(f"{prefix}_dotsj", 2 * nb, 1 + na, D))
    src.append(with_avx2_copy(fill_template("learned_leaf.c.in", values), prefix))
    return code(CONTRACT_BEGIN + "".join(src) + CONTRACT_END)


# The leaves' code lets the compiler fuse a * b + c into one FMA where the target has one
# (the AVX2 + FMA copy, -march=native): GCC does not at -std=c99 (ISO C turns
# -ffp-contract off) unless told so per function; clang does by default. Fused, each
# product-sum rounds once instead of twice, well inside the 1e-12 the leaves are tested
# to at every flag set; the kernels' callers are inside the region too, as GCC inlines
# with the caller's setting.
CONTRACT_BEGIN = """#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC push_options
#pragma GCC optimize("fp-contract=fast")
#endif
"""
CONTRACT_END = """#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC pop_options
#endif
"""


def with_avx2_copy(text: str, prefix: str) -> str:
    """The leaf's C with its body (between the EVAL markers) also built for AVX2 + FMA:
    a copy named ``<prefix>_eval_avx2`` with that target, for the entry point's dispatch."""
    begin, end = "/* @EVAL_BEGIN@ */\n", "/* @EVAL_END@ */\n"
    i, j = text.index(begin), text.index(end)
    body = text[i + len(begin):j]
    copy = body.replace(f"static int {prefix}_eval(",
                        f"TREESPEC_AVX2 static int {prefix}_eval_avx2(", 1)
    return (text[:i] + body + "#ifdef TREESPEC_DISPATCH\n" + copy + "#endif\n" +
            text[j + len(end):])


def build_external(prefix: str, source: str, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Compile ``source`` with ``flags`` (cached) and wrap ``prefix`` with casadi.external.

    Raises :class:`~treespec.errors.NativeBuildError` when it cannot be built.
    """
    lib = compile_shared(prefix, "#include <math.h>\n" + source, flags)
    return ca.external(prefix, str(lib))


def fast_leaves(tree) -> tuple[dict[str, ca.Function], str]:
    """External Functions (built) for every supported learned leaf, and their C source:
    the hand-written C evaluated by CasADi's virtual machine, for checking it."""
    functions, sources = {}, []
    for name, leaf in tree.leaves.items():
        if not supported(leaf):
            continue
        prefix = leaf_prefix(tree, name)
        src = leaf_source(prefix, leaf, tree.params.size)
        functions[name] = build_external(prefix, src)
        sources.append(src)
    return functions, "".join(sources)
