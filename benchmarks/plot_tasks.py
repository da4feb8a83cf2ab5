"""The task benchmark's rollouts as pictures (like the paper's Fig. 4).

For each task (a row) and mode (a column: the hand-designed default and the four
trained modes, seed 0, trained and selected as in bench_tasks.py), the hand frame's
paths from the benchmark's 10 novel starts over its 12 s horizon, green where the
start succeeds and red where it does not, the demonstrations dashed and the scene
drawn. Writes docs/results_rollouts.png.

    python benchmarks/plot_tasks.py [--epochs 60] [--tasks inspection,...]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import bench_tasks as bench
import numpy as np


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    from treespec import load
    from treespec.apps.metrics import frame_poses, judge
    from treespec.apps.plots import draw_paths
    from treespec.apps.rollout import rollout
    from treespec.apps.scene import CollisionChecker
    from treespec.apps.select import trained_policy
    from treespec.learn.data import build_training_data
    from treespec.learn.demos import load_spec_demos
    from treespec.tree import hand_designed

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--tasks", default="inspection,placing1,placing2")
    ap.add_argument("--out", type=Path, default=bench.ROOT / "docs" / "results_rollouts.png")
    args = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    tasks = args.tasks.split(",")
    fig = plt.figure(figsize=(3.2 * len(bench.MODES), 3.0 * len(tasks)))
    for r, name in enumerate(tasks):
        tree = load(bench.ROOT / "tasks" / f"{name}.yaml")
        demos = load_spec_demos(tree, bench.ROOT / "tasks" / f"{name}_demos.npz")
        data = build_training_data(tree, demos)
        starts = bench.novel_starts(name, tree)
        held_out = bench.novel_starts(name, tree, bench.SELECT, seed=200)
        checker = CollisionChecker.from_tree(tree)
        kinematics = tree.compile(native=False)
        demo_paths = [frame_poses(tree.robot, "panda_hand", d.q)[0] for d in demos]
        bench.reseed(tree, 0)
        for c, mode in enumerate(bench.MODES):
            with tempfile.TemporaryDirectory() as tmp:
                if mode == "default":
                    policy = hand_designed(tree).compile()
                else:
                    weights, _ = bench.train_run(tree, data, mode, 0, args.epochs, held_out,
                                                 checker, Path(tmp))
                    policy = trained_policy(tree, weights, mode)
                traj = rollout(policy, starts, bench.DURATION, bench.DT, "rk4")
            outcomes = judge(kinematics, tree, traj, bench.TOLERANCE, checker)
            P, _ = frame_poses(tree.robot, "panda_hand", traj)
            ax = fig.add_subplot(len(tasks), len(bench.MODES), r * len(bench.MODES) + c + 1,
                                 projection="3d")
            colors = ["#2a9d3a" if o.success else "#d62728" for o in outcomes]
            draw_paths(ax, P, demo_paths, tree.scene, tree.params.defaults, colors)
            ok = sum(o.success for o in outcomes)
            ax.set_title(f"{name}, {mode}: {ok}/{len(outcomes)}", fontsize=9)
            ax.tick_params(labelsize=6)
            print(f"{name} {mode}: {ok}/{len(outcomes)} succeed", flush=True)
    fig.suptitle("hand paths from the novel starts over 12 s (green: success, red: not; "
                 "dashed: demonstrations), seed 0", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out} in {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
