"""Benchmark: the Panda example from YAML to a callable policy, and its call costs.

Side by side in one run, on this machine:
  * YAML -> compiled time (spec + tree + CasADi graph; the C fast path built
    cold, i.e. with an empty cache, and warm, from the cache);
  * a single call from Python: the policy (ctypes into compiled C), the raw
    ctypes call with preset buffers (the floor), the CasADi Function call;
  * batched throughput (states per second, one thread);
  * Pinocchio's forward kinematics + the same three frame Jacobians through
    its Python API, as the reference for what one call may cost.
Prints medians and ratios. Usage: python benchmarks/bench_policy.py
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "panda_reach.yaml"


def timeit(fn, number: int, repeat: int = 7) -> float:
    """Median seconds per call over ``repeat`` rounds of ``number`` calls."""
    rounds = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        rounds.append((time.perf_counter() - t0) / number)
    return statistics.median(rounds)


def compile_times() -> dict[str, float]:
    import treespec
    from treespec.backend.blocks import compile_functions
    from treespec.policy import compilable
    from treespec.spec import load_spec
    from treespec.tree import build_tree

    out: dict[str, list[float]] = {"load": [], "graph": [], "cold": [], "warm": []}
    for _ in range(5):
        with tempfile.TemporaryDirectory() as cache:
            os.environ["TREESPEC_CACHE"] = cache
            t0 = time.perf_counter()
            tree = compilable(build_tree(load_spec(SPEC)))
            t1 = time.perf_counter()
            compile_functions(tree)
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


def main() -> None:
    import treespec

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}")
    ct = compile_times()
    print(f"YAML -> Tree (parse, validate, URDF):      {ct['load'] * 1e3:8.1f} ms")
    print(f"Tree -> CasADi Functions:                  {ct['graph'] * 1e3:8.1f} ms")
    print(f"YAML -> Policy, C fast path cold (gcc -O2): {ct['cold'] * 1e3:8.1f} ms")
    print(f"YAML -> Policy, C fast path cached:         {ct['warm'] * 1e3:8.1f} ms")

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
    raw = (native._one, (b.pq, native.defaults_ptr, b.pout))
    n = 100_000
    t_policy = timeit(lambda: policy(q), n)
    t_param = timeit(lambda: policy(q, target=[0.4, 0.2, 0.3]), n // 10)
    t_raw = timeit(lambda: raw[0](*raw[1]), n)
    t_casadi = timeit(lambda: f(q, P), n // 20)
    t_vm = timeit(lambda: vm(q), n // 20)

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

    t_pin = timeit(pinocchio_fk_jacobians, n // 10)

    Q = rng.uniform(tree.robot.lower + 0.1, tree.robot.upper - 0.1, size=(200_000, 7))
    t_batch = timeit(lambda: policy.batch(Q), 1, repeat=5) / len(Q)
    fmap = f.map(10_000, "serial")
    Qs = Q[:10_000].T.copy()
    t_map = timeit(lambda: fmap(Qs, P), 1, repeat=5) / 10_000

    print(f"\nsingle call from Python (median of 7 x {n}):")
    print(f"  policy(q), C fast path:                 {t_policy * 1e6:7.2f} us")
    print(f"  policy(q, target=...) (packs params):   {t_param * 1e6:7.2f} us")
    print(f"  raw ctypes call, preset buffers:        {t_raw * 1e6:7.2f} us  "
          f"(conversion overhead {(t_policy - t_raw) * 1e6:.2f} us)")
    print(f"  CasADi Function call (SX VM):           {t_casadi * 1e6:7.2f} us")
    print(f"  policy(q), casadi backend:              {t_vm * 1e6:7.2f} us")
    print(f"  Pinocchio FK + 3 frame Jacobians:       {t_pin * 1e6:7.2f} us")
    print("batched, one thread:")
    print(f"  policy.batch (C loop), 200k states:     {1 / t_batch / 1e6:7.2f} M states/s")
    print(f"  CasADi map (serial), 10k states:        {1 / t_map / 1e6:7.2f} M states/s")
    print("ratios:")
    print(f"  Pinocchio FK+J / policy(q):             {t_pin / t_policy:7.2f}x")
    print(f"  CasADi call / policy(q):                {t_casadi / t_policy:7.2f}x")
    print(f"  policy(q) / batched per state:          {t_policy / t_batch:7.2f}x")
    print(f"  batch / CasADi map throughput:          {t_map / t_batch:7.2f}x")
    print(f"graph: {f.n_instructions()} SX instructions")


if __name__ == "__main__":
    main()
