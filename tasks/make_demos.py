"""Make the three Panda tasks: their specs and their synthetic demonstrations.

    python tasks/make_demos.py [TASK ...]   (default: all three)

For each task it writes ``tasks/<task>.yaml`` (the spec with its scene) and
``tasks/<task>_demos.npz``, by :func:`treespec.apps.tasks.make_task` (whose module says how
the demonstrations are made and checked). Fixed seeds: the files are reproducible.
"""

from __future__ import annotations

import sys
from pathlib import Path

from treespec.apps.tasks import TASKS, make_task

HERE = Path(__file__).resolve().parent


def main() -> None:
    chosen = sys.argv[1:] or list(TASKS)
    for i, (name, task) in enumerate(TASKS.items()):
        if name not in chosen:
            continue
        demos, rejected = make_task(name, task, HERE, seed=i)
        lengths = [len(d.t) for d in demos]
        worst = max(d.tracking_error for d in demos)
        print(f"{name}: {len(demos)} demonstrations ({rejected} redrawn), {min(lengths)}-"
              f"{max(lengths)} samples, worst tracking {worst:.4f} m")


if __name__ == "__main__":
    main()
