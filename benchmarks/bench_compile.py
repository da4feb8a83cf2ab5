"""Benchmark: from YAML to something that runs, and what each stage costs.

In one run on this machine:
  * the benchmarks' Panda (benchmarks/panda_reach_points.yaml): YAML -> Tree (parse,
    validate, URDF), Tree -> CasADi Functions (every one of them, looked up from the lazy
    table), YAML -> callable policy with the C fast path built cold (an empty
    cache: gcc included) and from the cache; medians of ``--repeats`` fresh runs,
    each in its own empty cache;
  * a large hand-designed tree: the same Panda with five control points (hand,
    finger tips, links 4 and 6) each kept off 64 sphere obstacles (323 leaves):
    YAML -> Tree, Tree -> the deployed C text (``policy.export_c(build=False)``:
    graph building and code generation, no compiler), in CPU seconds of this
    process (``time.process_time``), median of ``--repeats``;
  * how the fast path builds the Panda example's C: the whole deployed text at -O2
    (as before 2026-12-18), without the potential (``-DTREESPEC_POLICY_ONLY``, what
    it builds now), and with GCC's -fno-schedule-insns2 or -O1 on top: the compiler's
    wall time and the library's call time (ctypes, one state), each as the median of
    per-round ratios to the first, the builds alternating for ``--repeats`` rounds and
    the calls in blocks of 50 for 40 rounds.
Writes the ``bench_compile`` block of docs/performance.md.

    python benchmarks/bench_compile.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_block
from _timing import alternate, alternate_timed

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "benchmarks" / "panda_reach_points.yaml"
POINTS = {"elbow": "panda_link4", "wrist": "panda_link6"}  # beside hand and finger tips


def panda_times(repeats: int) -> dict[str, float]:
    import treespec
    from treespec.backend.blocks import compile_functions
    from treespec.policy import compilable
    from treespec.spec import load_spec
    from treespec.tree import build_tree

    out: dict[str, list[float]] = {"load": [], "graph": [], "cold": [], "warm": []}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as cache:
            os.environ["TREESPEC_CACHE"] = cache
            t0 = time.perf_counter()
            tree = compilable(build_tree(load_spec(SPEC)))
            t1 = time.perf_counter()
            table = compile_functions(tree)  # lazy: each Function is built when looked up
            for role in table:
                table[role]
            t2 = time.perf_counter()
            treespec.load(SPEC).compile()
            t3 = time.perf_counter()
            treespec.load(SPEC).compile()
            t4 = time.perf_counter()
        out["load"].append(t1 - t0)
        out["graph"].append(t2 - t1)
        out["cold"].append(t3 - t2)
        out["warm"].append(t4 - t3)
    os.environ.pop("TREESPEC_CACHE")
    return {k: statistics.median(v) for k, v in out.items()}


def obstacles_spec(k: int) -> str:
    """benchmarks/panda_reach_points.yaml without its obstacle, five control points, k spheres."""
    lines = [ln for ln in SPEC.read_text().splitlines()
             if not any(s in ln for s in ("_clear", "avoid_"))]
    text = "\n".join(lines) + "\n"
    nodes = [f"  {name}: {{parent: root, map: {{type: frame_point, frame: {frame}, "
             "offset: [0, 0, 0]}}" for name, frame in POINTS.items()]
    leaves = []
    for i in range(k):
        a = 2 * np.pi * i / k
        c = [round(float(0.6 * np.cos(a)), 4), round(float(0.6 * np.sin(a)), 4), 0.9]
        for cp in ("hand", "left_tip", "right_tip", *POINTS):
            nodes.append(f"  {cp}_o{i}: {{parent: {cp}, map: {{type: sphere_distance, "
                         f"center: {c}, radius: 0.05}}}}")
            leaves.append(f"  avoid_{cp}_o{i}: {{node: {cp}_o{i}, type: obstacle}}")
    text = text.replace("leaves:\n", "\n".join(nodes) + "\nleaves:\n" + "\n".join(leaves) + "\n")
    return text.replace("name: panda_reach", f"name: panda_5x{k}")


def obstacle_times(k: int, repeats: int) -> tuple[int, dict[str, float]]:
    from treespec.policy import compilable
    from treespec.spec import load_spec_text
    from treespec.tree import build_tree

    text = obstacles_spec(k)
    out: dict[str, list[float]] = {"tree": [], "export": []}
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.process_time()
            tree = compilable(build_tree(load_spec_text(text, "obstacles.yaml", SPEC.parent)))
            t1 = time.process_time()
            tree.compile(native=False).export_c(Path(tmp) / "out", build=False)
            t2 = time.process_time()
        out["tree"].append(t1 - t0)
        out["export"].append(t2 - t1)
    return len(tree.leaves), {key: statistics.median(v) for key, v in out.items()}


def build_variants(repeats: int) -> dict[str, dict[str, dict[str, float]]]:
    """{"gcc": ..., "call": ...}: the alternating results (see _timing) of building the
    Panda example's fast-path C in four ways, and of calling each library."""
    import subprocess

    import treespec
    from treespec.backend import native
    from treespec.backend.codegen import deployed_c
    from treespec.policy import compilable

    tree = compilable(treespec.load(SPEC))
    d = deployed_c(tree)
    fname = d.name + "_casadi_policy"
    text = native.native_source(fname, d.text, d.sizes, tree.robot.dof, tree.params.size)
    only = f"-D{native.POLICY_ONLY}"
    flags = {"whole text, -O2": ["-O2"], "policy only, -O2": ["-O2", only],
             "policy only, -O2 -fno-schedule-insns2 (now)": ["-O2", "-fno-schedule-insns2",
                                                              only],
             "policy only, -O1": ["-O1", only]}
    cc = native.compiler_command() or ["cc"]
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "policy.c"
        src.write_text(text)
        libs = {k: Path(tmp) / f"v{i}.so" for i, k in enumerate(flags)}

        def build(k):
            def run() -> float:
                t0 = time.perf_counter()
                subprocess.run([*cc, *flags[k], "-shared", "-fPIC", "-o", str(libs[k]),
                                str(src), "-lm"], check=True)
                return time.perf_counter() - t0
            return run

        gcc = alternate_timed({k: build(k) for k in flags}, max(repeats, 3))
        q = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.6])
        calls, outs = {}, []
        for k, lib in libs.items():
            f = native.NativeFunction(lib, fname, tree.robot.dof, tree.params.size,
                                      tree.robot.dof, tree.params.defaults)
            b = f.buffers()
            b.q[:] = q
            f.call(b, f.defaults_ptr)
            outs.append(b.out.copy())
            calls[k] = lambda f=f, b=b: f._one(b.pq, f.defaults_ptr, b.pout)
        for o in outs:  # the same policy every way
            assert np.abs(o - outs[0]).max() <= 1e-12 * max(1.0, np.abs(outs[0]).max())
        return {"gcc": gcc, "call": alternate(calls, 40, 50)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    panda = panda_times(args.repeats)
    n_leaves, obs = obstacle_times(64, args.repeats)
    rows = [("Panda example: YAML -> Tree (parse, validate, URDF)", f"{panda['load'] * 1e3:.1f} ms",
             ""),
            ("Panda example: Tree -> CasADi Functions (all of them)",
             f"{panda['graph'] * 1e3:.1f} ms", ""),
            ("Panda example: YAML -> callable policy, C fast path built cold (see below)",
             f"{panda['cold'] * 1e3:.1f} ms", "<= 500 ms"),
            ("Panda example: YAML -> callable policy, C fast path from the cache",
             f"{panda['warm'] * 1e3:.1f} ms", ""),
            (f"5 points x 64 obstacles ({n_leaves} leaves): YAML -> Tree", f"{obs['tree']:.2f} "
             "CPU-s", ""),
            ("5 points x 64 obstacles: Tree -> deployed C text (graph and code generation)",
             f"{obs['export']:.2f} CPU-s", ""),
            ("5 points x 64 obstacles: YAML -> C text", f"{obs['tree'] + obs['export']:.2f} CPU-s",
             "<= 3 CPU-s")]
    lines = ["| what | measured (median) | goal |", "|---|---|---|"]
    for what, value, goal in rows:
        lines.append(f"| {what} | {value} | {goal} |")
        print(f"{what:78s} {value:>12s}  {goal}")
    variants = build_variants(args.repeats)
    lines += ["", "The Panda example's fast-path C, built four ways (ratios to the first: "
              "median of rounds, 10th-90th percentile):", "",
              "| build | compiler wall time | ratio | call (ctypes, one state) | ratio |",
              "|---|---|---|---|---|"]
    for k, g in variants["gcc"].items():
        c = variants["call"][k]
        line = (f"| {k} | {g['s'] * 1e3:.0f} ms | {g['ratio']:.2f} ({g['p10']:.2f}-"
                f"{g['p90']:.2f}) | {c['s'] * 1e6:.2f} us | {c['ratio']:.2f} ({c['p10']:.2f}-"
                f"{c['p90']:.2f}) |")
        lines.append(line)
        print(line)
    block = (f"`python benchmarks/bench_compile.py --repeats {args.repeats}` on "
             f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load:.1f} (before) / "
             f"{os.getloadavg()[0]:.1f} (after); each Panda run in its own empty cache.\n\n"
             + "\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_compile", block, "Performance")


if __name__ == "__main__":
    main()
