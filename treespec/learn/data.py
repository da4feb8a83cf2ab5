"""Training data: everything that does not depend on the learned weights, once.

For every demonstration state, CasADi evaluates (batched, ``map`` over the
states) the hand-designed leaves pulled back to the root, ``M_fixed`` and
``p_fixed``, and each learned leaf's node coordinates ``z_k`` and Jacobian
``J_k``. The training loop is then pure batched torch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..backend.graph import training_function
from ._torch import torch
from .demos import Demo
from .modules import DTYPE


@dataclass
class TrainingData:
    q: torch.Tensor  # (N, d)
    qd: torch.Tensor  # (N, d)
    M_fixed: torch.Tensor  # (N, d, d)
    p_fixed: torch.Tensor  # (N, d)
    z: dict[str, torch.Tensor]  # learned leaf -> (N, n)
    J: dict[str, torch.Tensor]  # learned leaf -> (N, n, d)
    goals: dict[str, torch.Tensor]  # learned leaf -> (n,)
    demo_index: np.ndarray  # (N,) which demonstration each state is from
    t: np.ndarray | None = None  # (N,) each state's time in its demonstration (s)

    def __len__(self) -> int:
        return self.q.shape[0]

    def to(self, device, dtype: torch.dtype | None = None) -> TrainingData:
        """The same data on ``device`` (and in ``dtype``, where given)."""
        def move(v):
            return v.to(device, dtype)

        moved = {k: {n: move(v) for n, v in d.items()} for k, d in
                 (("z", self.z), ("J", self.J), ("goals", self.goals))}
        return TrainingData(move(self.q), move(self.qd), move(self.M_fixed),
                            move(self.p_fixed), moved["z"], moved["J"], moved["goals"],
                            self.demo_index, self.t)

    def subset(self, idx) -> TrainingData:
        rows = np.asarray(idx.cpu() if torch.is_tensor(idx) else idx)
        return TrainingData(self.q[idx], self.qd[idx], self.M_fixed[idx], self.p_fixed[idx],
                            {k: v[idx] for k, v in self.z.items()},
                            {k: v[idx] for k, v in self.J.items()}, self.goals,
                            self.demo_index[rows], None if self.t is None else self.t[rows])


def _blocks(out, N: int, rows: int, cols: int) -> np.ndarray:
    """CasADi map output (rows, cols * N) -> (N, rows, cols)."""
    return np.asarray(out).reshape(rows, N, cols).transpose(1, 0, 2)


def build_training_data(tree, demos: list[Demo], params: np.ndarray | None = None,
                        threads: int = 2) -> TrainingData:
    Q = np.concatenate([d.q for d in demos])
    QD = np.concatenate([d.qd for d in demos])
    index = np.concatenate([np.full(len(d.q), i) for i, d in enumerate(demos)])
    times = np.concatenate([np.asarray(d.t, float) for d in demos])
    N, d = Q.shape
    P = tree.params.defaults if params is None else params
    f = training_function(tree)
    outs = f.map(N, "thread", threads)(Q.T, np.tile(P[:, None], (1, N)))
    outs = [outs] if not isinstance(outs, tuple | list) else list(outs)
    learned = [k for k, leaf in tree.leaves.items() if leaf.learnable]
    t = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=DTYPE)  # noqa: E731
    z, J, goals = {}, {}, {}
    for i, k in enumerate(learned):
        n = tree.leaves[k].dim
        z[k] = t(np.asarray(outs[2 + 2 * i]).T)
        J[k] = t(_blocks(outs[3 + 2 * i], N, n, d))
        goals[k] = t(tree.leaves[k].goal.numeric(P))
    return TrainingData(t(Q), t(QD), t(_blocks(outs[0], N, d, d)), t(np.asarray(outs[1]).T),
                        z, J, goals, index, times)
