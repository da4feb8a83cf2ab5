"""The ``joint_space`` baseline: behaviour cloning of qd = f(q) by a plain MLP (paper eq. 8).

Not stable by construction; a baseline to show the difference. After training
it runs without torch (numpy), with the policy interface used by rollouts.
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import WeightsError
from ..tree.weights import Weights, load_weights


def build_mlp(dof: int, hidden: list[int], seed: int):
    import torch
    from torch import nn

    torch.manual_seed(seed)
    sizes = [dof, *hidden, dof]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1], dtype=torch.float64))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def mlp_weights(mlp) -> dict[str, np.ndarray]:
    from ._torch import float64_array

    linear = [m for m in mlp if hasattr(m, "weight")]
    out = {}
    for i, m in enumerate(linear):
        out[f"mlp.W{i}"] = float64_array(m.weight)
        out[f"mlp.b{i}"] = float64_array(m.bias)
    return out


class JointSpacePolicy:
    """qd = mlp(q), numpy; ``__call__`` (dof,) and ``batch`` (N, dof)."""

    def __init__(self, weights: Weights):
        n = len([k for k in weights.arrays if k.startswith("mlp.W")])
        try:
            self.layers = [(weights.arrays[f"mlp.W{i}"], weights.arrays[f"mlp.b{i}"])
                           for i in range(n)]
        except KeyError as exc:
            raise WeightsError(f"joint_space weights lack the array {exc.args[0]}") from None
        width = [W.shape[1] if W.ndim == 2 else -1 for W, _ in self.layers]
        ok = n > 0 and all(W.ndim == 2 and b.shape == (W.shape[0],) for W, b in self.layers) \
            and all(self.layers[i][0].shape[0] == width[i + 1] for i in range(n - 1)) \
            and self.layers[-1][0].shape[0] == width[0]
        if not ok:
            raise WeightsError("joint_space weights: the layers' shapes do not chain from "
                               "dof to dof")
        try:
            names = json.loads(weights.extra.get("joint_names", "[]"))
        except (ValueError, RecursionError):
            names = None
        if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            raise WeightsError("joint_space weights: metadata 'joint_names' is not a JSON list "
                               "of names")
        self.joint_names = names
        self.dof = self.layers[0][0].shape[1]

    def batch(self, Q) -> np.ndarray:
        h = np.atleast_2d(np.asarray(Q, dtype=float))
        for i, (W, b) in enumerate(self.layers):
            h = h @ W.T + b
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h

    def batch_status(self, Q) -> tuple[np.ndarray, np.ndarray | None]:
        """As :meth:`treespec.policy.Policy.batch_status`: non-finite rows status 1 or 2."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        out = self.batch(Q)
        status = np.where(np.isfinite(Q).all(1), np.where(np.isfinite(out).all(1), 0, 2), 1)
        if not status.any():
            return out, None
        out[status != 0] = 0.0
        return out, status.astype(np.intc)

    def __call__(self, q) -> np.ndarray:
        return self.batch(q)[0]


def load_joint_space(path) -> JointSpacePolicy:
    return JointSpacePolicy(load_weights(path))
