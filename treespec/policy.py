"""The compiled policy: qd = pi(q, params), plus its terms, tasks and potential.

numpy in, numpy out. Single calls and batches go through a compiled C
library (built once and cached, see :mod:`treespec.native`) when a C compiler
is available, else through CasADi's virtual machine. The other outputs
(``terms``, ``task``, ``potential``, ``leaf``) use the CasADi Functions.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np

from . import __version__
from .errors import TreespecError, did_you_mean
from .params import Params

MANIFEST = "manifest.json"


class Policy:
    """A compiled transform-tree policy.

    Attributes: ``name``; ``joint_names`` (the order of q); ``params`` (the
    parameter layout); ``functions`` (CasADi Functions by role: ``policy``,
    ``terms``, ``potential``, ``task_<node>``, ``leaf_<leaf>``).
    """

    def __init__(self, name: str, joint_names: list[str], params: Params,
                 functions: dict[str, ca.Function], manifest: dict, native: bool = True,
                 tree=None):
        self.name, self.joint_names, self.params = name, list(joint_names), params
        self.functions = functions
        self.manifest = manifest
        self.dof = len(self.joint_names)
        self._tree = tree  # kept for the learned leaves' C (``fast``), built when first needed
        self._fast: tuple[dict[str, ca.Function], str] | None = None
        self._fast_built = False
        self._native = None
        if native:
            fast = self.fast
            f, extra = (fast[0]["c_policy"], fast[1]) if fast else (functions["c_policy"], "")
            self._native = _load_native(f, self.dof, params.size, extra)
        self._native_has_defaults = False  # whether its parameter buffer holds the defaults
        self._maps: dict[int, ca.Function] = {}

    # ------------------------------------------------------------ building
    @classmethod
    def from_tree(cls, tree, native: bool = True) -> Policy:
        from .compile import compile_functions

        compiled = compile_functions(tree)
        return cls(tree.name, tree.robot.joint_names, tree.params, compiled.all(),
                   build_manifest(tree), native, tree)

    @property
    def fast(self) -> tuple[dict[str, ca.Function], str] | None:
        """Deployable functions whose learned leaves call hand-written C, and that C.

        None when the policy has no such leaves, no C compiler is found, or it was
        loaded from disk (no tree): then the MX code of ``functions`` serves.
        """
        if not self._fast_built:
            self._fast_built = True
            if self._tree is not None:
                from .blocks import deploy_functions
                from .learned_c import fast_leaves

                leaf_functions, source = fast_leaves(self._tree)
                if leaf_functions:
                    self._fast = (deploy_functions(self._tree, leaf_functions=leaf_functions),
                                  source)
        return self._fast

    @property
    def backend(self) -> str:
        return "c" if self._native is not None else "casadi"

    # ------------------------------------------------------------- calling
    def _pvec(self, params: dict) -> np.ndarray:
        if not params:
            return self.params.defaults
        try:
            return self.params.pack(params)
        except KeyError as exc:
            raise TreespecError(str(exc.args[0])) from None
        except ValueError as exc:
            raise TreespecError(str(exc)) from None

    def __call__(self, q, **params) -> np.ndarray:
        """qd (dof,) for q (dof,); parameters by name override their defaults."""
        native = self._native
        if native is not None:
            if params or not self._native_has_defaults:  # copy parameters only when they change
                native.set_params(self._pvec(params))
                self._native_has_defaults = not params
            return native.one(q)
        return np.asarray(self.functions["policy"](q, self._pvec(params))).reshape(-1)

    def batch(self, Q, **params) -> np.ndarray:
        """qd (N, dof) for Q (N, dof). A parameter may be given per state, shape (N, size)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        P = self._batch_params(Q.shape[0], params)
        if self._native is not None:
            return self._native.many(Q, P)
        f = self._maps.get(Q.shape[0])
        if f is None:
            f = self._maps[Q.shape[0]] = self.functions["policy"].map(Q.shape[0], "serial")
        Pm = np.broadcast_to(P, (Q.shape[0], self.params.size)) if P.ndim == 1 else P
        return np.asarray(f(Q.T, Pm.T)).T

    def _batch_params(self, n: int, params: dict) -> np.ndarray:
        per_state = {k: np.asarray(v, float) for k, v in params.items()
                     if np.ndim(v) == 2}
        base = self._pvec({k: v for k, v in params.items() if k not in per_state})
        if not per_state:
            return base
        P = np.tile(base, (n, 1))
        for k, v in per_state.items():
            item = self.params.items[k]
            P[:, item.offset:item.offset + item.size] = v
        return P

    def _call(self, role: str, q, params: dict):
        if role not in self.functions:
            known = [k for k in self.functions if k.startswith(role.split("_")[0])]
            raise TreespecError(f"no function '{role}'" + did_you_mean(role, known))
        out = self.functions[role](np.asarray(q, float), self._pvec(params))
        out = out if isinstance(out, tuple) else (out,)
        return tuple(np.asarray(o) for o in out)

    def potential(self, q, **params) -> float:
        """The root potential Phi_r(q) = sum_k Phi_k(psi_k(q))."""
        return float(self._call("potential", q, params)[0].item())

    def terms(self, q, **params) -> tuple[np.ndarray, np.ndarray]:
        """Root metric M_r (dof x dof, without eps_r) and force p_r (dof,)."""
        M, p = self._call("terms", q, params)
        return M, p.reshape(-1)

    def task(self, node: str, q, **params) -> tuple[np.ndarray, np.ndarray]:
        """A node's coordinates z (n,) and Jacobian dz/dq (n x dof)."""
        z, J = self._call(f"task_{node}", q, params)
        return z.reshape(-1), J

    def leaf(self, name: str, q, **params) -> tuple[np.ndarray, np.ndarray]:
        """A leaf's (p, M) pulled back to the root: J^T p (dof,), J^T M J (dof x dof)."""
        p, M = self._call(f"leaf_{name}", q, params)
        return p.reshape(-1), M

    # ------------------------------------------------------------- storage
    def save(self, directory: str | Path) -> Path:
        """Write every Function (CasADi serialization) and ``manifest.json``."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for role, f in self.functions.items():
            f.save(str(directory / f"{role}.casadi"))
        manifest = dict(self.manifest, functions=sorted(self.functions))
        (directory / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
        return directory

    def export_c(self, directory: str | Path, build: bool = True):
        """Write the dependency-free C99 export (see :mod:`treespec.codegen`)."""
        from .codegen import export_c

        return export_c(self, directory, build)

    def __repr__(self) -> str:
        return (f"Policy('{self.name}', dof={self.dof}, params={list(self.params.items)}, "
                f"backend={self.backend})")


def _load_native(f: ca.Function, dof: int, n_par: int, extra_source: str = ""):
    from .native import NativeFunction, build_library

    # learned leaves' loops vectorise only at -O3 with the machine's vector width (4x here);
    # the library is built for, and cached on, the machine that calls it
    flags = ("-O3", "-march=native") if extra_source else ("-O2",)
    lib = build_library(f, flags, extra_source)
    return None if lib is None else NativeFunction(lib, f.name(), dof, n_par, dof)


def build_manifest(tree) -> dict:
    return {
        "treespec_version": __version__,
        "format": 1,
        "name": tree.name,
        "spec_sha256": tree.source.sha256,
        "spec_file": tree.source.source.file,
        "dof": tree.robot.dof,
        "joint_names": tree.robot.joint_names,
        "parameters": tree.params.layout(),
        "regularization": tree.regularization,
        "nodes": {n: {"dim": node.dim, "parent": node.parent,
                      "map": node.map.type if node.map else None}
                  for n, node in tree.nodes.items()},
        "leaves": {n: {"type": leaf.type, "node": leaf.node} for n, leaf in tree.leaves.items()},
    }


def load_policy(directory: str | Path, native: bool = True) -> Policy:
    """Load a policy written by :meth:`Policy.save` (no spec or URDF needed)."""
    directory = Path(directory)
    try:
        manifest = json.loads((directory / MANIFEST).read_text())
        functions = {role: ca.Function.load(str(directory / f"{role}.casadi"))
                     for role in manifest["functions"]}
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        raise TreespecError(f"{directory}: not a saved treespec policy ({exc})") from None
    params = Params({p["name"]: p["default"] for p in manifest["parameters"]})
    return Policy(manifest["name"], manifest["joint_names"], params, functions, manifest, native)
