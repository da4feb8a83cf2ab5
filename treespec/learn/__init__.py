"""Learning the learnable leaves from demonstrations (needs the ``learn`` extra: torch).

Importing :mod:`treespec` works without torch; importing this package without
it raises a :class:`~treespec.errors.TreespecError` that names the extra.
"""

from __future__ import annotations

from ..errors import TreespecError

try:
    import torch  # noqa: F401
except ImportError:  # pragma: no cover - exercised in a subprocess by the tests
    raise TreespecError("learning needs torch: pip install 'treespec[learn]'") from None

from .modules import CholeskyMetric, CouplingChain, LearnedLeafModule  # noqa: E402
from .train import TrainResult, train  # noqa: E402

__all__ = ["CholeskyMetric", "CouplingChain", "LearnedLeafModule", "TrainResult", "train"]
