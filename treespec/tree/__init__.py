"""The tree IR: pure data, importing no back end.

The robot (:mod:`.robot`), the parameter layout (:mod:`.params`), the nodes
and their edge maps (:mod:`.maps`), the leaves (:mod:`.leaves`), the collision
groups (:mod:`.collision`, :mod:`.geometry`) and the learned leaves' weights
(:mod:`.weights`), assembled from a checked spec by :func:`build_tree`.
"""

from .build import Node, Tree, build_tree, hand_designed, load_tree

__all__ = ["Node", "Tree", "build_tree", "hand_designed", "load_tree"]
