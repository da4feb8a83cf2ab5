"""Benchmark: training throughput, and what a learned leaf costs per call.

In one run on this machine (2 torch threads):
  1. end-to-end training step throughput (demonstration states per second,
     forward and backward) for a Panda tree with three learned leaves at the
     paper's size (10 coupling layers x 200 features), against the same step
     with the chain's Jacobian by autograd (torch.func vmap(jacrev)) and
     against evaluating the fixed terms with CasADi per sample inside the loop;
  2. a full end-to-end training run on 14 demonstrations;
  3. per-call cost of the trained policy (Python fast path and exported C at
     -O2 and -O3 -march=native), against the floor of its sin/cos evaluations
     (bench_learned_c.py has the exported C at every flag set).
Writes the ``bench_train`` block of docs/performance.md.
Usage: python benchmarks/bench_train.py [--quick]
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from _report import write_block
from _timing import alternate_timed, example_block
from bench_learned_c import Q, build, build_floor

import treespec
from treespec.apps.rollout import rollout
from treespec.learn.data import build_training_data
from treespec.learn.demos import load_demos, save_demos_npz
from treespec.learn.modules import LearnedLeafModule
from treespec.learn.objectives import end_to_end_loss
from treespec.learn.train import TrainConfig, train
from treespec.policy import compilable
from treespec.spec import load_spec_text
from treespec.tree import build_tree

ROOT = Path(__file__).resolve().parents[1]
SPEC = """
treespec: 1
name: panda_learn3
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
           panda_joint7]
  locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
parameters: {target: [0.45, 0.4, 0.3]}
nodes:
  hand: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
  left_tip: {parent: root, map: {type: frame_point, frame: panda_leftfinger, offset: [0, 0, 0.05]}}
  right_tip: {parent: root, map: {type: frame_point, frame: panda_rightfinger,
              offset: [0, 0, 0.05]}}
leaves:
  learned_hand: {node: hand, type: learned, goal: $target}
  learned_left: {node: left_tip, type: learned, goal: [0.4519, 0.3606, 0.2998]}
  learned_right: {node: right_tip, type: learned, goal: [0.4483, 0.4393, 0.3001]}
  reach: {node: hand, type: attractor, goal: $target}
  limits: {node: root, type: joint_limits, margin: 0.05}
