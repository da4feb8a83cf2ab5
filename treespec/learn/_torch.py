"""torch, or the one-line error that names the extra to install."""

from __future__ import annotations

from ..errors import TreespecError

try:
    import torch
    from torch import nn
except ImportError:  # pragma: no cover - exercised in a subprocess by the tests
    raise TreespecError("learning needs torch: pip install 'treespec[learn]'") from None

__all__ = ["nn", "torch"]
