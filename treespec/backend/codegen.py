"""C export: a compiled policy as dependency-free C99 for a control loop.

``export_c`` writes, into one directory:

- ``<name>.c``: CasADi's generated code for the policy and the potential
  (SX, so kinematics and hand-designed leaves unroll into straight-line code),
  the hand-written C of the learned and collision leaves it calls, and
  treespec's entry points;
- ``<name>.h``: the interface, documenting the layout of every input and
  output (joint order, each parameter's offset, size and default, buffer
  sizes) in comments and macros;
- ``example_main.c``, ``Makefile``, ``CMakeLists.txt``: a static library and
  an example that reads q from argv and prints qdot, or times calls;
- ``manifest.json``: the saved policy's manifest plus the C layout.

The entry points allocate nothing, keep all scratch memory in the caller's
``<name>_workspace`` and touch no global mutable state, so they are
re-entrant. Every exported symbol starts with ``<name>_``.

Writing the files is text generation only, the same on every machine and for a
policy compiled from its spec or loaded from a saved one: nothing is compiled
or loaded (:func:`deployed_c`). Test-building them is a separate step that
:func:`export_c` reports.
"""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ExportError
from ..files import OutputFolder
from ..tree.weights import describe_weights
from .blocks import deploy_functions
from .collision_c import frames_size, kernel_prefix, kernel_source
from .ctext import CText, code, comment, fill_template, identifier, join, mangle, number, numbers
from .learned_c import leaf_prefix, leaf_source, supported
from .native import FAST_MATH_GUARD, POLICY_ONLY, compiler_command, find_compiler

STRICT_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")


@dataclass
class ExportResult:
    directory: Path
    files: list[Path]
    compiler: str | None
    built: bool
    messages: list[str] = field(default_factory=list)


def _stand_in(prefix: str, inputs: list[int], outputs: list[tuple[int, int]]) -> ca.Function:
    """An SX Function with the signature of the hand-written C function ``prefix``.

    CasADi generates it as a static function whose body :func:`_link` replaces by a
    call to ``prefix``; so the deployed graph is pure text, with no library to load.
    """
    args = [ca.SX.sym(f"i{k}", n) for k, n in enumerate(inputs)]
    # outputs that depend on an input: CasADi folds away a call whose outputs it knows
    return ca.Function(prefix, args, [ca.repmat(args[0][0], r, c) for r, c in outputs])


def hand_written(tree) -> tuple[dict[str, ca.Function], dict[str, ca.Function], str]:
    """Stand-ins for the learned and collision leaves that run as hand-written C, and that C."""
    n_par, dof = tree.params.size, tree.robot.dof
    leaves, kernels, sources = {}, {}, []
    for name, leaf in tree.leaves.items():
        if supported(leaf):
            prefix = leaf_prefix(tree, name)
            leaves[name] = _stand_in(prefix, [leaf.dim, n_par],
                                     [(leaf.dim, 1), (leaf.dim, leaf.dim), (1, 1)])
            sources.append(leaf_source(prefix, leaf, n_par))
    for name in tree.groups:
        prefix = kernel_prefix(tree, name)
        kernels[name] = _stand_in(prefix, [frames_size(tree.leaves[name], dof), n_par],
                                  [(dof, 1), (dof, dof), (1, 1)])
        sources.append(kernel_source(prefix, tree, tree.leaves[name]))
    return leaves, kernels, "".join(sources)


_SIGNATURE = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)"


def _link(src: str, prefix: str) -> str:
    """Make the generated stand-in of ``prefix`` call the hand-written ``prefix``."""
    pattern = re.compile(r"^(/\* " + re.escape(prefix) + r":\([^\n]*\*/\n)(static int \w+" +
                         re.escape(_SIGNATURE) + r" \{\n).*?^\}\n", re.M | re.S)
    found = pattern.findall(src)
    if len(found) != 1:
        raise ExportError(f"internal error: CasADi's code for {prefix} was not recognised "
                          f"({len(found)} matches); please report it")
    return pattern.sub(lambda m: f"int {prefix}{_SIGNATURE};\n{m.group(1)}{m.group(2)}"
                                 f"  return {prefix}(arg, res, iw, w, mem);\n}}\n", src)


@dataclass(frozen=True)
class DeployedC:
    """The deployed policy as C: ``<name>_casadi_policy`` (q, params) -> qd and
    ``<name>_casadi_potential`` (q, params) -> Phi (CasADi's ABI), each calling the
    hand-written C of the learned and collision leaves; ``sizes`` the largest
    workspace either needs (arg, res, iw, w); ``native`` whether hand-written loops
    are in it (they vectorise at ``-O3 -march=native``)."""

    name: str
    text: str
    sizes: dict[str, int]
    native: bool