train: {epochs: 200, lr: 2.0e-3, batch_size: 256, patience: 15}
"""


def demos(path: Path, n: int = 14) -> Path:
    """n rollouts of the hand-designed Panda example from perturbed rests, 3 s at 33 Hz
    (integrated at 1 kHz), keeping only smooth ones (joint speeds below 2 rad/s)."""
    teacher = treespec.load(ROOT / "benchmarks" / "panda_reach_points.yaml").compile()
    rest = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    Q0 = rest + np.random.default_rng(0).uniform(-0.3, 0.3, size=(3 * n, 7))
    traj = rollout(teacher, Q0, 3.0, 0.001)[::30]
    t = np.arange(traj.shape[0]) * 0.03
    speed = np.abs(np.diff(traj, axis=0)).max(axis=(0, 2)) / 0.03
    keep = [i for i in range(len(Q0)) if speed[i] < 2.0][:n]
    return save_demos_npz(path, teacher.joint_names, [(t, traj[:, i]) for i in keep])


class AutogradJacobianLeaf(LearnedLeafModule):
    """The same leaf with J_phi by torch.func.vmap(jacrev) instead of the analytic chain rule."""

    def forward(self, z, goal):
        from torch.func import jacrev, vmap

        def phi(x):
            return self.chain(x[None], jacobian=False)[0][0]

        w = self.chain(z, jacobian=False)[0]
        J = vmap(jacrev(phi))(z)
        w_goal, _ = self.chain(goal.reshape(-1, self.n), jacobian=False)
        e = w - w_goal
        Md = self.metric(w)
        p = -(J.transpose(-1, -2) @ e[:, :, None])[:, :, 0]
        return p, J.transpose(-1, -2) @ Md @ J, 0.5 * (e**2).sum(-1)


def epoch_seconds(modules, data, eps, batch=256, repeats=3) -> float:
    params = [p for m in modules.values() for p in m.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=1e-4)
    lam = {k: 1.0 for k in modules}
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for start in range(0, len(data), batch):
            sub = data.subset(torch.arange(start, min(start + batch, len(data))))
            loss = end_to_end_loss(modules, sub, eps, lam)
            opt.zero_grad()
            loss.backward()
            opt.step()
        best = min(best, time.perf_counter() - t0)
    return best


def c_builds(policy, tmp: Path, pairs: int) -> dict:
    """The exported C at -O2 and -O3 -march=native and the sin/cos floor (``pairs``
    scalar libm pairs at -O2), each a callable timing one block of 300 calls for
    :func:`_timing.alternate_timed` (bench_learned_c's example build and floor program)."""
    out = tmp / "export"
    policy.export_c(out, build=False)
    variants = {}
    for label, flags in (("C -O2", "-O2"), ("C -O3 -march=native", "-O3 -march=native")):
        exe = build(tmp, out, policy.name, label, "cc", flags)
        variants[label] = lambda exe=exe: example_block(exe, 300, Q)
    floor = build_floor(tmp, pairs)
    variants["floor -O2"] = lambda: example_block(floor, 300, Q)
    return variants


def main() -> None:
    quick = "--quick" in sys.argv
    load = os.getloadavg()[0]
    torch.set_num_threads(2)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads), {time.strftime('%Y-%m-%d')}")
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        path = demos(tmp / "demos.npz")
        tree = compilable(build_tree(load_spec_text(SPEC, "bench.yaml", ROOT)))
        t0 = time.perf_counter()
        demo_list = load_demos(path, tree.robot, tree.source.spec.robot.locked)
        data = build_training_data(tree, demo_list)
        t_pre = time.perf_counter() - t0
        N = len(data)
        learned = [k for k, leaf in tree.leaves.items() if leaf.learnable]

        def make(cls):
            return {k: cls(tree.leaves[k].spec, tree.leaves[k].dim, tree.leaves[k].weights)
                    for k in learned}

        t_fast = epoch_seconds(make(LearnedLeafModule), data, tree.regularization)
        t_ad = epoch_seconds(make(AutogradJacobianLeaf), data, tree.regularization, repeats=1)
        from treespec.backend.graph import training_function  # per-sample CasADi, for comparison

        g = training_function(tree)
        P = tree.params.defaults
        t0 = time.perf_counter()
        for q in data.q.numpy()[:200]:
            g(q, P)
        t_per_sample = (time.perf_counter() - t0) / 200 * N
        print(f"\n{N} states from 14 demonstrations; CasADi precompute (map, 2 threads): "
              f"{t_pre:.2f} s once")
        print("one end-to-end epoch (batch 256, forward + backward, 3 learned leaves 10x200):")
        print(f"  analytic Jacobians (treespec):        {t_fast:7.2f} s  "
              f"{N / t_fast:8.0f} states/s")
        print(f"  autograd Jacobians (vmap(jacrev)):     {t_ad:7.2f} s  {N / t_ad:8.0f} states/s"
              f"  ({t_ad / t_fast:.1f}x slower)")
        print(f"  + per-sample CasADi terms in the loop: {t_fast + t_per_sample:7.2f} s  "
              f"({(t_fast + t_per_sample) / t_fast:.2f}x; CasADi alone {t_per_sample:.2f} s)")

        if not quick:
            config = TrainConfig.from_spec(tree.source.spec, progress=False)
            result = train(tree, path, tmp / "out", config, data=data)
            print(f"\nend-to-end training, 14 demonstrations: {len(result.history)} epochs in "
                  f"{result.seconds:.1f} s (early stopping patience {config.patience}); "
                  f"validation loss {result.initial_loss:.4g} -> {result.best_validation:.4g} "
                  f"(epoch {result.best_epoch})")
            policy = tree.compile(weights=result.weights)
        else:
            policy = tree.compile()
        q = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.9, 0.7])
        n = 20000
        t0 = time.perf_counter()
        for _ in range(n // 10):
            policy(q)
        t_py = (time.perf_counter() - t0) / (n // 10) * 1e6
        vm = policy.functions["c_policy"]
        t0 = time.perf_counter()
        for _ in range(200):
            vm(q, P)
        t_vm = (time.perf_counter() - t0) / 200 * 1e6
        # 3 leaves x 10 layers x 200 features sin+cos (the parameter goal's chain is cached);
        # the builds and floors alternate in blocks of 300 calls, 11 rounds
        pairs = 3 * 10 * 200
        c = {k: 1e6 * r["s"] for k, r in alternate_timed(c_builds(policy, tmp, pairs),
                                                         11).items()}
        t_c2, t_c3, f2 = c["C -O2"], c["C -O3 -march=native"], c["floor -O2"]
        print(f"\ntrained policy per call (3 learned leaves, {pairs} sin+cos pairs):")
        print(f"  Python, C fast path:           {t_py:8.1f} us")
        print(f"  CasADi virtual machine (MX):   {t_vm:8.1f} us")
        print(f"  exported C, -O2:               {t_c2:8.1f} us   floor ({pairs} sin+cos) "
              f"{f2:.1f} us, ratio {t_c2 / f2:.2f}")
        print(f"  exported C, -O3 -march=native: {t_c3:8.1f} us   ratio to the floor "
              f"{t_c3 / f2:.2f}")
        lines = [f"`python benchmarks/bench_train.py{' --quick' if quick else ''}` on "
                 f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} "
                 f"({torch.get_num_threads()} threads), {time.strftime('%Y-%m-%d %H:%M')}, load "
                 f"average {load:.1f} (before) / {os.getloadavg()[0]:.1f} (after); {N} states "
                 "from 14 demonstrations.", "", "| what | measured |", "|---|---|",
                 f"| CasADi precompute of the fixed terms (map, 2 threads) | {t_pre:.2f} s, once |",
                 f"| one end-to-end epoch, analytic Jacobians (batch 256) | {t_fast:.2f} s: "
                 f"{N / t_fast:.0f} states/s |",
                 f"| the same with the chain's Jacobian by `vmap(jacrev)` | {t_ad:.2f} s "
                 f"({t_ad / t_fast:.1f}x) |",
                 f"| the same with CasADi per sample inside the loop | "
                 f"{t_fast + t_per_sample:.2f} s ({(t_fast + t_per_sample) / t_fast:.2f}x) |"]
        if not quick:
            lines.append(f"| end-to-end training to early stopping (patience {config.patience}) | "
                         f"{len(result.history)} epochs, {result.seconds:.1f} s; validation loss "
                         f"{result.initial_loss:.4g} -> {result.best_validation:.4g} (epoch "
                         f"{result.best_epoch}) |")
        lines += [f"| {'trained' if not quick else 'initial'} policy per call, Python C fast path "
                  f"| {t_py:.1f} us |",
                  f"| the same, CasADi virtual machine (MX) | {t_vm:.1f} us |",
                  f"| the same, exported C `-O2` | {t_c2:.1f} us ({t_c2 / f2:.2f} of {pairs} "
                  f"scalar libm sin+cos pairs at `-O2`, {f2:.1f} us) |",
                  f"| the same, exported C `-O3 -march=native` | {t_c3:.1f} us |"]
        write_block(ROOT / "docs" / "performance.md", "bench_train", "\n".join(lines),
                    "Performance")


if __name__ == "__main__":
    main()
