"""Benchmark: train.precision float32 against float64 on a LASA shape.

tasks/lasa.yaml's tree (one 2-D learned leaf, 10 coupling layers x 200 features) on one
shape in the reference protocol (GShape by default), one torch thread (as each of the
seeds' processes trains), compiled as train() compiles it:
  1. the epochs' step (a batch of 128: loss, backward, Adam), float64 and float32
     alternating in blocks of ``--block`` steps for ``--rounds`` rounds;
  2. the rollout phase's iteration (Euler rollouts of every window over 40 steps,
     backward, Adam), alternating in blocks of ``--block // 10`` iterations;
  3. ``--trainings`` whole trainings of each (seeds: 1), alternating: seconds, and the
     rollout error of the weights kept (float64, both).
Reports the median of the per-round ratios float32 / float64; writes the
``bench_precision`` block of docs/performance.md.

    python benchmarks/bench_precision.py [--rounds 15] [--block 20] [--trainings 2]
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from _report import write_block
from _timing import alternate, arguments

ROOT = Path(__file__).resolve().parents[1]
PRECISIONS = ("float64", "float32")


def setup(shape_name: str):
    import bench_lasa

    from treespec.apps.lasa import load_shape
    from treespec.learn.data import build_training_data

    shape = load_shape(shape_name, "reference")
    tree = bench_lasa.models(["end_to_end"], goal=shape.goal)["end_to_end"]
    demos = bench_lasa._demos(shape)
    return tree, build_training_data(tree, demos), demos


def steps(tree, exact, precision: str):
    """(one epoch step, one rollout iteration) of ``tree`` on ``exact`` in ``precision``,
    built from train()'s own pieces."""
    from treespec.learn import rollout_phase
    from treespec.learn._torch import fused_adam
    from treespec.learn.modules import LearnedLeafModule
    from treespec.learn.train import PRECISIONS as TYPES
    from treespec.learn.train import TrainConfig, _compiled, _objective

    config = TrainConfig.from_spec(tree.source.spec, progress=False)
    data = exact.to("cpu", TYPES[precision])
    names = [k for k, leaf in tree.leaves.items() if leaf.learnable]
    nodes = rollout_phase.check_tree(tree, exact, names)  # float64: velocity_function converts
    modules = {k: LearnedLeafModule(tree.leaves[k].spec, tree.leaves[k].dim,
                                    tree.leaves[k].weights).to("cpu", data.q.dtype)
               for k in names}
    params = [p for m in modules.values() for p in m.parameters() if p.requires_grad]
    opt = fused_adam(params, lr=1e-5)  # small: the weights stay near the start
    loss_fn = _compiled(_objective(config, tree, modules, None), True)
    rng = np.random.default_rng(0)
    batches = [data.subset(torch.as_tensor(rng.choice(len(data), config.batch_size,
                                                      replace=False))) for _ in range(8)]
    count = [0]

    def epoch_step():
        loss = loss_fn(batches[count[0] % len(batches)])
        count[0] += 1
        opt.zero_grad()
        loss.backward()
        opt.step()

    w = rollout_phase.windows(data, config.rollout_horizon, config.rollout_steps)
    tw = rollout_phase.Windows(w.start.clone().requires_grad_(True), w.target, w.dt, w.weight)
    velocity = rollout_phase.velocity_function(modules, nodes, data.goals, tree.regularization)
    step = torch.compile(rollout_phase.euler_step(velocity), dynamic=True,
                         options=rollout_phase.SMALL_GRAPH_OPTIONS)

    def rollout_iteration():
        loss = rollout_phase.window_loss(step, tw, velocity.latents())
        opt.zero_grad()
        loss.backward()
        opt.step()

    return epoch_step, rollout_iteration


def whole(tree, demos_path: Path, out: Path, precision: str) -> tuple[float, float]:
    from treespec.learn.train import TrainConfig, train

    config = TrainConfig.from_spec(tree.source.spec, progress=False, seeds=1,
                                   precision=precision)
    t0 = time.perf_counter()
    result = train(tree, demos_path, out, config)
    return time.perf_counter() - t0, float(result.rollout_error)


def main() -> None:
    args, load = arguments(15, 20, lambda p: (
        p.add_argument("--trainings", type=int, default=2),
        p.add_argument("--shape", default="GShape")))
    torch.set_num_threads(1)
    tree, exact, demos = setup(args.shape)
    built = {p: steps(tree, exact, p) for p in PRECISIONS}
    print("compiling and warming up", flush=True)
    epoch = alternate({p: built[p][0] for p in PRECISIONS}, args.rounds, args.block)
    rollout = alternate({p: built[p][1] for p in PRECISIONS}, args.rounds,
                        max(1, args.block // 10))
    lines = [f"`python benchmarks/bench_precision.py --rounds {args.rounds} --block "
             f"{args.block} --trainings {args.trainings}` on {platform.machine()}, "
             f"{os.cpu_count()} cores, torch {torch.__version__} (1 thread), "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load:.1f} (before); "
             f"tasks/lasa.yaml on {args.shape} (reference protocol, {len(exact)} states); "
             "per-round ratios float32 / float64, median (10th-90th percentile).", "",
             "| workload | float64 | float32 | float32 / float64 |", "|---|---|---|---|"]
    for name, res, unit in (("epoch step (batch 128, compiled)", epoch, 1e3),
                            ("rollout iteration (40 Euler steps, compiled)", rollout, 1e3)):
        r = res["float32"]
        lines.append(f"| {name} | {res['float64']['s'] * unit:.1f} ms | {r['s'] * unit:.1f} "
                     f"ms | {r['ratio']:.2f} ({r['p10']:.2f}-{r['p90']:.2f}) |")
    if args.trainings:
        from treespec.learn.demos import save_demos_npz

        with tempfile.TemporaryDirectory() as tmp:
            path = save_demos_npz(Path(tmp) / "demos.npz", tree.robot.joint_names,
                                  [(d.t, d.q) for d in demos])
            runs: dict[str, list[tuple[float, float]]] = {p: [] for p in PRECISIONS}
            whole(tree, path, Path(tmp) / "warm", "float32")  # loads the compiled graphs
            for r in range(args.trainings):
                for p in PRECISIONS if r % 2 == 0 else reversed(PRECISIONS):
                    runs[p].append(whole(tree, path, Path(tmp) / f"{p}{r}", p))
                    print(p, runs[p][-1], flush=True)
        ratios = [b[0] / a[0] for a, b in zip(runs["float64"], runs["float32"], strict=True)]
        lines.append(
            f"| whole training (150 epochs + 80 rollout iterations, one seed; "
            f"{args.trainings} each) | {np.median([s for s, _ in runs['float64']]):.1f} s | "
            f"{np.median([s for s, _ in runs['float32']]):.1f} s | "
            f"{np.median(ratios):.2f} |")
        lines += ["", "Rollout error of the weights kept (float64 rollouts from the "
                  "demonstrations' starts, same seed): float64 "
                  + ", ".join(f"{e:.5f}" for _, e in runs["float64"]) + "; float32 "
                  + ", ".join(f"{e:.5f}" for _, e in runs["float32"]) + "."]
    lines.append(f"Load average after: {os.getloadavg()[0]:.1f}.")
    print("\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_precision", "\n".join(lines),
                "Performance")


if __name__ == "__main__":
    main()