def deployed_c(tree) -> DeployedC:
    """The C of ``tree``'s deployed policy: text generation only, the same on every
    machine (nothing is compiled or loaded)."""
    leaves, kernels, extra = hand_written(tree)
    functions = deploy_functions(tree, leaf_functions=leaves, collision_functions=kernels)
    deployed = [functions["c_policy"], functions["c_potential"]]
    sizes = {k: max(getattr(f, f"sz_{k}")() for f in deployed) for k in ("arg", "res", "iw", "w")}
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{tree.name}.c", {"with_header": False, "with_export": False,
                                                 "casadi_real": "double",
                                                 "casadi_int": "long long int"})
        for f in deployed:
            cg.add(f)
        src = Path(cg.generate(tmp + "/")).read_text()
    for prefix in [f.name() for f in (*leaves.values(), *kernels.values())]:
        src = _link(src, prefix)
    src = _potential_optional(src, deployed[1].name())
    text = code(FAST_MATH_GUARD + _mark_parameters_used(src)) + code(extra)
    return DeployedC(tree.name, text, sizes, bool(extra))


def _potential_optional(src: str, potential: str) -> str:
    """CasADi's code of the potential (generated after the policy's, to the end of its
    text) inside ``#ifndef TREESPEC_POLICY_ONLY``: the Python fast path calls only the
    policy and builds the same text with that macro, so gcc never sees the potential
    (a fifth of the Panda example's C)."""
    marker = f"/* {potential}:("
    if src.count(marker) != 1:
        raise ExportError(f"internal error: CasADi's code for {potential} was not recognised "
                          f"({src.count(marker)} matches); please report it")
    i = src.index(marker)
    return f"{src[:i]}#ifndef {POLICY_ONLY}\n{src[i:]}#endif /* {POLICY_ONLY} */\n"


_DEFINITION = re.compile(r"^(?:static )?[A-Za-z_][\w \*]*\b\w+\(([^()]*)\)\s*\{\s*$")


def _mark_parameters_used(src: str) -> str:
    """Add ``(void)p;`` for every parameter of every function definition.

    CasADi's generated functions take (arg, res, iw, w, mem) whether they use
    them or not; this keeps ``-Wall -Wextra -Werror`` builds quiet without
    compiler-specific pragmas.
    """
    out = []
    for line in src.splitlines():
        out.append(line)
        m = _DEFINITION.match(line)
        if m and m.group(1).strip() not in ("", "void"):
            names = [re.findall(r"\w+", p)[-1] for p in m.group(1).split(",")]
            out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"


def _check_macro_names(policy) -> None:
    """Joints whose C names coincide (``a-b`` and ``a_b``) would define one macro twice."""
    seen: dict[str, str] = {}
    for j in policy.joint_names:
        key = mangle(j).upper()
        if key in seen:
            raise ExportError(f"joints '{seen[key]}' and '{j}' get the same C name "
                              f"{policy.name.upper()}_Q_{key}; rename one in the URDF")
        seen[key] = j


def _header_layout(name: str, policy, sizes: dict) -> dict[str, CText]:
    """The templates' values: identifiers, numbers, and names from the URDF or spec only
    as escaped comment text (:mod:`treespec.backend.ctext`)."""
    _check_macro_names(policy)
    N = name.upper()
    joints = [code(f" *   q[{i}]  ") + comment(j) for i, j in enumerate(policy.joint_names)]
    joint_macros = [code(f"#define {identifier(f'{N}_Q_{mangle(j).upper()}')} {i}")
                    for i, j in enumerate(policy.joint_names)]
    params, param_macros = [], []
    for p in policy.params.items.values():
        P = identifier(f"{N}_PARAM_{p.name.upper()}")
        params.append(code(f" *   params[{p.offset}..{p.offset + p.size - 1}]  ") +
                      comment(f"{p.name} (size {p.size}), default [{numbers(p.default)}]"))
        param_macros += [code(f"#define {P}_OFFSET {p.offset}"),
                         code(f"#define {P}_SIZE {p.size}")]
    return {
        "NAME": identifier(name), "NAME_UPPER": identifier(N), "NQ": number(policy.dof),
        "LAST_Q": number(policy.dof - 1),
        "NPARAMS": number(policy.params.size),
        "JOINTS": join("\n", joints), "JOINT_MACROS": join("\n", joint_macros),
        "PARAMS": join("\n", params) if params else code(" *   (none)"),
        "PARAM_MACROS": join("\n", param_macros),
        "SZ_ARG": number(sizes["arg"] + 1), "SZ_RES": number(sizes["res"] + 1),
        "SZ_IW": number(sizes["iw"] + 1), "SZ_W": number(sizes["w"] + 1),
        "SPEC_SHA256": comment(policy.manifest.get("spec_sha256", "")),
        "VERSION": comment(policy.manifest.get("treespec_version", "")),
        "WEIGHTS": comment(describe_weights(policy.manifest.get("weights"))),
        "DEFAULTS": numbers(policy.params.defaults),
        "STATE": code(STATE_CACHED if _has_goal_cache(policy) else STATE_NONE),
        **{key: _limits_c(policy.command_limits[what]) for key, what in
           (("VMAX", "velocity"), ("AMAX", "acceleration"), ("JMAX", "jerk"))},
    }


