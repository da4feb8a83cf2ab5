"""Benchmark: what the input checks cost a call, against a checkout without them.

Two worker processes, one importing treespec from this checkout and one from
``--baseline`` (another checkout, e.g. ``git worktree add /tmp/base <commit>``),
each compile the Panda example. The parent asks them in turn for one short
block of calls (50 single calls, or 5 batches of 1000 states) and takes the
ratio of each round's two block times; it reports the median and the 10th and
90th percentiles of those ratios, so preemption on a busy machine lands in a
few rounds instead of in the figure. Both workers are pinned to the same core
(cores of a shared machine differ in load from moment to moment).

Usage: python benchmarks/bench_checks.py --baseline /tmp/base [--rounds 200]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "benchmarks" / "panda_reach_points.yaml"

WORKER = r"""
import os, sys, time
if hasattr(os, "sched_setaffinity"):  # both workers on one core: the same core's speed
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
import numpy as np
import treespec
policy = treespec.load(sys.argv[1]).compile()
rng = np.random.default_rng(0)
Q = rng.uniform(-1, 1, (50, policy.dof)) * 0.5
B = rng.uniform(-1, 1, (1000, policy.dof)) * 0.5
target = np.array([0.5, 0.1, 0.4])
def one():
    for q in Q:
        policy(q)
def params():
    for q in Q:
        policy(q, target=target)
def batch():
    for _ in range(5):
        policy.batch(B)
blocks = {"one": one, "params": params, "batch": batch}
print(policy.backend, flush=True)
for line in sys.stdin:
    fn = blocks[line.strip()]
    t0 = time.perf_counter()
    fn()
    print(time.perf_counter() - t0, flush=True)
"""

CALLS = {"one": 50, "params": 50, "batch": 5 * 1000}  # calls (states) per block


def start(path: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(path), OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", WORKER, str(SPEC)], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    backend = proc.stdout.readline().strip()
    if backend != "c":
        sys.exit(f"{path}: the policy runs on '{backend}', not the C path")
    return proc


def block(proc: subprocess.Popen, what: str) -> float:
    proc.stdin.write(what + "\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def percentile(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="a checkout without the checks")
    ap.add_argument("--rounds", type=int, default=200)
    args = ap.parse_args()
    workers = {"checked": start(ROOT), "baseline": start(args.baseline)}
    print(f"# {platform.node()} {platform.machine()} {platform.processor() or ''}, "
          f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"# baseline {args.baseline}, {args.rounds} rounds per variant, alternating")
    for what, n in CALLS.items():
        for proc in workers.values():  # warm-up block
            block(proc, what)
        ratios, times = [], {k: [] for k in workers}
        for r in range(args.rounds):
            order = list(workers) if r % 2 == 0 else list(reversed(workers))
            t = {k: block(workers[k], what) for k in order}
            for k in workers:
                times[k].append(t[k] / n)
            ratios.append(t["checked"] / t["baseline"])
        med = {k: statistics.median(v) * 1e6 for k, v in times.items()}
        print(f"{what:7s} checked {med['checked']:8.3f} us  baseline {med['baseline']:8.3f} us"
              f"  ratio median {statistics.median(ratios):.3f} (p10 {percentile(ratios, 0.1):.3f},"
              f" p90 {percentile(ratios, 0.9):.3f})")
    print(f"# load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for proc in workers.values():
        proc.stdin.close()
        proc.wait()


if __name__ == "__main__":
    main()
