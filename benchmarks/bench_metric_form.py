"""Benchmark: the learned leaves' two metric forms on the three Panda tasks.

Each task's spec with every learned leaf set to ``metric_form: cholesky`` and then to
``goal_isotropic``, trained end_to_end for ``epochs`` epochs per seed and selected on
rollouts as benchmarks/bench_tasks.py does, then scored the same way (position and
orientation error against the demonstrations, success from the novel starts). Prints
one JSON row per task, form and seed.

    python benchmarks/bench_metric_form.py [TASKS] [SEEDS] [EPOCHS]
    (defaults: placing1,inspection,placing2 2 60)
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import bench_tasks as BT
import yaml

FORMS = ("cholesky", "goal_isotropic")


def task_tree(name: str, form: str):
    """tasks/<name>.yaml with every learned leaf's metric_form set to ``form``."""
    from treespec.policy import compilable
    from treespec.spec import load_spec_text
    from treespec.tree import build_tree

    path = BT.ROOT / "tasks" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    for leaf in data["leaves"].values():
        if leaf.get("type") == "learned":
            leaf["metric_form"] = form
    text = yaml.safe_dump(data, sort_keys=False)
    return compilable(build_tree(load_spec_text(text, f"{path} ({form})", path.parent)))


def run(name: str, seeds: int, epochs: int) -> list[dict]:
    from treespec.apps.scene import CollisionChecker
    from treespec.apps.select import trained_policy
    from treespec.apps.tasks import novel_starts
    from treespec.learn.data import build_training_data
    from treespec.learn.demos import load_spec_demos

    rows = []
    for form in FORMS:
        tree = task_tree(name, form)
        demos = load_spec_demos(tree, BT.ROOT / "tasks" / f"{name}_demos.npz")
        data = build_training_data(tree, demos)
        starts = novel_starts(name, tree)
        held_out = novel_starts(name, tree, BT.SELECT, seed=200)
        checker = CollisionChecker.from_tree(tree)
        for seed in range(seeds):
            BT.reseed(tree, seed)
            with tempfile.TemporaryDirectory() as tmp:
                weights, row = BT.train_run(tree, data, "end_to_end", seed, epochs, held_out,
                                            checker, Path(tmp))
                row.update(BT.evaluate_run(tree, demos, trained_policy(tree, weights,
                                                                        "end_to_end"),
                                           starts, checker))
            row = {"task": name, "form": form, "seed": seed, **row}
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def main() -> None:
    args = sys.argv[1:] + ["placing1,inspection,placing2", "2", "60"][len(sys.argv[1:]):]
    for name in args[0].split(","):
        run(name, int(args[1]), int(args[2]))


if __name__ == "__main__":
    main()
