"""treespec: declarative transform-tree motion policies.

>>> import treespec
>>> tree = treespec.load("examples/panda_reach.yaml")
>>> policy = tree.compile()
>>> qd = policy(q, target=[0.5, 0.0, 0.4])

The names below are imported when first used, so that ``import treespec`` (and the
command line's ``--help``) does not pay for CasADi, numpy and Pinocchio before it needs
them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._version import __version__
from .errors import SpecError, TreespecError

if TYPE_CHECKING:
    from .policy.compiled import Policy, compile_policy, load, load_policy
    from .tree.build import Tree, build_tree

_LAZY = {"Policy": "policy.compiled", "compile_policy": "policy.compiled",
         "load": "policy.compiled", "load_policy": "policy.compiled",
         "Tree": "tree.build", "build_tree": "tree.build"}

__all__ = [
    "Policy", "SpecError", "Tree", "TreespecError", "__version__", "build_tree", "compile_policy",
    "load", "load_policy",
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'treespec' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
