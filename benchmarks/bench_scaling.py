"""Benchmark: how export, gcc and the call grow with the tree (sphere obstacles).

The Panda example without its obstacle, with k = 1 .. 64 sphere obstacles each seen by
the hand and both finger tips (3 distance nodes and 3 obstacle leaves per obstacle):
SX instructions, export seconds (graph and C text), gcc seconds (the strict flags), and
the exported C's time per call. The programs of every size alternate, one block of
``--block`` calls each per round (their own `--bench` loop), the order reversed every
other round: the medians of the rounds, and each size's median per-round ratio to the
1-obstacle program. Writes the ``bench_scaling`` block of docs/performance.md.

    python benchmarks/bench_scaling.py [--rounds 15] [--block 3000] [--quick]
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_block
from _timing import alternate_timed, arguments, example_block
from bench_export import ROOT, export_and_build, obstacle_spec

from treespec.policy import compilable
from treespec.spec import load_spec_text
from treespec.tree import build_tree

Q = ["0.1", "-0.3", "0.2", "-2.0", "0.1", "1.9", "0.7"]


def build(k: int, tmp: Path) -> dict:
    tree = compilable(build_tree(load_spec_text(obstacle_spec(k), "obs.yaml",
                                                ROOT / "examples")))
    n_instr = tree.compile(native=False).functions["policy"].n_instructions()
    t_export, t_gcc, out = export_and_build(tree, tmp)
    return {"k": k, "leaves": len(tree.leaves), "exe": out / "example", "export": t_export,
            "gcc": t_gcc, "instructions": n_instr}


def main() -> None:
    quick = "--quick" in sys.argv
    if quick:
        sys.argv.remove("--quick")
    args, load = arguments(15, 3000)
    counts = [1, 2, 4, 8, 16] if quick else [1, 2, 4, 8, 16, 32, 64]
    with tempfile.TemporaryDirectory() as tmpdir:
        rows = [build(k, Path(tmpdir)) for k in counts]

        def block(exe):
            return example_block(exe, args.block, Q)

        times = alternate_timed({r["k"]: (lambda e=r["exe"]: block(e)) for r in rows},
                                args.rounds)
    lines = ["| obstacles | leaves | SX instructions | export s | gcc s | ns per call (median) | "
             "ratio to 1 obstacle (median of rounds, 10th-90th) |", "|---|---|---|---|---|---|---|"]
    print("  obstacles  leaves  SX instr.  export s  gcc s   ns/call  ratio")
    for r in rows:
        t = times[r["k"]]
        r["ns"] = 1e9 * t["s"]
        lines.append(f"| {r['k']} | {r['leaves']} | {r['instructions']} | {r['export']:.2f} | "
                     f"{r['gcc']:.2f} | {r['ns']:.0f} | {t['ratio']:.2f} "
                     f"({t['p10']:.2f}-{t['p90']:.2f}) |")
        print(f"  {r['k']:9d}  {r['leaves']:6d}  {r['instructions']:9d}  {r['export']:8.2f}  "
              f"{r['gcc']:5.2f}  {r['ns']:8.1f}  {t['ratio']:.2f}")
    ks = np.array(counts, float)
    fits = []
    for key, label in (("ns", "ns per call"), ("gcc", "gcc s"), ("instructions", "instructions")):
        ys = np.array([r[key] for r in rows], float)
        slope, icpt = np.polyfit(ks, ys, 1)
        resid = np.max(np.abs(ys - (slope * ks + icpt)) / ys)
        fits.append(f"{label} {icpt:.3g} + {slope:.3g} per obstacle (largest relative "
                    f"residual {resid:.1%})")
        print("  linear fit of " + fits[-1])
    text = (f"`python benchmarks/bench_scaling.py --rounds {args.rounds} --block {args.block}"
            f"{' --quick' if quick else ''}` on {platform.machine()}, {os.cpu_count()} cores, "
            f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load:.1f} (before) / "
            f"{os.getloadavg()[0]:.1f} (after).\n\n" + "\n".join(lines) +
            "\n\nLinear fits: " + "; ".join(fits) + ".")
    write_block(ROOT / "docs" / "performance.md", "bench_scaling", text, "Performance")


if __name__ == "__main__":
    main()