def _limits_c(values) -> CText:
    """Command limits as C literals, HUGE_VAL (math.h) where a limit is infinite."""
    return join(", ", [code("HUGE_VAL") if np.isinf(v) else number(float(v)) for v in values])


STATE_NONE = """ * The functions allocate nothing, keep all scratch memory in the caller's
 * workspace and have no mutable state of their own (no static or global
 * variables): they are re-entrant, and one workspace per thread suffices."""
STATE_CACHED = """ * The functions allocate nothing and keep their scratch memory in the caller's
 * workspace. The learned leaves keep one mutable state: a thread-local cache
 * of their goal's latent image (static __thread / _Thread_local variables,
 * reused while the goal parameter is unchanged). Calls from several threads
 * are safe, one workspace per thread; a call from a signal handler that
 * interrupts a call on the same thread is not. -DTREESPEC_NO_GOAL_CACHE
 * removes the cache (the goal is then mapped on every call)."""


def _has_goal_cache(policy) -> bool:
    """Whether the deployed C holds a learned leaf's thread-local goal cache."""
    return "TREESPEC_TLS" in policy.deployed_c().text


def generate_c(policy) -> dict[str, str]:
    """File name -> text of the whole export (nothing is written or compiled)."""
    name = policy.name
    deployed = policy.deployed_c()
    src = deployed.text
    values = _header_layout(name, policy, deployed.sizes)
    manifest = dict(policy.manifest, c={
        "header": f"{name}.h", "source": f"{name}.c",
        "policy": f"int {name}_policy(const double *q, const double *params, double *qdot, "
                  f"{name}_workspace *ws)",
        "potential": f"int {name}_potential(const double *q, const double *params, "
                     f"double *phi, {name}_workspace *ws)",
        "default_params": f"void {name}_default_params(double *params)",
        "step_init": f"int {name}_step_init({name}_step_state *s, const double *qd_measured, "
                     "double rate)",
        "step": f"int {name}_step(const double *q, const double *params, {name}_step_state *s, "
                f"double *cmd, {name}_workspace *ws)",
        "command_limits": {k: [None if np.isinf(v) else float(v) for v in vals]
                           for k, vals in policy.command_limits.items()},
        "nq": policy.dof, "nparams": policy.params.size, "nqdot": policy.dof,
        "workspace": {k: int(values[f"SZ_{k.upper()}"]) for k in ("arg", "res", "iw", "w")},
        "return_codes": {"0": "success", "1": "q or params not finite (qdot zeroed)",
                         "2": "result or root terms not finite (qdot zeroed)",
                         "3": "q, qdot or ws is NULL (nothing written)"},
    })
    return {
        f"{name}.h": fill_template("policy.h.in", values),
        f"{name}.c": code(src) + fill_template("policy.c.in", values),
        "example_main.c": code(FAST_MATH_GUARD) + fill_template("example_main.c.in", values),
        "Makefile": fill_template("Makefile.in", values),
        "CMakeLists.txt": fill_template("CMakeLists.txt.in", values),
        "manifest.json": json.dumps(manifest, indent=2) + "\n",
    }


def test_build(directory: Path, name: str, cc: list[str]) -> tuple[bool, str]:
    """Compile ``<name>.c`` and the example with strict flags; (ok, compiler output)."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [*cc, *STRICT_FLAGS, "-o", f"{tmp}/example", str(directory / "example_main.c"),
               str(directory / f"{name}.c"), "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return False, f"the compiler could not be run: {exc}"
    return proc.returncode == 0, proc.stderr.strip()


def export_c(policy, directory: str | Path, build: bool = True, force: bool = False,
             inputs=()) -> ExportResult:
    """Write the C export of ``policy`` into ``directory`` and test-build it: a new or
    empty folder, or one treespec wrote before (``force``), written whole or not at all
    and never over an input (the spec, its includes, the URDF, ``inputs``)."""
    target = Path(directory)
    tree = getattr(policy, "_tree", None)
    sources = [*(tree.input_files() if tree is not None else ()), *inputs]
    texts = generate_c(policy)
    result = ExportResult(target, [target / f for f in texts], find_compiler(), False)
    failure = None
    with OutputFolder(target, "treespec compile --target c", sources, force) as staged:
        for fname, text in texts.items():
            (staged / fname).write_text(text)
        if build and result.compiler is not None:
            ok, log = test_build(staged, policy.name, compiler_command() or [])
            failure = None if ok else log.replace(str(staged), str(target))
    if not build:
        return result
    if result.compiler is None:
        result.messages.append("no C compiler found (set CC): the sources are written but "
                               "could not be test-built")
        return result
    if failure is not None:  # the sources stay written, to read the compiler's complaint
        raise ExportError(f"{target / (policy.name + '.c')}: the generated C does not build "
                          f"with {result.compiler} {' '.join(STRICT_FLAGS)}:\n{failure}")
    result.built = True
    result.messages.append(f"test-built with {result.compiler} {' '.join(STRICT_FLAGS)}")
    return result
