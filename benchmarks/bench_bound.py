"""Benchmark: the raw policy's velocity against the robot's velocity limits.

For each bundled Panda task (hand-designed default; the bound is the same function for
learned leaves), 10,000 random joint states: uniform within the joint limits, a tenth of
them up to 0.1 rad past a limit, and the states that lie inside a scene object (the
collision leaf's signed distance < 0) counted apart. Reports the largest
``|qd_i| / vmax_i`` over all states, the states whose result is not finite, and the
same figure without the bound (the paper's resolve, from the tree's root terms), so the
bound's effect is measured beside it. Writes the ``bench_bound`` block of docs/sim.md.
Goal (issue 32): every state within the limits, none non-finite.

    python benchmarks/bench_bound.py [--states 10000]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
from _report import write_block

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("tasks/placing1.yaml", "tasks/placing2.yaml", "tasks/inspection.yaml",
         "examples/panda_reach.yaml", "examples/panda_collision.yaml")


def _states(tree, n: int, rng) -> np.ndarray:
    lo, hi = tree.robot.lower, tree.robot.upper
    Q = rng.uniform(lo, hi, (n, tree.robot.dof))
    past = rng.random(n) < 0.1
    side = rng.random((n, tree.robot.dof)) < 0.5
    over = rng.uniform(0, 0.1, (n, tree.robot.dof))
    Q[past] = np.where(side[past], lo - over[past], hi + over[past])
    return Q


def _inside(policy, tree, Q) -> np.ndarray:
    inside = np.zeros(len(Q), bool)
    for name in tree.groups:
        f = policy.functions[f"distances_{name}"]
        P = tree.params.defaults
        d = np.asarray(f.map(len(Q))(Q.T, P)[0]).T
        inside |= (d < 0).any(1)
    return inside


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--states", type=int, default=10_000)
    args = parser.parse_args()
    import treespec

    load_before = os.getloadavg()[0]
    rng = np.random.default_rng(0)
    rows = []
    for task in TASKS:
        tree = treespec.load(ROOT / task)
        policy = tree.compile(native=False)
        Q = _states(tree, args.states, rng)
        qd, status = policy.batch_status(Q)
        status = np.zeros(len(Q), int) if status is None else status
        vmax = policy.command_limits["velocity"]
        ratio = (np.abs(qd) / vmax).max(1)
        terms = policy.functions["terms"].map(len(Q))
        M, p = (np.asarray(x) for x in terms(Q.T, tree.params.defaults))
        d = tree.robot.dof
        M = M.T.reshape(len(Q), d, d) + tree.regularization * np.eye(d)
        with np.errstate(all="ignore"):
            raw = np.linalg.solve(M, p.T[:, :, None])[:, :, 0]
        raw_ratio = (np.abs(raw) / vmax).max(1)
        inside = _inside(policy, tree, Q)
        rows.append((task, len(Q), int(inside.sum()), float(ratio.max()),
                     float(ratio[inside].max()) if inside.any() else float("nan"),
                     int((status != 0).sum()), float(np.nanmax(raw_ratio)),
                     float(np.nanmax(raw_ratio[inside])) if inside.any() else float("nan"),
                     int((ratio > 1).sum())))
        print(rows[-1], flush=True)
    lines = [f"`python benchmarks/bench_bound.py --states {args.states}` on "
             f"{platform.machine()}, {os.cpu_count()} cores, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load_before:.1f}; random "
             "joint states (a tenth up to 0.1 rad past a joint limit), the hand-designed "
             "policy with the spec's defaults; `max |qd|/vmax` is the largest over the "
             "joints and states, `inside` the states inside a scene object.", "",
             "| task | states | inside | max \\|qd\\|/vmax | inside: max | not finite | "
             "over the limit | without the bound: max | inside: max |",
             "|---|---|---|---|---|---|---|---|---|"]
    for task, n, ins, r, ri, bad, raw, rawi, over in rows:
        lines.append(f"| {task} | {n:,} | {ins:,} | {r:.6f} | {ri:.6f} | {bad} | {over} | "
                     f"{raw:.3g} | {rawi:.3g} |")
    write_block(ROOT / "docs" / "sim.md", "bench_bound", "\n".join(lines),
                "Deploying on a robot: bounded velocities, rate limits, simulation")


if __name__ == "__main__":
    main()
