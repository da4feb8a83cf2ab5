"""Benchmark: what a call of the Panda example's policy costs (benchmarks/bench_compile.py
has what it costs to get there).

Side by side in one run, on this machine:
  * a single call from Python: the policy (ctypes into compiled C) with the
    defaults, with a parameter by name and with prepared parameters, the raw
    ctypes call with preset buffers (the floor), the CasADi Function call, the
    CasADi backend, and Pinocchio's forward kinematics + the same three frame
    Jacobians through its Python API, the reference for what one call may cost.
    These alternate in short blocks (``--block`` calls of each per round,
    ``--rounds`` rounds, the order reversed every other round), so preemption on a
    shared machine lands in single rounds: the medians and the 10th-90th
    percentiles of the per-round ratios to ``policy(q)`` are reported;
  * batched throughput (states per second), on one thread and on every CPU
    (``policy.threads``), alternating in 12 rounds.
Writes the ``bench_call`` block of docs/performance.md.

    python benchmarks/bench_call.py [--rounds 60] [--block 50]
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from _report import write_block
from _timing import alternate, arguments

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "benchmarks" / "panda_reach_points.yaml"


def timeit(fn, number: int, repeat: int = 7) -> float:
    """Median seconds per call over ``repeat`` rounds of ``number`` calls."""
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter() - t0) / number)
    return statistics.median(rounds)


def main() -> None:
    import treespec
    from treespec.backend.native import usable_cpus

    args, load = arguments(60, 50)
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
               f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}")
    print("machine:", machine)
    tree = treespec.load(SPEC)
    policy = tree.compile()
    vm = tree.compile(native=False)
    rng = np.random.default_rng(0)
    q = rng.uniform(tree.robot.lower + 0.1, tree.robot.upper - 0.1)
    f = policy.functions["policy"]
    P = tree.params.defaults
    native = policy._native
    b = native.buffers()
    b.q[:] = q
    one, args_raw = native._one, (b.pq, native.defaults_ptr, b.pout)
    prepared = policy.parameters(target=[0.4, 0.2, 0.3])

    model = tree.robot.model
    data = model.createData()
    qp = tree.robot.pinocchio_q(q)
    fids = [tree.robot.frame_id(n) for n in ("panda_hand", "panda_leftfinger", "panda_rightfinger")]

    def pinocchio_fk_jacobians():
        pin.forwardKinematics(model, data, qp)
        pin.computeJointJacobians(model, data, qp)
        for fid in fids:
            pin.updateFramePlacement(model, data, fid)
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    variants = {
        "`policy(q)` from Python (ctypes into the generated C)": lambda: policy(q),
        "`policy(q, target=[...])` (checks and packs the parameter)":
            lambda: policy(q, target=[0.4, 0.2, 0.3]),
        "`policy(q, P)`, P = `policy.parameters(target=[...])`": lambda: policy(q, prepared),
        "raw ctypes call with preset buffers (the floor)": lambda: one(*args_raw),
        "CasADi `Function` call (SX virtual machine)": lambda: f(q, P),
        "`policy(q)` with the CasADi backend (no C compiler)": lambda: vm(q),
        "Pinocchio Python: FK + the 3 frame Jacobians": pinocchio_fk_jacobians,
    }
    single = alternate(variants, args.rounds, args.block)

    Q = rng.uniform(tree.robot.lower + 0.1, tree.robot.upper - 0.1, size=(200_000, 7))

    def batch_on(threads):
        def run():
            policy.threads = threads
            policy.batch(Q)
        return run

    cpus = usable_cpus()
    batches = alternate({"one thread": batch_on(1), "all": batch_on(None)}, 12, 1)
    policy.threads = None
    t_batch = batches["one thread"]["s"] / len(Q)
    t_all = batches["all"]["s"] / len(Q)
    fmap = f.map(10_000, "serial")
    Qs = Q[:10_000].T.copy()
    t_map = timeit(lambda: fmap(Qs, P), 1, repeat=5) / 10_000

    lines = ["| what | measured | ratio to `policy(q)` (median of rounds, 10th-90th "
             "percentile) |", "|---|---|---|"]
    for name, r in single.items():
        lines.append(f"| {name} | {r['s'] * 1e6:.2f} us | {r['ratio']:.2f} "
                     f"({r['p10']:.2f}-{r['p90']:.2f}) |")
        print(f"{name:62s} {r['s'] * 1e6:8.2f} us  {r['ratio']:6.2f} "
              f"({r['p10']:.2f}-{r['p90']:.2f})")
    lines.append(f"| `policy.batch(Q)`, 200k states, one thread | {1 / t_batch / 1e6:.2f} M "
                 f"states/s | {t_batch / single[next(iter(single))]['s']:.3f} per state |")
    b = batches["all"]
    lines.append(f"| `policy.batch(Q)`, 200k states, {cpus} threads (`policy.threads` None) | "
                 f"{1 / t_all / 1e6:.2f} M states/s | {1 / b['ratio']:.2f}x one thread's speed "
                 f"(median of 12 alternating rounds; {1 / b['p90']:.2f}-{1 / b['p10']:.2f}) |")
    lines.append(f"| CasADi `map` (serial), 10k states | {1 / t_map / 1e6:.2f} M states/s | |")
    print(f"policy.batch on {cpus} threads: {1 / t_all / 1e6:.2f} M states/s, "
          f"{1 / b['ratio']:.2f}x one thread")
    print(f"policy.batch: {1 / t_batch / 1e6:.2f} M states/s; CasADi map: "
          f"{1 / t_map / 1e6:.2f} M states/s; {f.n_instructions()} SX instructions")
    block = (f"`python benchmarks/bench_call.py --rounds {args.rounds} --block {args.block}` on "
             f"{machine}, load average {load:.1f} (before) / {os.getloadavg()[0]:.1f} (after); "
             f"CasADi {ca_version()}, Pinocchio {pin.__version__}; {f.n_instructions()} SX "
             "instructions. Single calls: "
             f"{args.block} calls of each per round, alternating; batches: best of 5.\n\n"
             + "\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_call", block, "Performance")


def ca_version() -> str:
    import casadi

    return casadi.__version__


if __name__ == "__main__":
    main()
