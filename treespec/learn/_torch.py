"""torch, or the one-line error that names the extra to install."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import TreespecError

try:
    import torch
    from torch import nn
except ImportError:  # pragma: no cover - exercised in a subprocess by the tests
    raise TreespecError("learning needs torch: pip install 'treespec[learn]'") from None

__all__ = ["float64_array", "fused_adam", "nn", "torch"]


def float64_array(t: torch.Tensor):
    """A float64 numpy copy of ``t`` (whatever its dtype and device): what the weights and
    checkpoint files hold, also after a float32 training."""
    return t.detach().cpu().numpy().astype("float64")


def fused_adam(params, **options):
    """torch's Adam in its fused form: one kernel for all the parameters instead of a few
    per tensor (the default form took about an eighth of a LASA training step on CPU)."""
    return torch.optim.Adam(params, fused=True, **options)

# torch.compile's options for the training steps of trees whose leaves are all learned on
# nodes affine in the joints (the trees the rollout phase takes: no kinematics in the
# graph): the graph's wrapper in C++ instead of Python. Their steps are small enough that
# calling each kernel from Python cost about a tenth of them (LASA: epoch step 0.91x,
# rollout step 0.89x); for a Panda tree with hand-designed leaves the C++ wrapper took gcc
# minutes to compile, so those keep the Python wrapper.
SMALL_GRAPH_OPTIONS: dict[str, str | int | bool | Callable[..., Any]] = {"cpp_wrapper": True}
