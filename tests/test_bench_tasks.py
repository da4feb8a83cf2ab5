"""The reduced task benchmark: one task, one seed, two epochs, every mode, end to end."""

from __future__ import annotations

import json
import sys

import numpy as np
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_tasks  # noqa: E402


def test_reduced_benchmark_runs_and_its_table_is_well_formed(tmp_path):
    rows = bench_tasks.run(["placing2"], seeds=1, epochs=2)
    assert [r["mode"] for r in rows] == list(bench_tasks.MODES)
    for r in rows:
        assert r["epochs"] == (0 if r["mode"] == "default" else 2) and r["task"] == "placing2"
        assert 0.0 <= r["success"] <= 1.0 and r["position_error"] >= 0.0
        assert np.isfinite(r["position_error"]) and np.isfinite(r["orientation_error"])
    path = bench_tasks.write_results(rows, 1.0, 2, 1, tmp_path)
    text = path.read_text()
    table = [line for line in text.splitlines() if line.startswith("| placing2 |")]
    assert len(table) == len(bench_tasks.MODES)
    for line in table:
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == 2 + len(bench_tasks.METRICS)
        for cell in cells[2:]:
            med, rest = cell.split(" [")
            lo, hi = rest.rstrip("]").split(", ")
            assert float(lo) <= float(med) <= float(hi)
    assert (tmp_path / "results_tasks.png").read_bytes()[:4] == b"\x89PNG"
    assert len(json.loads((tmp_path / "results_tasks.json").read_text())) == len(bench_tasks.MODES)


def test_novel_starts_are_new_feasible_and_distinct():
    from treespec import load
    from treespec.apps.scene import CollisionChecker
    from treespec.learn.demos import load_demos

    tree = load(ROOT / "tasks" / "inspection.yaml")
    starts = bench_tasks.novel_starts("inspection", tree, n=4)
    demos = load_demos(ROOT / "tasks" / "inspection_demos.npz", tree.robot,
                       tree.source.spec.robot.locked)
    checker = CollisionChecker.from_tree(tree)
    firsts = np.array([d.q[0] for d in demos])
    for q in starts:
        assert not checker.collides(q)
        assert np.min(np.linalg.norm(firsts - q, axis=1)) > 1e-3
    assert np.min(np.linalg.norm(starts[:, None] - starts[None], axis=-1)
                  + np.eye(len(starts))) > 1e-3
