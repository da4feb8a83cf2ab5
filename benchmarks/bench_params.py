"""Benchmark: the cost of runtime parameters in a policy call.

A Panda reaching a goal past four spheres, with 9 named runtime parameters (the
goal, the four centres and the four radii). Timed side by side, alternating in
short blocks (``--block`` calls of each variant per round, ``--rounds`` rounds),
the median and the 10th-90th percentiles of the per-round ratios to the call
with the defaults, ``policy(q)``:

  * by name: ``policy(q, **values)`` with lists and with numpy arrays;
  * prepared: ``policy(q, P)``, P = ``policy.parameters(**values)`` packed once;
  * a moving goal: ``P.update(target=...)`` before each ``policy(q, P)``.

The results go to docs/performance.md (its ``bench_params`` block).

    python benchmarks/bench_params.py [--rounds 40] [--block 50]
"""

from __future__ import annotations

import itertools
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_block
from _timing import alternate, arguments

ROOT = Path(__file__).resolve().parents[1]
SPHERES = 4
SPEC = """
treespec: 1
name: bench_params
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
           panda_joint5, panda_joint6, panda_joint7]
  locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
parameters:
  target: [0.5, 0.2, 0.4]
""" + "".join(f"  o{i}: [0.4, {0.3 * i - 0.45:.2f}, 0.6]\n  r{i}: 0.05\n"
              for i in range(SPHERES)) + """root: {regularization: 0.01}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
""" + "".join(f"  d{i}: {{parent: hand, map: {{type: sphere_distance, center: $o{i}, "
              f"radius: $r{i}}}}}\n" for i in range(SPHERES)) + """leaves:
  reach: {node: hand, type: attractor, goal: $target, gain: 2.0, metric: 10.0}
  limits: {node: root, type: joint_limits, margin: 0.05}
""" + "".join(f"  avoid{i}: {{node: d{i}, type: obstacle}}\n" for i in range(SPHERES))


def values(rng) -> dict[str, list[float]]:
    """Random values of the 9 parameters, as lists."""
    out = {"target": rng.uniform(0.3, 0.6, 3)}
    for i in range(SPHERES):
        out[f"o{i}"] = rng.uniform(0.2, 0.7, 3)
        out[f"r{i}"] = rng.uniform(0.03, 0.08, 1)
    return {k: v.tolist() for k, v in out.items()}


def measure(rounds: int, block: int) -> dict:
    import treespec
    from treespec.spec import load_spec_text

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench_params.yaml"
        path.write_text(SPEC)
        tree = treespec.tree.build_tree(load_spec_text(SPEC, str(path), ROOT / "examples"))
    policy = treespec.policy.compile_policy(treespec.policy.compilable(tree))
    assert policy.backend == "c", policy.native_message
    rng = np.random.default_rng(0)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    lists = values(rng)
    arrays = {k: np.asarray(v, float) for k, v in lists.items()}  # the same values
    P = policy.parameters(**arrays)
    moving = policy.parameters(**arrays)
    goals = itertools.cycle(rng.uniform(0.3, 0.6, (64, 3)))
    assert np.array_equal(policy(q, P), policy(q, **lists))
    assert np.array_equal(policy(q, **arrays), policy(q, **lists))

    def move():
        moving.update(target=next(goals))
        policy(q, moving)

    variants = {
        "defaults": lambda: policy(q),
        "by name, lists": lambda: policy(q, **lists),
        "by name, arrays": lambda: policy(q, **arrays),
        "prepared": lambda: policy(q, P),
        "prepared, goal updated each call": move,
    }
    out = {name: {"us": 1e6 * r["s"], **r} for name, r in
           alternate(variants, rounds, block).items()}
    out["_parameters"] = len(policy.params.items)
    return out


def main() -> None:
    args, load = arguments(40, 50)
    res = measure(args.rounds, args.block)
    n = res.pop("_parameters")
    lines = ["| call | us per call (median) | ratio to `policy(q)` (median of rounds) | "
             "10th-90th percentile |", "|---|---|---|---|"]
    for name, r in res.items():
        lines.append(f"| {name} | {r['us']:.2f} | {r['ratio']:.2f} | "
                     f"{r['p10']:.2f}-{r['p90']:.2f} |")
        print(f"{name:34s} {r['us']:7.2f} us  ratio {r['ratio']:.2f} "
              f"({r['p10']:.2f}-{r['p90']:.2f})")
    block = (f"`python benchmarks/bench_params.py --rounds {args.rounds} --block {args.block}` "
             f"on {platform.machine()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}, "
             f"load average {load:.1f} (before) / {os.getloadavg()[0]:.1f} (after). A Panda "
             f"policy with {n} named runtime parameters (the goal, four sphere centres and "
             f"radii; exported C at -O2 through ctypes); {args.block} calls of each variant "
             "per round, alternating, the order reversed every other round.\n\n"
             + "\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_params", block,
                "Performance")


if __name__ == "__main__":
    main()
