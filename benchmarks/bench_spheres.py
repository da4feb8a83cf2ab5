"""Benchmark: ``treespec spheres`` on every arm that example-robot-data ships.

Each robot is fitted in a fresh process (``fit_robot`` with the command's defaults:
overshoot 0.02 m, coverage 0.99), which reports its CPU time and peak memory
(``getrusage``); the figures are the ones the command prints, measured on the URDF's
own collision meshes, plus an independent re-measurement of the result with fresh
random samples: coverage on 20,000 new surface samples per link, overshoot from 1,000
points per sphere. Writes the ``bench_spheres`` block of docs/performance.md. Goal (issue
31): every arm <= 30 CPU-s and <= 2 GiB, coverage >= 0.99, overshoot within the bound.

    python benchmarks/bench_spheres.py [--robots panda,so101]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from _report import write_block

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("panda", "ur3", "ur5", "ur10", "ur5_gripper", "xarm7", "so100", "so101", "z1",
        "talos_left_arm", "baxter")
CHILD = """
import json, resource, sys, time
import numpy as np
from treespec.cli import _robot_of
from treespec.tree.geometry.spheres import (coverage_of, fit_robot, link_pieces,
                                            measured_overshoot, sample_surface)
robot = _robot_of(sys.argv[1])
fits = fit_robot(robot)
use = resource.getrusage(resource.RUSAGE_SELF)
cpu = use.ru_utime + use.ru_stime  # the whole command so far: imports, meshes, the fit
peak = use.ru_maxrss * 1024  # the same span, not the check below
pieces = link_pieces(robot)
rng = np.random.default_rng(1)
check = [(coverage_of(f, sample_surface(pieces[f.link], 20000, rng)),
          measured_overshoot(f, pieces[f.link], rng, 1000)) for f in fits]
print(json.dumps({"cpu": cpu, "peak": peak, "links": len(fits),
                  "triangles": sum(f.triangles for f in fits),
                  "spheres": sum(len(f.spheres) for f in fits),
                  "coverage": min(f.coverage for f in fits),
                  "overshoot": max(f.overshoot for f in fits),
                  "check_coverage": min(c for c, _ in check),
                  "check_overshoot": max(o for _, o in check),
                  "worst_links": sorted(((f.overshoot, f.link) for f in fits))[-1:]}))
"""


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", default=",".join(ARMS))
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    rows = []
    env = dict(os.environ, OMP_NUM_THREADS="1")
    for name in args.robots.split(","):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", CHILD, name], capture_output=True,
                              text=True, env=env, cwd=ROOT)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            rows.append(f"| {name} | failed: {proc.stderr.strip().splitlines()[-1][:80]} "
                        "| | | | | | | |")
            print(rows[-1], flush=True)
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        met = (r["cpu"] <= 30 and r["peak"] <= 2 << 30 and r["check_coverage"] >= 0.99
               and r["check_overshoot"] <= 0.02)
        rows.append(f"| {name} | {r['triangles']:,} | {r['links']} | {r['spheres']} | "
                    f"{r['cpu']:.1f} s ({wall:.1f} s wall) | {r['peak'] / 2**20:.0f} MiB | "
                    f"{r['coverage']:.4f} / {r['check_coverage']:.4f} | "
                    f"{r['overshoot'] * 100:.2f} / {r['check_overshoot'] * 100:.2f} cm "
                    f"({r['worst_links'][0][1]}) | {'yes' if met else 'no'} |")
        print(rows[-1], flush=True)
    block = (f"`python benchmarks/bench_spheres.py` on {platform.machine()}, "
             f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}, load average "
             f"{load_before:.1f} (before); one fresh process per robot, one thread; the "
             "process's CPU time up to the end of `fit_robot` (imports, loading the meshes, "
             "the fit with its own checks) and its peak memory over the same span; "
             "coverage is the smallest over the links (the fit's 10,000 samples / 20,000 "
             "fresh ones), overshoot the "
             "largest (the fit's 200 points per sphere / 1,000 fresh ones), on the URDF's "
             "collision meshes.\n\n"
             "| robot | triangles | links | spheres | CPU | peak memory | coverage | "
             "overshoot (worst link) | goals met |\n|---|---|---|---|---|---|---|---|---|\n"
             + "\n".join(rows) + f"\n\nLoad average after: {os.getloadavg()[0]:.1f}.")
    write_block(ROOT / "docs" / "performance.md", "bench_spheres", block,
                "treespec performance")


if __name__ == "__main__":
    main()
