"""Benchmark: a Panda kept off a scene by one collision leaf, and how it scales.

Part 1: the Panda with spheres fitted to its moving links (``treespec spheres``)
against 4 boxes and 2 spheres, plus an attractor and joint limits: YAML ->
compiled C (graph building and gcc, measured separately), the exported C's
call time at plain -O2, and ``policy(q)`` from Python beside the Panda
example's.

Part 2: call time, graph-building time, gcc time and C size against the number
of (sphere, object) pairs, from 1 to ``--max-pairs``, with the fitted exponent
of call time ~ pairs^k.

Every exported program (part 1's and part 2's) runs its own ``--bench`` loop for
``--block`` calls per round, all of them alternating for ``--rounds`` rounds
(the order reversed every other round); reported are the medians of rounds and
the per-round ratios to the 1-pair build. Writes the ``bench_collision`` block of
docs/performance.md.

Usage: python benchmarks/bench_collision.py [--max-pairs 500] [--rounds 21] [--block 500]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import tempfile
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from _report import write_block
from _timing import alternate, alternate_timed, example_block

import treespec
from treespec.spec.models import UrdfRobotSpec
from treespec.spec.source import SourceMap
from treespec.tree.geometry.spheres import bodies_yaml, fit_robot
from treespec.tree.robot import build_urdf_robot

ROOT = Path(__file__).resolve().parents[1]
Q = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785]
OBJECTS = {
    "shelf": "{type: box, size: [0.4, 0.3, 0.02], position: [0.55, 0.0, 0.3]}",
    "wall": "{type: box, size: [0.02, 0.6, 0.5], position: [0.75, 0.0, 0.35]}",
    "post": "{type: box, size: [0.05, 0.05, 0.6], position: [0.4, 0.35, 0.3]}",
    "lid": "{type: box, size: [0.3, 0.3, 0.02], position: [0.3, -0.4, 0.7]}",
    "ball": "{type: sphere, radius: 0.05, position: [0.3, -0.3, 0.5]}",
    "lamp": "{type: sphere, radius: 0.08, position: [0.1, 0.5, 0.8]}",
}
MORE = {  # part 2 only, to reach 500 pairs (and the other two shapes)
    "pipe": "{type: cylinder, radius: 0.04, length: 0.5, position: [-0.3, 0.4, 0.4], "
            "rpy: [1.57, 0, 0]}",
    "rail": "{type: capsule, radius: 0.03, length: 0.6, position: [0.2, -0.5, 0.2], "
            "rpy: [0, 1.57, 0]}",
}
ALL = {**OBJECTS, **MORE}


def spec_text(bodies: list[str], objects: list[str]) -> str:
    scene = "\n".join(f"  {n}: {ALL[n]}" for n in objects)
    return textwrap.dedent("""
        treespec: 1
        name: scene
        include: [arm.yaml]
        robot:
          urdf: panda
          joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
                   panda_joint6, panda_joint7]
          locked: {panda_finger_joint1: 0.04}
        nodes:
          tip: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
        leaves:
          reach: {node: tip, type: attractor, goal: [0.5, 0.0, 0.45]}
          limits: {node: root, type: joint_limits}
        """) + f"  keep_out: {{type: collision, bodies: [{', '.join(bodies)}], obstacles: " \
        f"[{', '.join(objects)}]}}\nscene:\n{scene}\n"


def build(folder: Path, text: str) -> dict:
    """Graph, gcc and call figures of one spec (its C example at plain -O2)."""
    (folder / "spec.yaml").write_text(text)
    t0 = time.perf_counter()
    tree = treespec.load(folder / "spec.yaml")
    policy = tree.compile(native=False)
    result = policy.export_c(folder / "c", build=False)
    graph = time.perf_counter() - t0
    t1 = time.perf_counter()
    subprocess.run(["cc", "-std=c99", "-O2", "-o", str(folder / "bench"),
                    str(folder / "c" / "example_main.c"), str(folder / "c" / "scene.c"), "-lm"],
                   check=True, capture_output=True)
    gcc = time.perf_counter() - t1
    size = sum(f.stat().st_size for f in result.files if f.suffix == ".c")
    return {"pairs": len(tree.groups["keep_out"].pairs), "graph_s": graph, "gcc_s": gcc,
            "c_kb": size / 1024, "binary": folder / "bench", "tree": tree}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-pairs", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=21)
    ap.add_argument("--block", type=int, default=500, help="calls per block")
    args = ap.parse_args()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# {platform.machine()} {platform.processor()}, {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, load {load}")
    robot = build_urdf_robot(UrdfRobotSpec(urdf="panda"), Path("."), SourceMap("b"))
    t0 = time.perf_counter()
    fits = fit_robot(robot)
    print(f"spheres fitted in {time.perf_counter() - t0:.1f} s")
    moving = [f for f in fits if f.link not in ("panda_link0", "panda_link1")]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        os.environ["TREESPEC_CACHE"] = str(folder / "cache")  # every C build counted, cold
        probe = replace(moving[-1], spheres=moving[-1].spheres[:1])
        arm = bodies_yaml(moving) + bodies_yaml([probe]).split("bodies:\n", 1)[1].replace(
            f"  {probe.link}:", "  probe:", 1)  # each spec's folder gets it (include:)
        links = [f.link for f in moving]
        rows = []
        sphere_list = [(f.link, len(f.spheres)) for f in moving]
        for target in (1, 10, 30, 100, args.max_pairs):
            bodies, objs, count = _subset(sphere_list, target) if target > 1 else \
                (["probe"], ["shelf"], 1)
            sub = folder / f"p{target}"
            sub.mkdir()
            (sub / "arm.yaml").write_text(arm)
            rows.append(build(sub, spec_text(bodies, objs)))
        (folder / "full").mkdir()
        (folder / "full" / "arm.yaml").write_text(arm)
        full = build(folder / "full", spec_text(links, list(OBJECTS)))
        full["label"] = f"{full['pairs']} pairs (6 objects)"
        for r in rows:
            r["label"] = f"{r['pairs']} pairs"
        timed = alternate_timed({r["label"]: (lambda b=r["binary"]: example_block(b, args.block, Q))
                                 for r in [*rows, full]}, args.rounds)
        policy = full["tree"].compile()
        example = treespec.load(ROOT / "benchmarks" / "panda_reach_points.yaml").compile()
        q = np.array(Q)
        py = alternate({"panda_reach policy(q)": lambda: example(q),
                        "collision policy(q)": lambda: policy(q)}, 40, 50)
    spheres = sum(len(f.spheres) for f in moving)
    ft, cp = timed[full["label"]], py["collision policy(q)"]
    lines = ["| what | measured | goal |", "|---|---|---|",
             f"| {full['pairs']} pairs ({spheres} spheres x 6 objects): YAML -> C text | "
             f"{full['graph_s']:.1f} s | |",
             f"| {full['pairs']} pairs: gcc -O2 | {full['gcc_s']:.1f} s ({full['c_kb']:.0f} kB of "
             f"C) | YAML -> compiled C <= 5 s: {full['graph_s'] + full['gcc_s']:.1f} s |",
             f"| {full['pairs']} pairs: exported C at plain -O2 | {ft['s'] * 1e6:.2f} us per call "
             f"| <= 10 us |",
             f"| {full['pairs']} pairs: `policy(q)` from Python | "
             f"{cp['s'] * 1e6:.2f} us ({cp['ratio']:.2f}x the Panda example's, "
             f"{cp['p10']:.2f}-{cp['p90']:.2f}) | <= 15 us |",
             "", "| pairs | graph (s) | gcc (s) | C (kB) | ns per call (median of rounds) | "
             "ratio to 1 pair (10th-90th percentile) |", "|---|---|---|---|---|---|"]
    for r in rows:
        t = timed[r["label"]]
        lines.append(f"| {r['pairs']} | {r['graph_s']:.2f} | {r['gcc_s']:.2f} | "
                     f"{r['c_kb']:.0f} | {t['s'] * 1e9:,.0f} | {t['ratio']:.2f} "
                     f"({t['p10']:.2f}-{t['p90']:.2f}) |")
    P = np.array([r["pairs"] for r in rows], float)
    k = np.polyfit(np.log(P[1:]), np.log([timed[r["label"]]["s"] for r in rows[1:]]), 1)[0]
    grow = rows[-1]["graph_s"] / max(rows[1]["graph_s"], 1e-9)
    build_grow = (rows[-1]["graph_s"] + rows[-1]["gcc_s"]) / (rows[1]["graph_s"] + rows[1]["gcc_s"])
    lines += ["", f"Call time ~ pairs^{k:.2f} (fit over {rows[1]['pairs']}-{rows[-1]['pairs']} "
              f"pairs; goal <= 1.1); from {rows[1]['pairs']} to {rows[-1]['pairs']} pairs the "
              f"build (graph and gcc) grows {build_grow:.1f}x (graph alone {grow:.1f}x) and the C "
              f"{rows[-1]['c_kb'] / rows[1]['c_kb']:.1f}x (goal <= 2x from 10 to 500)."]
    print("\n".join(lines))
    block = (f"`python benchmarks/bench_collision.py --max-pairs {args.max_pairs} --rounds "
             f"{args.rounds} --block {args.block}` on {platform.machine()}, {os.cpu_count()} "
             f"cores, {time.strftime('%Y-%m-%d %H:%M')}, load average {load} (before) / "
             f"{' '.join(f'{x:.2f}' for x in os.getloadavg())} (after); spheres fitted in the "
             "run; every C build cold.\n\n" + "\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_collision", block, "Performance")


def _time(policy, q, n: int = 50) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        policy(q)
    return (time.perf_counter() - t0) / n


def _subset(spheres: list[tuple[str, int]], target: int):
    """Bodies and objects giving about ``target`` pairs (objects first, then bodies)."""
    names = list(ALL)
    for n_obj in range(1, len(names) + 1):
        bodies, total = [], 0
        for link, n in spheres:
            if total * n_obj >= target:
                break
            bodies.append(link)
            total += n
        if total * n_obj >= target or n_obj == len(names):
            return bodies, names[:n_obj], total * n_obj
    return [s for s, _ in spheres], names, 0


if __name__ == "__main__":
    main()
