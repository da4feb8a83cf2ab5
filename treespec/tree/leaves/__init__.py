"""Hand-designed leaves: the registry from a spec's ``leaf.type`` to its class."""

from __future__ import annotations

from .attractor import Attractor
from .base import Leaf, LeafContext
from .joint_limits import JointLimits
from .learned import Learned
from .obstacle import Obstacle
from .posture import Posture
from .regularizer import Regularizer

LEAVES: dict[str, type[Leaf]] = {
    "attractor": Attractor,
    "obstacle": Obstacle,
    "joint_limits": JointLimits,
    "posture": Posture,
    "regularizer": Regularizer,
    "learned": Learned,
}

__all__ = ["LEAVES", "Leaf", "LeafContext"]
