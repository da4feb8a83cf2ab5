"""treespec: declarative transform-tree motion policies.

>>> import treespec
>>> tree = treespec.load("examples/panda_reach.yaml")
>>> policy = tree.compile()
>>> qd = policy(q, target=[0.5, 0.0, 0.4])
"""

from __future__ import annotations

from ._version import __version__
from .errors import SpecError, TreespecError
from .policy.compiled import Policy, compile_policy, load, load_policy
from .tree.build import Tree, build_tree

__all__ = [
    "Policy", "SpecError", "Tree", "TreespecError", "__version__", "build_tree", "compile_policy",
    "load", "load_policy",
]
