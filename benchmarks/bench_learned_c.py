"""Benchmark: what the learned leaves cost per call in exported C, at the flags a user builds with.

The paper's policy (a Panda with three learned leaves of 10 coupling layers x 200 features
on the hand and finger-tip points, one with a parameter goal, plus an attractor and joint
limits; the same tree as bench_train.py) with perturbed weights, exported once
(`policy.export_c`) and built with each flag set below by the exported example program;
each build's `--bench N` loop (its own clock) runs one block per round, the builds
alternating, the order reversed every other round, beside a floor: the same number of
scalar libm sin+cos pairs (6000) at -O2. Reported: the median time per call, the median
per-round ratio to the floor (which moves with the machine's load as the builds do), and
each build's qdot against the policy's CasADi virtual machine (MX, libm sin/cos). For the
float32 path (-DTREESPEC_LEARNED_FLOAT32) also each leaf's outputs (p, M, Phi) against its
MX at 1000 random node states, the largest error relative to the largest entry.
``--against REV`` adds the same policy exported by commit REV's treespec (its files from
`git archive`, its own ``policy()``), built at -O2 and -O3 -march=native with each
compiler and alternated with the rest: the per-round ratio now / REV per build.
Usage: python benchmarks/bench_learned_c.py [--rounds 15] [--block 300] [--against REV]
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_block
from _timing import alternate_timed, arguments, example_block, pair_ratio

ROOT = Path(__file__).resolve().parents[1]
Q = [0.1, -0.3, 0.2, -2.0, 0.1, 1.9, 0.7]
PAIRS = 3 * 10 * 200  # the three leaves' sin+cos pairs per call (the goal's chain is cached)

# (label, compiler, flags): the user's plain -O2 first
BUILDS = [
    ("gcc -O2", "gcc", "-O2"),
    ("gcc -O2, goal cache off", "gcc", "-O2 -DTREESPEC_NO_GOAL_CACHE"),
    ("gcc -O2, no AVX2 dispatch (SSE2 vectors)", "gcc", "-O2 -DTREESPEC_NO_DISPATCH"),
    ("gcc -O2, scalar loops", "gcc", "-O2 -DTREESPEC_SCALAR"),
    ("gcc -O3 -march=native", "gcc", "-O3 -march=native"),
    ("gcc -O2, float32 learned leaves", "gcc", "-O2 -DTREESPEC_LEARNED_FLOAT32"),
    ("gcc -O3 -march=native, float32 learned leaves", "gcc",
     "-O3 -march=native -DTREESPEC_LEARNED_FLOAT32"),
    ("clang -O2", "clang", "-O2"),
    ("clang -O3 -march=native", "clang", "-O3 -march=native"),
    ("clang -O3 -march=native, float32 learned leaves", "clang",
     "-O3 -march=native -DTREESPEC_LEARNED_FLOAT32"),
]
AGAINST = ("gcc -O2", "gcc -O3 -march=native", "clang -O2", "clang -O3 -march=native")

# run in commit REV's files: its policy(), exported; prints the policy's name and the
# treespec it imported (to check that it is REV's)
EXPORT_AT = """import sys
from pathlib import Path
sys.path[:0] = [sys.argv[1], sys.argv[1] + "/benchmarks"]
import treespec
from bench_learned_c import policy
pol = policy()
pol.export_c(Path(sys.argv[2]), build=False)
print(pol.name, treespec.__file__)
"""

FLOOR = r"""
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
int main(int argc, char **argv) {
  static double x[%(n)d], s[%(n)d], c[%(n)d];
  double sink = 0.0, t0, t1; struct timespec ts; int i, r, reps = argc > 2 ? atoi(argv[2]) : 100;
  for (i = 0; i < %(n)d; ++i) x[i] = 0.37 * i + argc;
  clock_gettime(CLOCK_MONOTONIC, &ts); t0 = ts.tv_sec * 1e9 + ts.tv_nsec;
  for (r = 0; r < reps; ++r) { for (i = 0; i < %(n)d; ++i) { c[i] = cos(x[i]); s[i] = sin(x[i]); }
    sink += c[r %% %(n)d] + s[r %% %(n)d]; x[r %% %(n)d] += 1e-9; }
  clock_gettime(CLOCK_MONOTONIC, &ts); t1 = ts.tv_sec * 1e9 + ts.tv_nsec;
  printf("%%.1f ns per call (checksum %%g)\n", (t1 - t0) / reps, sink);
  return 0;
}
"""


def policy():
    """The paper's policy with its learned chains and metrics perturbed off the identity."""
    from bench_train import SPEC

    from treespec.policy import compilable
    from treespec.spec import load_spec_text
    from treespec.tree import build_tree

    tree = compilable(build_tree(load_spec_text(SPEC, "bench.yaml", ROOT)))
    rng = np.random.default_rng(0)
    for leaf in tree.leaves.values():
        if leaf.learnable:
            W = dict(leaf.weights)
            for k, v in W.items():
                if k.rsplit(".", 1)[1] in ("theta_s", "theta_t", "Wd", "Wo"):
                    W[k] = v + rng.normal(0.0, 0.1, size=v.shape)
            leaf.set_weights(W)
    return tree.compile()


