"""Learning the learnable leaves from demonstrations (needs the ``learn`` extra: torch).

Importing :mod:`treespec` and this package works without torch, and so do the
parts that do not train: reading demonstrations (:mod:`.demos`), the checks
before training (:mod:`.checks`), the joint-space baseline's numpy policy
(:mod:`.joint_space`). What needs torch (the modules, the training data, the
objectives, :func:`train`) raises a :class:`~treespec.errors.TreespecError` that
names the extra when it is used without it.
"""

from __future__ import annotations

from ..errors import TreespecError

__all__ = ["CholeskyMetric", "CouplingChain", "LearnedLeafModule", "TrainResult", "train"]

try:
    from .modules import CholeskyMetric, CouplingChain, LearnedLeafModule
    from .train import TrainResult, train
except TreespecError:  # no torch: asking for one of these names raises that error

    def __getattr__(name: str):
        if name in __all__:
            from . import _torch  # noqa: F401  (raises the error that names the extra)
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
