"""Benchmark: the training's torch threads on a quiet machine and beside a busy core.

``treespec train tasks/placing1.yaml --mode end_to_end --epochs E --rollout-iterations 0
--seeds 1`` as a user runs it (a fresh process, wall time), with ``--threads 1`` and
``--threads <cores>``, the four variants alternating in each of ``--rounds`` rounds: both
on the quiet machine, then both while another process keeps one core busy (a plain
Python loop). Reports the median seconds and the median per-round ratio of the
many-thread run to the one-thread run in each condition; writes the ``bench_threads``
block of docs/performance.md. Goal (issue 31): with one core busy, the CLI's default
within 1.3x of the one-thread run.

    python benchmarks/bench_threads.py [--rounds 3] [--epochs 15]
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _report import write_block
from _timing import arguments

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "tasks" / "placing1.yaml"
BUSY = "while True: pass"


def run(threads: int | None, epochs: int, out: Path) -> float:
    cmd = [sys.executable, "-m", "treespec.cli", "train", str(SPEC), "--mode", "end_to_end",
           "--epochs", str(epochs), "--rollout-iterations", "0", "--seeds", "1", "-o",
           str(out), "--force"]
    if threads is not None:
        cmd += ["--threads", str(threads)]
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS",
                                                            "MKL_NUM_THREADS")}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=env, cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    args, load_before = arguments(3, 1, lambda p: p.add_argument("--epochs", type=int,
                                                                 default=15))
    cores = os.cpu_count() or 1
    variants = {"default (train.threads)": None, "1 thread": 1, f"{cores} threads": cores}
    times: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        run(1, 1, Path(tmp) / "warm")  # the file cache, the bytecode
        for r in range(args.rounds):
            for condition in ("quiet", "one core busy"):
                busy = subprocess.Popen([sys.executable, "-c", BUSY]) \
                    if condition != "quiet" else None
                try:
                    names = list(variants) if r % 2 == 0 else list(reversed(variants))
                    for name in names:
                        t = run(variants[name], args.epochs, Path(tmp) / "out")
                        times.setdefault((condition, name), []).append(t)
                        print(f"round {r} {condition:14s} {name:24s} {t:6.1f} s", flush=True)
                finally:
                    if busy is not None:
                        busy.kill()
                        busy.wait()
    rows = []
    for condition in ("quiet", "one core busy"):
        base = times[(condition, "1 thread")]
        for name in variants:
            ts = times[(condition, name)]
            ratio = statistics.median(t / b for t, b in zip(ts, base, strict=True))
            rows.append(f"| {condition} | {name} | {statistics.median(ts):.1f} s | "
                        f"{ratio:.2f} |")
    block = (f"`python benchmarks/bench_threads.py --rounds {args.rounds} --epochs "
             f"{args.epochs}` on {platform.machine()}, {cores} cores, "
             f"{time.strftime('%Y-%m-%d %H:%M')}, load average {load_before:.1f} (before); "
             f"`treespec train tasks/placing1.yaml --mode end_to_end --epochs {args.epochs} "
             "--rollout-iterations 0 --seeds 1` as a fresh process (wall time, start-up "
             "included), OMP_NUM_THREADS unset; the variants alternating in each round; "
             "median seconds and the median per-round ratio to the one-thread run.\n\n"
             "| machine | threads | time | / 1 thread |\n|---|---|---|---|\n" +
             "\n".join(rows) + f"\n\nLoad average after: {os.getloadavg()[0]:.1f}.")
    write_block(ROOT / "docs" / "performance.md", "bench_threads", block,
                "treespec performance")


if __name__ == "__main__":
    main()
