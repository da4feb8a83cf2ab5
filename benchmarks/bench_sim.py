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
    from treespec.apps.sim import PENETRATION, mujoco_penetrations, simulate, violations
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
                    ok, bad, first, ticks, track, torque, secs = 0, 0, 0, 0, 0.0, 0.0, \
                        {"physics": 0.0, "policy": 0.0, "loop": 0.0}
                    effort = np.array([12.0 if i >= 4 else 87.0 for i in range(7)])
                    for r in runs:
                        from treespec.apps.metrics import goal_errors, within_limits

                        errors = goal_errors(policy, t, r.q[-1])
                        deep = any(c["with"] == "scene" and c["depth"] > PENETRATION
                                   for c in r.contacts)
                        ok += (all(e <= TOLERANCE for e in errors.values()) and not deep and
                               r.unstable_at is None and within_limits(t.robot, r.q))
                        v = violations(r.qd_cmd, policy.command_limits, 1000.0)
                        bad += max(v.values())
                        first += int(max(violations(r.qd_cmd[:1], policy.command_limits,
                                                    1000.0).values()) > 0)
                        ticks += len(r.t)
                        track = max(track, float(np.nanmax(np.abs(r.qd - r.qd_cmd))))
                        torque = max(torque, float(np.nanmax(np.abs(r.tau) / effort)))
                        for k in secs:
                            secs[k] += r.seconds[k]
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
