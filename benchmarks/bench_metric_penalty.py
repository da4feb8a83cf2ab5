"""Benchmark: end-to-end training with and without the metric penalty, side by side.

For each task and seed, end_to_end training at each ``--penalties`` value (the
spec's other settings, the task benchmark's epochs), then the task benchmark's
measures: success, goals reached and collision-free from its 10 novel starts,
the hand's position error on the demonstrations, and the learned leaves' share
of the root metric (tr(J^T M_k J) / tr(M_fixed), mean over the demonstrations'
states, summed over the leaves).

    python benchmarks/bench_metric_penalty.py [--tasks placing1] [--seeds 3]
        [--penalties 0,1e-3,1e-2] [--epochs 60]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import torch
from bench_tasks import ROOT, evaluate_run, novel_starts, reseed


def metric_share(tree, weights, data) -> float:
    from treespec.learn.modules import LearnedLeafModule
    from treespec.learn.objectives import policy_velocity
    from treespec.tree.weights import load_weights

    loaded = load_weights(weights)
    modules = {k: LearnedLeafModule(leaf.spec, leaf.dim, loaded.leaf(k))
               for k, leaf in tree.leaves.items() if leaf.learnable}
    traces: list = []
    with torch.no_grad():
        policy_velocity(modules, data, tree.regularization, traces)
    return float(sum(t.mean() for t in traces))


def main() -> None:
    from treespec import load
    from treespec.apps.scene import CollisionChecker
    from treespec.learn.data import build_training_data
    from treespec.learn.demos import load_spec_demos
    from treespec.learn.train import TrainConfig, train

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="placing1")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--penalties", default="0,1e-3,1e-2")
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--independent", action="store_true", help="also train the independent "
                    "mode (eq. 14, no penalty) for its learned leaves' share")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    penalties = [float(x) for x in args.penalties.split(",")]
    for name in args.tasks.split(","):
        tree = load(ROOT / "tasks" / f"{name}.yaml")
        demos = load_spec_demos(tree, ROOT / "tasks" / f"{name}_demos.npz")
        data = build_training_data(tree, demos)
        starts = novel_starts(name, tree)
        checker = CollisionChecker.from_tree(tree)
        runs = [("end_to_end", rho) for rho in penalties]
        runs += [("independent", None)] if args.independent else []
        for seed in range(args.seeds):
            for mode, rho in runs:
                reseed(tree, seed)
                with tempfile.TemporaryDirectory() as tmp:
                    config = TrainConfig.from_spec(tree.source.spec, mode=mode,
                                                   epochs=args.epochs, seed=seed,
                                                   metric_penalty=rho, progress=False)
                    t0 = time.perf_counter()
                    result = train(tree, None, tmp, config, data=data)
                    row = {"task": name, "seed": seed, "mode": mode, "penalty": rho,
                           "train_s": round(time.perf_counter() - t0, 1),
                           "share": round(metric_share(tree, result.weights, data), 2)}
                    row.update({k: round(v, 4) for k, v in evaluate_run(
                        tree, demos, tree.compile(weights=result.weights), starts,
                        checker).items()})
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
