"""Benchmark: a Panda kept off a scene by one collision leaf, and how it scales.

Part 1: the Panda with spheres fitted to its moving links (``treespec spheres``)
against 4 boxes and 2 spheres, plus an attractor and joint limits: YAML ->
compiled C (graph building and gcc, measured separately), the exported C's
call time at plain -O2 (its example's --bench, blocks of calls alternating
with the hand-designed example's), and ``policy(q)`` from Python.

Part 2: call time, graph-building time, gcc time and C size against the number
of (sphere, object) pairs, from 1 to ``--max-pairs``, with the fitted exponent
of call time ~ pairs^k.

Usage: python benchmarks/bench_collision.py [--max-pairs 200]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import tempfile
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import treespec
from treespec.spec.models import UrdfRobotSpec
from treespec.spec.source import SourceMap
from treespec.tree.geometry.spheres import bodies_yaml, fit_robot
from treespec.tree.robot import build_urdf_robot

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


def call_ns(binary: Path, rounds: int = 30) -> float:
    """Median ns per call over rounds of the example's own timing loop (20,000 calls)."""
    q = [str(v) for v in Q]
    out = []
    for _ in range(rounds):
        proc = subprocess.run([str(binary), "--bench", "20000", *q], capture_output=True,
                              text=True, check=True)
        out.append(float(proc.stdout.split()[0]))
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-pairs", type=int, default=500)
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
        (folder / "arm.yaml").write_text(bodies_yaml(moving) + bodies_yaml(
            [probe]).split("bodies:\n", 1)[1].replace(f"  {probe.link}:", "  probe:", 1))
        links = [f.link for f in moving]
        full = build(folder, spec_text(links, list(OBJECTS)))
        ns = call_ns(full["binary"])
        policy = full["tree"].compile()
        q = np.array(Q)
        reps = [min(_time(policy, q) for _ in range(5)) for _ in range(5)]
        print(f"Panda, {sum(len(f.spheres) for f in moving)} spheres x 6 objects = "
              f"{full['pairs']} pairs: graph {full['graph_s']:.1f} s, gcc {full['gcc_s']:.1f} s, "
              f"C {full['c_kb']:.0f} kB, exported C at -O2 {ns / 1000:.2f} us per call, "
              f"policy(q) from Python {statistics.median(reps) * 1e6:.2f} us")
        print("pairs  graph_s  gcc_s   c_kB   ns_per_call")
        rows = []
        sphere_list = [(f.link, len(f.spheres)) for f in moving]
        for target in (1, 10, 30, 100, args.max_pairs):
            bodies, objs, count = _subset(sphere_list, target) if target > 1 else \
                (["probe"], ["shelf"], 1)
            r = build(folder, spec_text(bodies, objs))
            r["ns"] = call_ns(r["binary"], 10)
            rows.append(r)
            print(f"{r['pairs']:5d}  {r['graph_s']:7.2f}  {r['gcc_s']:5.2f}  {r['c_kb']:6.0f}  "
                  f"{r['ns']:11.0f}")
        P = np.array([r["pairs"] for r in rows], float)
        k = np.polyfit(np.log(P[1:]), np.log([r["ns"] for r in rows[1:]]), 1)[0]
        print(f"fitted exponent of call time in pairs (10 and up): {k:.2f}")
        grow = rows[-1]["graph_s"] / max(rows[1]["graph_s"], 1e-9)
        print(f"graph time from {rows[1]['pairs']} to {rows[-1]['pairs']} pairs: x{grow:.1f}; "
              f"C size x{rows[-1]['c_kb'] / rows[1]['c_kb']:.1f}")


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
