"""treespec: declarative transform-tree motion policies.

>>> import treespec
>>> tree = treespec.load("examples/panda_reach.yaml")
>>> policy = tree.compile()
>>> qd = policy(q, target=[0.5, 0.0, 0.4])
"""

from __future__ import annotations

__version__ = "0.1.0"

from .errors import SpecError, TreespecError  # noqa: E402  (after __version__, used by policy)
from .policy import Policy  # noqa: E402
from .saved import load_policy  # noqa: E402
from .tree import Tree, build_tree, load  # noqa: E402

__all__ = [
    "Policy", "SpecError", "Tree", "TreespecError", "__version__", "build_tree", "load",
    "load_policy",
]