def build(tmp: Path, out: Path, name: str, label: str, compiler: str, flags: str) -> Path:
    exe = tmp / ("ex_" + "".join(ch if ch.isalnum() else "_" for ch in label))
    subprocess.run(f"{compiler} -std=c99 {flags} -o {exe} {out}/example_main.c {out}/{name}.c "
                   "-lm", shell=True, check=True)
    return exe


def build_floor(tmp: Path, pairs: int) -> Path:
    """The floor program (``pairs`` scalar libm sin+cos pairs a call) built at -O2; it
    takes a block's length as an exported example's ``--bench N`` does."""
    (tmp / "floor.c").write_text(FLOOR % {"n": pairs})
    subprocess.run(f"cc -std=c99 -O2 -o {tmp}/floor {tmp}/floor.c -lm", shell=True, check=True)
    return tmp / "floor"


def export_at(rev: str, tmp: Path) -> tuple[Path, str]:
    """The benchmark's policy exported by commit ``rev``: its folder and the policy's name."""
    src, out = tmp / "rev", tmp / "rev_export"
    src.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True,
                             check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    name, module = subprocess.run([sys.executable, "-c", EXPORT_AT, str(src), str(out)],
                                  capture_output=True, text=True, check=True,
                                  cwd=src).stdout.split()[-2:]
    if not Path(module).resolve().is_relative_to(src.resolve()):
        raise SystemExit(f"--against {rev}: imported {module}, not the commit's treespec")
    return out, name


def qdot(exe: Path) -> np.ndarray:
    text = subprocess.run([str(exe), *map(str, Q)], capture_output=True, text=True,
                          check=True).stdout
    line = next(ln for ln in text.splitlines() if ln.startswith("qdot"))
    return np.array([float(t) for t in line.split()[1:]])


def float32_leaf_errors(pol, n: int = 1000) -> dict[str, float]:
    """Per learned leaf: the largest |C float32 - MX| / max(1, max |MX|) over its outputs
    at ``n`` node states drawn around the leaf's goal (the C built at -O2)."""
    from treespec.backend.learned_c import build_external, leaf_prefix, leaf_source

    tree, P = pol._tree, pol.params.defaults
    rng = np.random.default_rng(1)
    out = {}
    for name, leaf in tree.leaves.items():
        if not leaf.learnable:
            continue
        prefix = leaf_prefix(tree, name)
        f = build_external(prefix, leaf_source(prefix, leaf, len(P)),
                           ("-O2", "-DTREESPEC_LEARNED_FLOAT32"))
        ref = leaf._function(len(P))
        worst = 0.0
        for z in rng.normal(0.0, 0.3, size=(n, leaf.dim)) + np.array([0.4, 0.0, 0.4]):
            for got, want in zip(f(z, P), ref(z, P), strict=True):
                got, want = np.asarray(got), np.asarray(want)
                worst = max(worst, float(np.abs(got - want).max() / max(1.0, np.abs(want).max())))
        out[name] = worst
    return out


