"""The policy: a compiled tree's artefacts, called from Python.

:func:`compile_policy` asks the back end for a tree's functions and its
native library; :class:`Policy` calls them; :mod:`.saved` writes a policy as
data and reads it back (rebuilt from its spec, URDF and weights).
"""

from .compiled import (
    CompilableTree,
    Parameters,
    Policy,
    build_manifest,
    compilable,
    compile_policy,
    load,
    load_policy,
)

__all__ = ["CompilableTree", "Parameters", "Policy", "build_manifest", "compilable",
           "compile_policy", "load", "load_policy"]
