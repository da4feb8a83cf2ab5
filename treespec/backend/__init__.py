"""The back end: the tree IR as CasADi graphs and C.

:mod:`.graph` builds the CasADi graph of a tree, with the one pullback that
the introspection functions, the deployable blocks (:mod:`.blocks`) and the
C export use; :mod:`.learned_c` and :mod:`.collision_c` write the
hand-written C of learned and collision leaves; :mod:`.codegen` generates the
deployed C as text (the same on every machine); :mod:`.native` builds it,
cached, for calls from Python.
"""
