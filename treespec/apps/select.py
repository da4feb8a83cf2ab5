"""Choosing among a training run's weights by rolling them out.

The validation loss is a state-wise fit to the demonstrations: it cannot see how a
policy approaches the goal from starts off the data (a policy whose learned metrics
overrule the attractor there can fit the data and crawl, or stall, elsewhere). Here
each candidate (the best-validation weights and the run's snapshots,
``TrainConfig.snapshot_every``) is compiled and rolled out from held-out starts;
the chosen one has, in this order, the most successes (every goal within the
tolerance at the horizon, no collision, inside the limits), the most starts that
reach the goals, the lowest validation loss and the shortest median time to the
goals. The fit decides among candidates that do equally well from the starts: with
the time to the goals before it, differences of one 0.1 s check chose earlier,
less fitted snapshots (the task benchmark: position error 0.028 against 0.024 m,
the same successes and times).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..policy.compiled import compile_policy
from .metrics import judge_until
from .rollout import rollout


@dataclass
class Candidate:
    """One candidate's rollouts from the selection starts."""

    epoch: int
    validation: float  # its validation loss (inf where the history lacks the epoch)
    success: float  # fraction of the starts
    reached: float  # fraction whose goals are within the tolerance at the horizon
    time_to_goal: float  # s, median over the starts (inf: half of them never get there)

    def key(self) -> tuple:
        return (-self.success, -self.reached, self.validation, self.time_to_goal)


def trained_policy(tree, path: str | Path, mode: str):
    """The policy of a weights file that training in ``mode`` wrote: the joint-space MLP's
    numpy policy, or ``tree`` compiled with the learned leaves' weights."""
    from ..learn.joint_space import load_joint_space

    return load_joint_space(path) if mode == "joint_space" else compile_policy(tree, path)


def _policy(tree, weights):
    """The compiled policy of ``weights`` (a Weights object), through a temporary file."""
    from ..tree.weights import save_weights

    with tempfile.TemporaryDirectory() as tmp:
        return trained_policy(tree, save_weights(Path(tmp) / "candidate.safetensors", weights),
                              weights.mode)


def run_candidates(result) -> list:
    """A training run's candidates (a TrainResult's): its best-validation weights first,
    then its snapshots (``TrainConfig.snapshot_every``)."""
    from ..tree.weights import load_weights

    return [load_weights(result.weights), *result.snapshots]


def select_by_rollout(tree, candidates: list, starts: np.ndarray, duration: float, dt: float,
                      tolerance: float, checker=None, history=None):
    """The best of ``candidates`` (Weights with ``epoch`` set) from ``starts`` (N, dof):
    (chosen Weights, every Candidate in the order given). ``history``: the run's
    (epoch, train, validation) rows, for the validation loss of each."""
    validation = {int(e): float(v) for e, _, v in history or []}
    tasks = compile_policy(tree, native=False)  # the goals' task maps (joint_space has none)
    scored = []
    for w in candidates:
        traj = rollout(_policy(tree, w), np.atleast_2d(starts), duration, dt, "rk4")
        outcomes, times = judge_until(tasks, tree, traj, dt, duration, tolerance, checker)
        scored.append(Candidate(int(w.epoch), validation.get(int(w.epoch), float("inf")),
                                float(np.mean([o.success for o in outcomes])),
                                float(np.mean([o.reached for o in outcomes])),
                                float(np.median(times))))
    best = min(range(len(scored)), key=lambda i: scored[i].key())
    return candidates[best], scored
