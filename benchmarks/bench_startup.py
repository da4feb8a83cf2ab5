"""Benchmark: how long the command line takes to start, per command.

Each command runs as a fresh process (wall time from spawn to exit), the commands
alternating within each round (order reversed every other round) for ``--rounds``
rounds: ``python -c pass`` (the interpreter alone), ``python -c "import treespec"``,
``treespec --help``, ``treespec schema``, and ``treespec validate`` / ``info`` of the Panda
example. Reports the median seconds of each and its per-round ratio to ``python -c
pass``; writes the ``bench_startup`` block of docs/performance.md. Goals (issue 31):
--help and schema <= 0.2 s, validate and info <= 0.5 s.

    python benchmarks/bench_startup.py [--rounds 15]
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _report import write_block
from _timing import arguments

ROOT = Path(__file__).resolve().parents[1]
PANDA = str(ROOT / "examples" / "panda_reach.yaml")
CLI = [sys.executable, "-m", "treespec.cli"]  # what the `treespec` script runs
COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "python -c 'import treespec'": [sys.executable, "-c", "import treespec"],
    "treespec --help": [*CLI, "--help"],
    "treespec schema": [*CLI, "schema"],
    "treespec validate examples/panda_reach.yaml": [*CLI, "validate", PANDA],
    "treespec info examples/panda_reach.yaml": [*CLI, "info", PANDA],
}
GOALS = {"treespec --help": 0.2, "treespec schema": 0.2,
         "treespec validate examples/panda_reach.yaml": 0.5,
         "treespec info examples/panda_reach.yaml": 0.5}


def once(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   cwd=ROOT)
    return time.perf_counter() - t0


def main() -> None:
    args, load_before = arguments(15, 1)
    env_threads = os.environ.get("OMP_NUM_THREADS", "unset")
    for cmd in COMMANDS.values():  # warm the file cache and the bytecode
        once(cmd)
    times: dict[str, list[float]] = {k: [] for k in COMMANDS}
    for r in range(args.rounds):
        names = list(COMMANDS) if r % 2 == 0 else list(reversed(COMMANDS))
        for name in names:
            times[name].append(once(COMMANDS[name]))
    base = times["python -c pass"]
    rows = []
    for name, ts in times.items():
        ratio = statistics.median(t / b for t, b in zip(ts, base, strict=True))
        goal = GOALS.get(name)
        verdict = "" if goal is None else ("yes" if statistics.median(ts) <= goal else "no")
        rows.append(f"| `{name}` | {statistics.median(ts):.3f} s | {min(ts):.3f} s | "
                    f"{ratio:.1f} | {'' if goal is None else f'{goal} s'} | {verdict} |")
        print(rows[-1])
    block = (f"`python benchmarks/bench_startup.py --rounds {args.rounds}` on "
             f"{platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}, load average "
             f"{load_before:.1f} (before), OMP_NUM_THREADS {env_threads}; each command a fresh "
             "process, the commands alternating in each round; median and fastest wall time, "
             "and the median per-round ratio to `python -c pass`.\n\n"
             "| command | median | fastest | / python -c pass | goal | met |\n"
             "|---|---|---|---|---|---|\n" + "\n".join(rows) +
             f"\n\nLoad average after: {os.getloadavg()[0]:.1f}.")
    write_block(ROOT / "docs" / "performance.md", "bench_startup", block,
                "treespec performance")


if __name__ == "__main__":
    main()
