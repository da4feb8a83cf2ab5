"""Benchmark: the hand-designed default of the three Panda tasks, with and without
their collision leaf, from the task benchmark's novel starts.

The default is each task's spec with its learned leaves removed: attractor, two
axis attractors, joint limits, and the collision leaf ``keep_out`` (spheres
fitted to the Panda's links 2 to the fingers by ``treespec spheres``, cutoffs
from ``treespec clearance``); "none" removes that leaf too, as the tasks were
before it. Success as in bench_tasks.py: every goal within 3 cm after 12 s, no
contact with the scene (coal, the real meshes), joint limits respected.

Usage: python benchmarks/bench_default_collision.py [--tasks inspection,...]
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_tasks import DURATION, ROOT, TOLERANCE, novel_starts

import treespec
from treespec.apps.metrics import success_from
from treespec.apps.scene import CollisionChecker

TASKS = ("inspection", "placing1", "placing2")


def default_text(task: str, leaf: str) -> str:
    """The task's spec without its learned leaves; ``leaf``: "spec" keeps its collision
    leaf, "none" removes it (the entry and the comment above it), "all" puts one against
    every scene object at the default cutoff in its place (as before ``treespec
    clearance``)."""
    text = (ROOT / "tasks" / f"{task}.yaml").read_text()
    kept, dropping = [], False
    for line in text.splitlines():  # a learned leaf's entry, and its continuation lines
        dropping = "type: learned" in line or (dropping and line.startswith("   "))
        if not dropping:
            kept.append(line)
    text = "\n".join(kept)
    text = re.sub(r"^train:.*?(?=^\S)", "", text, flags=re.S | re.M)
    if leaf != "spec":
        text = re.sub(r"(^  #[^\n]*\n)*^  keep_out:.*?(?=^  \S|^\S)", "", text,
                      flags=re.S | re.M)
    if leaf == "all":
        text = text.replace("leaves:\n", "leaves:\n  keep_out: {type: collision}\n", 1)
    return text.replace("../examples/", str(ROOT / "examples") + "/") + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M')}, load "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("task        leaf   reached  collision-free  success  compile_s")
        for task in args.tasks.split(","):
            base = treespec.load(ROOT / "tasks" / f"{task}.yaml")
            starts = novel_starts(task, base)
            checker = CollisionChecker.from_tree(base)
            for label in ("none", "spec", "all"):
                spec = folder / f"{task}.yaml"
                spec.write_text(default_text(task, label))
                t0 = time.perf_counter()
                tree = treespec.load(spec)
                policy = tree.compile()
                seconds = time.perf_counter() - t0
                outcomes = success_from(policy, tree, starts, DURATION, 0.02, TOLERANCE,
                                        checker)
                print(f"{task:11s} {label:5s}  "
                      f"{np.mean([o.reached for o in outcomes]):7.1f}  "
                      f"{np.mean([o.collision_free for o in outcomes]):14.1f}  "
                      f"{np.mean([o.success for o in outcomes]):7.1f}  {seconds:9.1f}")


if __name__ == "__main__":
    main()
