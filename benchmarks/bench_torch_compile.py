"""Benchmark: training epochs with and without ``train.compile`` (torch.compile).

Two workloads at the paper's leaf size (10 coupling layers x 200 features):
the LASA Leaf_1 shape (one 2-D leaf, 1680 states, batches of 128, as
tasks/lasa.yaml trains it) and the Panda tree of bench_train.py (three 3-D
leaves on the hand and finger tips, 1414 states, batches of 256). For each:
the time of one epoch (forward, backward, Adam) eager and compiled, measured
alternately and the best of ``--repeats`` kept, their ratio; and the compile
itself, once against an empty inductor cache (a fresh TORCHINDUCTOR_CACHE_DIR)
and once more after ``torch.compiler.reset()``, when the on-disk cache holds the
kernels, as it does for every later run on the machine.

    python benchmarks/bench_torch_compile.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

# an empty cache for the cold compile; set before torch reads it
os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="treespec-inductor-")

import torch  # noqa: E402
from _report import write_block  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def workloads(tmp: Path):
    import bench_lasa
    import bench_train

    import treespec
    from treespec.apps.lasa import load_shape
    from treespec.learn.data import build_training_data
    from treespec.learn.demos import load_spec_demos
    from treespec.policy import compilable
    from treespec.spec import load_spec_text
    from treespec.tree import build_tree

    lasa = treespec.load(ROOT / "tasks" / "lasa.yaml")
    yield "LASA Leaf_1 (2-D, 1 leaf)", lasa, \
        build_training_data(lasa, bench_lasa._demos(load_shape("Leaf_1"))), 128
    panda = compilable(build_tree(load_spec_text(bench_train.SPEC, "panda_learn3.yaml")))
    path = bench_train.demos(tmp / "demos.npz")
    yield "Panda (7 joints, 3 leaves)", panda, \
        build_training_data(panda, load_spec_demos(panda, path)), 256


def step_function(tree, data, batch: int, compiled: bool):
    """One epoch's worker: Adam on consecutive batches of one size (as train() with
    compile tops up the last batch), and the time of each call."""
    from treespec.learn.modules import LearnedLeafModule
    from treespec.learn.objectives import end_to_end_loss

    modules = {k: LearnedLeafModule(leaf.spec, leaf.dim, leaf.weights)
               for k, leaf in tree.leaves.items() if leaf.learnable}
    params = [p for m in modules.values() for p in m.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=1e-4)
    lam = {k: 1.0 for k in modules}

    def loss_of(sub):
        return end_to_end_loss(modules, sub, tree.regularization, lam)

    loss_fn = torch.compile(loss_of, dynamic=False) if compiled else loss_of
    n = len(data) - len(data) % batch
    batches = [data.subset(torch.arange(s, s + batch)) for s in range(0, n, batch)]

    def epoch(limit=None) -> float:
        t0 = time.perf_counter()
        for sub in batches[:limit]:
            loss = loss_fn(sub)
            opt.zero_grad()
            loss.backward()
            opt.step()
        return time.perf_counter() - t0

    return epoch, n


def main() -> None:
    torch.set_num_threads(2)
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, tree, data, batch in workloads(Path(tmp)):
            torch.compiler.reset()
            eager, n = step_function(tree, data, batch, False)
            compiled, _ = step_function(tree, data, batch, True)
            cold = compiled(1)  # the first step compiles, against the empty cache
            torch.compiler.reset()
            compiled, _ = step_function(tree, data, batch, True)
            warm = compiled(1)  # compiles again, from the on-disk cache
            times = {"eager": [], "compiled": []}
            eager()
            compiled()
            for _ in range(args.repeats):
                times["eager"].append(eager())
                times["compiled"].append(compiled())
            e, c = min(times["eager"]), min(times["compiled"])
            rows.append((name, n, batch, e, c, cold, warm))
            print(f"{name}: {n} states, batch {batch}: epoch eager {e:.3f} s, compiled "
                  f"{c:.3f} s ({e / c:.2f}x); first step compiling {cold:.1f} s cold, "
                  f"{warm:.1f} s from the cache", flush=True)
    lines = [f"`python benchmarks/bench_torch_compile.py --repeats {args.repeats}` on "
             f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
             f"({torch.get_num_threads()} threads), {time.strftime('%Y-%m-%d %H:%M')}, load "
             f"average {load:.1f} (before) / {os.getloadavg()[0]:.1f} (after); epochs: best of "
             f"{args.repeats}, alternating.", "",
             "| workload | states / batch | epoch eager | epoch compiled | eager / compiled | "
             "compile, cold cache | compile, warm cache |", "|---|---|---|---|---|---|---|"]
    for name, n, batch, e, c, cold, warm in rows:
        lines.append(f"| {name} | {n} / {batch} | {e:.3f} s | {c:.3f} s | {e / c:.2f}x | "
                     f"{cold:.1f} s | {warm:.1f} s |")
    print("\n".join(lines))
    write_block(ROOT / "docs" / "performance.md", "bench_torch_compile", "\n".join(lines),
                "Performance")


if __name__ == "__main__":
    main()
