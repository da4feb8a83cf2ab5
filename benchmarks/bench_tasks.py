"""Benchmark: the paper's comparison on the three Panda tasks (its Fig. 5).

Trains every mode (end_to_end, independent, single_link, joint_space) on every
task over several seeds, and measures on each trained policy:
  - position and orientation error of the hand against every demonstration,
    rolling out from the demonstration's first configuration at its time
    stamps (treespec.apps.metrics);
  - success over 10 novel starts per task: every goal (hand point, both finger
    points, the two hand axes) within TOLERANCE after DURATION seconds, no
    collision with the scene (Pinocchio + coal), joint limits respected.
Writes docs/results.md (median and interquartile range per task, mode and
metric) and docs/results_tasks.png (box plots).

    python benchmarks/bench_tasks.py [--seeds 5] [--epochs 60] [--tasks inspection,...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import write_block

from treespec.apps.select import trained_policy
from treespec.apps.tasks import HORIZON, TOLERANCE, novel_starts

ROOT = Path(__file__).resolve().parents[1]

MODES = ("default", "end_to_end", "independent", "single_link", "joint_space")
TRAINED = MODES[1:]  # "default": the spec without its learned leaves, nothing trained
METRICS = ("position_error", "orientation_error", "success", "reached_2x", "train_seconds")
DURATION = HORIZON  # s of rollout from a novel start
DT = 0.02  # s, its step
NOVEL = 10
SELECT = 5  # held-out starts of the selection on rollouts


def evaluate_run(tree, demos, policy, starts, checker) -> dict:
    """``policy`` against the task ``tree``'s demonstrations and from the novel starts;
    success is judged on the task's goals (every goal of ``tree``, the learned leaves'
    included, whatever the policy has)."""
    from treespec.apps.metrics import judge_until, score_demonstrations
    from treespec.apps.rollout import rollout

    kinematics = tree.compile(native=False)
    scores = score_demonstrations(policy, tree, demos, "panda_hand")
    # one rollout to twice the horizon: success is judged at the horizon, and off the
    # demonstrations a policy may approach slowly: when does it get there, if by 2x
    traj = rollout(policy, starts, 2 * DURATION, DT, "rk4")
    outcomes, times = judge_until(kinematics, tree, traj, DT, DURATION, TOLERANCE, checker)
    return {"reached_2x": float(np.mean(np.isfinite(times))),
            "time_to_goal": float(np.median(times)),
            "position_error": float(np.mean([s.position_error for s in scores])),
            "orientation_error": float(np.mean([s.orientation_error for s in scores])),
            "success": float(np.mean([o.success for o in outcomes])),
            "reached": float(np.mean([o.reached for o in outcomes])),
            "collision_free": float(np.mean([o.collision_free for o in outcomes]))}


def run(tasks, seeds, epochs, modes=MODES, progress=False, select=True) -> list[dict]:
    """Train and evaluate; one row per (task, mode, seed). The default mode trains
    nothing, so it has one row per task (seed 0). ``select``: choose each run's weights
    among the best-validation ones and a snapshot every 10 epochs on rollouts from
    SELECT held-out starts (treespec.apps.select; not the evaluation's starts)."""
    from treespec import load
    from treespec.apps.scene import CollisionChecker
    from treespec.learn.data import build_training_data
    from treespec.learn.demos import load_spec_demos
    from treespec.tree import hand_designed

    rows = []
    for name in tasks:
        tree = load(ROOT / "tasks" / f"{name}.yaml")
        demos = load_spec_demos(tree, ROOT / "tasks" / f"{name}_demos.npz")
        data = build_training_data(tree, demos)
        starts = novel_starts(name, tree)
        held_out = novel_starts(name, tree, SELECT, seed=200) if select else None
        checker = CollisionChecker.from_tree(tree)
        if "default" in modes:
            row = {"task": name, "mode": "default", "seed": 0, "train_seconds": 0.0,
                   "epochs": 0}
            row.update(evaluate_run(tree, demos, hand_designed(tree).compile(), starts,
                                    checker))
            rows.append(row)
            print(json.dumps(row), flush=True)
        for seed in range(seeds):
            reseed(tree, seed)
            for mode in (m for m in modes if m != "default"):
                with tempfile.TemporaryDirectory() as tmp:
                    weights, row = train_run(tree, data, mode, seed, epochs, held_out, checker,
                                             Path(tmp), progress)
                    row = {"task": name, "mode": mode, "seed": seed, **row}
                    row.update(evaluate_run(tree, demos, trained_policy(tree, weights, mode),
                                            starts, checker))
                rows.append(row)
                print(json.dumps(row), flush=True)
    return rows


def train_run(tree, data, mode: str, seed: int, epochs: int, held_out, checker, tmp: Path,
              progress: bool = False) -> tuple[Path, dict]:
    """One training run in ``tmp``, its weights chosen on rollouts from ``held_out``
    (None: the best-validation weights): (weights file, timing and epochs)."""
    from treespec.apps.select import run_candidates, select_by_rollout
    from treespec.learn.train import TrainConfig, train
    from treespec.tree.weights import save_weights

    config = TrainConfig.from_spec(tree.source.spec, mode=mode, epochs=epochs, seed=seed,
                                   progress=progress,
                                   snapshot_every=10 if held_out is not None else 0)
    t0 = time.perf_counter()
    result = train(tree, None, tmp, config, data=data)
    info = {"train_seconds": time.perf_counter() - t0, "epochs": len(result.history),
            "best_epoch": result.best_epoch}
    if held_out is None:
        return result.weights, info
    t0 = time.perf_counter()
    chosen, _ = select_by_rollout(tree, run_candidates(result), held_out, DURATION, DT,
                                  TOLERANCE, checker, result.history)
    info.update(selected_epoch=chosen.epoch, select_seconds=time.perf_counter() - t0)
    return save_weights(tmp / "selected.safetensors", chosen), info


def reseed(tree, seed: int) -> None:
    """Seed ``seed`` draws the learned leaves' initial weights (and, in train, the split
    and the batches), so the seeds are independent trainings."""
    from treespec.tree.leaves.learned import initial_weights

    for leaf in tree.leaves.values():
        if leaf.learnable:
            leaf.set_weights(initial_weights(leaf.spec.model_copy(update={"seed": seed}),
                                             leaf.dim))


def summarise(rows: list[dict]) -> dict:
    """(task, mode, metric) -> (median, q25, q75, n)."""
    out = {}
    for r in rows:
        for m in METRICS:
            out.setdefault((r["task"], r["mode"], m), []).append(r[m])
    return {k: (float(np.median(v)), float(np.percentile(v, 25)), float(np.percentile(v, 75)),
                len(v)) for k, v in out.items()}


def table(summary: dict) -> str:
    lines = ["| task | mode | position error (m) | orientation error (rad) | success | "
             "goals reached by 2x the horizon | training (s) |", "|---|---|---|---|---|---|---|"]
    tasks = sorted({k[0] for k in summary})
    for t in tasks:
        for mode in MODES:
            if (t, mode, "success") not in summary:
                continue
            cells = []
            for m in METRICS:
                med, lo, hi, _ = summary[(t, mode, m)]
                digits = 0 if m == "train_seconds" else 3
                cells.append(f"{med:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]")
            lines.append(f"| {t} | {mode} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def box_plots(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({r["task"] for r in rows})
    shown = METRICS[:4]
    fig, axes = plt.subplots(len(shown), len(tasks), figsize=(4 * len(tasks), 8),
                             squeeze=False)
    for j, t in enumerate(tasks):
        for i, m in enumerate(shown):
            data = [[r[m] for r in rows if r["task"] == t and r["mode"] == mode]
                    for mode in MODES]
            ax = axes[i][j]
            ax.boxplot(data)
            ax.set_xticks(range(1, len(MODES) + 1), [x.replace("_", "\n") for x in MODES],
                          fontsize=7)
            ax.set_title(f"{t}: {m.replace('_', ' ')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_results(rows, seconds, epochs, seeds, out: Path = ROOT / "docs", select: bool = True,
                  load: str = "") -> Path:
    summary = summarise(rows)
    png = box_plots(rows, out / "results_tasks.png")
    import treespec

    sizes = sorted({(leaf.spec.layers, leaf.spec.features)
                    for task in sorted({r["task"] for r in rows})
                    for leaf in treespec.load(ROOT / "tasks" / f"{task}.yaml").leaves.values()
                    if leaf.learnable})
    size = ", ".join(f"{a} layers x {b} features" for a, b in sizes)
    chosen = ("chosen on rollouts from 5 held-out starts among the best-validation weights "
              "and a snapshot every 10 epochs (docs/learning.md#selection)") if select else \
        "the best-validation weights"
    text = f"""Produced by `python benchmarks/bench_tasks.py --seeds {seeds} --epochs {epochs}` on
{platform.machine()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}, load average
{load}; {seconds / 60:.1f} min in all. Weights: {chosen}.
Median [25th, 75th percentile] over {seeds} seeds (seed s draws the learned leaves'
initial weights and the training split and batches). Position and orientation error: the hand
frame against every demonstration, rolled out from its first configuration at its time
stamps. Success: of {NOVEL} novel starts per task, the fraction that end (after {DURATION:.0f} s)
with every goal within {TOLERANCE} (hand point, finger points, hand axes), without collision
and inside the joint limits; goals reached by 2x: every goal within it at some time up to
{2 * DURATION:.0f} s; training: seconds per run (one thread of torch). `default`: the spec
without its learned leaves. The paper used a 7-DOF Sawyer; these tasks use a Panda. Each
learned leaf: {size} (the paper's size).

{table(summary)}
![box plots]({png.name})

Raw rows (one per task, mode and seed) are in `results_tasks.json`.
"""
    write_block(out / "results.md", "bench_tasks", text, "Results: the three Panda tasks")
    (out / "results_tasks.json").write_text(json.dumps(rows, indent=1) + "\n")
    return out / "results.md"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--tasks", default="inspection,placing1,placing2")
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--no-select", action="store_true", help="keep the best-validation "
                        "weights (no selection on rollouts)")
    parser.add_argument("--keep", action="store_true", help="keep the other tasks' rows of "
                        "docs/results_tasks.json (rerun some tasks only)")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)  # two threads on a busy 2-core machine ran ~10x slower
    t0 = time.perf_counter()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    tasks = args.tasks.split(",")
    rows = run(tasks, args.seeds, args.epochs, args.modes.split(","),
               select=not args.no_select)
    if args.keep:
        old = json.loads((ROOT / "docs" / "results_tasks.json").read_text())
        rows = [r for r in old if r["task"] not in tasks] + rows
    load += " -> " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    write_results(rows, time.perf_counter() - t0, args.epochs, args.seeds,
                  select=not args.no_select, load=load)
    print(f"wrote docs/results.md in {(time.perf_counter() - t0) / 60:.1f} min")


if __name__ == "__main__":
    main()
