"""Benchmark: the bundled Panda tasks in treespec sim, beside their kinematic rollouts.

Each task from its 10 novel starts (apps.tasks.novel_starts), 8 s at 1 kHz, the spec's
libfranka limits, the exported C step (or the Python one where the limiter is off, as
the C always limits); latency 0 and 2 ticks; limiter on and off. The policy is the
hand-designed default, and with ``--weights DIR`` also ``DIR/<task>/weights.safetensors``
(``treespec train`` output). Per row: kinematic success (evaluate's, RK4 at 0.01 s),
simulated success (MuJoCo's contacts on the meshes), command-limit violations per
1,000 ticks (and how many on the first tick), the worst tracking error, the peak
torque fraction, the real-time factor of the loop, and the split of a tick's time
(physics, step, loop). Writes the ``bench_sim`` block of docs/sim.md.

    python benchmarks/bench_sim.py [--tasks placing1,inspection] [--weights DIR]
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
TASKS = ("placing1", "placing2", "inspection")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--starts", type=int, default=10)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--weights", type=Path, default=None)
    args = parser.parse_args()
    import treespec
    from treespec.apps.metrics import success_from
    from treespec.apps.rollout import rollout
    from treespec.apps.scene import CollisionChecker
    from treespec.apps.sim import (
        PENETRATION,
        mujoco_penetrations,
        run_metrics,
        simulate,
        violations,
    )
    from treespec.apps.tasks import TOLERANCE, novel_starts
    from treespec.tree import hand_designed

    load_before = os.getloadavg()[0]
    rows, agree = [], []
    for name in args.tasks.split(","):
        tree = treespec.load(ROOT / "tasks" / f"{name}.yaml")
        policies = [("default", hand_designed(tree))]
        if args.weights is not None:
            policies.append(("end_to_end", tree))
        starts = novel_starts(name, tree, args.starts)
        for label, t in policies:
            weights = args.weights / name / "weights.safetensors" if label != "default" \
                else None
            policy = t.compile(weights=weights)
            checker = CollisionChecker.from_tree(t)
            kin = success_from(policy, t, starts, args.duration, 0.01, TOLERANCE, checker)
            kin_rate = float(np.mean([o.success for o in kin]))
            # MuJoCo's contacts against treespec's check, state by state along the
            # kinematic rollouts (every 5th state)
            traj = rollout(policy, starts, args.duration, 0.01, "rk4")[::5]
            states = traj.reshape(-1, traj.shape[-1])
            if label == "default":  # and random states within the joint limits, once a task
                lo, hi = t.robot.lower, t.robot.upper
                states = np.concatenate([states, np.random.default_rng(0).uniform(
                    lo, hi, (2000, len(lo)))])
            ours = np.array([checker.collides(q) for q in states])
            theirs = mujoco_penetrations(t, states) > PENETRATION
            agree.append((name, label, len(states), int(ours.sum()), int(theirs.sum()),
                          int((theirs & ~ours).sum()), int((ours & ~theirs).sum())))
            print(agree[-1], flush=True)
            for latency in (0, 2):
                for limited in (True, False):
                    backend = "c" if limited else "python"
                    runs = simulate(t, policy, starts, args.duration, 1000.0, latency, backend,
                                    limited)
                    judged = [run_metrics(t, policy, r, 1000.0, TOLERANCE) for r in runs]
                    ok = sum(m["success"] for m in judged)
                    bad = sum(max(m["violations"].values()) for m in judged)
                    first = sum(int(max(violations(r.qd_cmd[:1], policy.command_limits,
                                                   1000.0).values()) > 0) for r in runs)
                    ticks = sum(len(r.t) for r in runs)
                    track = max(m["tracking_error"] for m in judged)
                    torque = max(m["peak_torque_fraction"] for m in judged)
                    secs = {k: sum(r.seconds[k] for r in runs)
                            for k in ("physics", "policy", "loop")}
                    total = sum(secs.values())
                    rows.append((name, label, latency, limited, kin_rate, ok / len(runs),
                                 1000.0 * bad / ticks, first, track, torque,
                                 ticks / 1000.0 / total,
                                 {k: 1e6 * x / ticks for k, x in secs.items()}))
                    print(rows[-1], flush=True)
    lines = [f"`python benchmarks/bench_sim.py` on {platform.machine()}, {os.cpu_count()} "
             f"cores, {time.strftime('%Y-%m-%d %H:%M')}, load average {load_before:.1f} "
             f"(before); each task from its {args.starts} novel starts, {args.duration:g} s "
             "at 1 kHz, libfranka's limits (the tasks' robot.limits), the C step where "
             "limited (the Python one otherwise); a tick's time in microseconds.", "",
             "| task | policy | latency | limiter | kinematic success | sim success | "
             "violations / 1,000 ticks | starts breaking a limit on tick 1 | worst tracking "
             "error (rad/s) | peak torque / limit | real-time factor | physics / step / "
             "loop (us) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (name, label, latency, limited, kin, sim, bad, first, track, torque, rtf,
         split) in rows:
        lines.append(f"| {name} | {label} | {latency} | {'on' if limited else 'off'} | "
                     f"{kin:.0%} | {sim:.0%} | {bad:.3g} | {first} | {track:.3g} | "
                     f"{torque:.2f} | {rtf:.1f} | {split['physics']:.0f} / "
                     f"{split['policy']:.0f} / {split['loop']:.0f} |")
    lines += ["", "MuJoCo's contacts (deeper than 1 mm) against treespec's check (coal on the "
              "URDF's meshes), state by state along the kinematic rollouts (every 5th state "
              "of RK4 at 0.01 s; with the default's rows, 2,000 random states within the "
              "joint limits):", "",
              "| task | policy | states | treespec: collision | MuJoCo: contact | MuJoCo "
              "only | treespec only |", "|---|---|---|---|---|---|---|"]
    lines += [f"| {a} | {b} | {n:,} | {o} | {m} | {mo} | {oo} |"
              for a, b, n, o, m, mo, oo in agree]
    write_block(ROOT / "docs" / "sim.md", "bench_sim", "\n".join(lines),
                "Deploying on a robot: bounded velocities, rate limits, simulation")


if __name__ == "__main__":
    main()