def main() -> None:
    args, load = arguments(15, 300, lambda p: p.add_argument(
        "--against", default="", help="a commit whose export of the same policy is timed too"))
    pol = policy()
    reference = np.asarray(pol.functions["c_policy"](np.array(Q), pol.params.defaults)).ravel()
    builds = [b for b in BUILDS if shutil.which(b[1])]
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        out = tmp / "export"
        pol.export_c(out, build=False)
        floor = build_floor(tmp, PAIRS)
        exes = {label: build(tmp, out, pol.name, label, cc, flags) for label, cc, flags in builds}
        errors = {label: float(np.abs(qdot(exe) - reference).max() /
                               max(1.0, np.abs(reference).max())) for label, exe in exes.items()}
        variants = {f"floor: {PAIRS} libm sin+cos pairs, scalar, -O2":
                    lambda: example_block(floor, args.block, Q)}
        old = {}
        if args.against:
            rev_out, rev_name = export_at(args.against, tmp)
            old = {f"{args.against}: {label}": build(tmp, rev_out, rev_name, "rev " + label, cc, fl)
                   for label, cc, fl in builds if label in AGAINST}
        variants |= {label: (lambda exe=exe: example_block(exe, args.block, Q))
                     for label, exe in (exes | old).items()}
        res = alternate_timed(variants, args.rounds)
    lines = ["| build | us per call (median) | ratio to the floor (median of rounds, "
             "10th-90th percentile) | qdot against CasADi MX (relative) |",
             "|---|---|---|---|"]
    for label, r in res.items():
        if label in old:
            continue
        err = f"{errors[label]:.1e}" if label in errors else ""
        lines.append(f"| {label} | {1e6 * r['s']:.1f} | {r['ratio']:.3f} "
                     f"({r['p10']:.3f}-{r['p90']:.3f}) | {err} |")
        print(f"{label:48s} {1e6 * r['s']:8.1f} us  ratio {r['ratio']:.3f} "
              f"({r['p10']:.3f}-{r['p90']:.3f})  {err}")
    if old:
        lines += ["", f"Against commit {args.against} (its export of the same policy, built "
                  "and run in the same rounds):", "",
                  f"| build | {args.against}: us per call | now: us per call | now / "
                  f"{args.against} (median of rounds, 10th-90th percentile) |", "|---|---|---|---|"]
        for label in AGAINST:
            key = f"{args.against}: {label}"
            if key in res:
                m, p10, p90 = pair_ratio(res, key, label)
                lines.append(f"| {label} | {1e6 * res[key]['s']:.1f} | {1e6 * res[label]['s']:.1f} "
                             f"| {m:.3f} ({p10:.3f}-{p90:.3f}) |")
                print(f"{label:48s} {args.against}: {1e6 * res[key]['s']:.1f} us, now "
                      f"{1e6 * res[label]['s']:.1f} us, ratio {m:.3f} ({p10:.3f}-{p90:.3f})")
    f32 = float32_leaf_errors(pol)
    lines += ["", "float32 learned leaves against their MX in double, 1000 node states each "
              "(the largest error relative to the largest entry): " +
              ", ".join(f"{k} {v:.1e}" for k, v in f32.items()) + "."]
    print(lines[-1])
    missing = [b[0] for b in BUILDS if b not in builds]
    against = f" --against {args.against}" if args.against else ""
    block = (f"`python benchmarks/bench_learned_c.py --rounds {args.rounds} --block {args.block}"
             f"{against}` "
             f"on {platform.machine()}, {os.cpu_count()} cores, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load:.1f} (before) / "
             f"{os.getloadavg()[0]:.1f} (after); {_compilers()}. The paper's policy (3 learned "
             f"leaves of 10 x 200, one with a parameter goal), one export, each build's own "
             f"`--bench {args.block}` loop per round, alternating."
             + (f" Not built (no compiler): {', '.join(missing)}." if missing else "")
             + "\n\n" + "\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_learned_c", block, "Performance")


def _compilers() -> str:
    found = []
    for cc in ("gcc", "clang"):
        if shutil.which(cc):
            first = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout
            found.append(first.splitlines()[0] if first else cc)
    return "; ".join(found)


if __name__ == "__main__":
    main()
