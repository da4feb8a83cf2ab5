"""The compiled policy: qd = pi(q, params), plus its terms, tasks and potential.

numpy in, numpy out. Single calls and batches go through a compiled C
library (built once and cached, see :mod:`treespec.backend.native`) when a C compiler
is available, else through CasADi's virtual machine. The other outputs
(``terms``, ``task``, ``potential``, ``leaf``) use the CasADi Functions.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path

import casadi as ca
import numpy as np

from .._version import __version__
from ..arrays import REAL_KINDS, real_array
from ..backend.blocks import compile_functions
from ..backend.codegen import DeployedC, deployed_c, export_c
from ..backend.native import NativeFunction, build_native, usable_cpus
from ..errors import NativeBuildError, NonFiniteError, TreespecError, TreespecWarning, did_you_mean
from ..files import read_regular
from ..spec import load_spec, load_spec_text
from ..tree.build import Tree, build_tree
from ..tree.urdf import MAX_URDF_BYTES
from ..tree.weights import (
    apply_weights,
    load_weights,
    save_weights,
    tree_weights,
    untrained_leaves,
    weights_key,
    weights_record,
)
from .saved import cross_check, read_saved, save_policy


class Parameters:
    """Runtime parameters checked and packed once, for calls that reuse them.

    Made by :meth:`Policy.parameters` and passed as the second argument:
    ``policy(q, P)``, ``policy.batch(Q, P)``; such a call costs what a call with the
    defaults costs (the vector is handed to the C as it is). :meth:`update` changes
    some values in place, with the checks of a call. Update between calls, not while
    another thread calls with the same object.
    """

    __slots__ = ("_layout", "_vector", "_ptr")

    def __init__(self, layout, vector: np.ndarray):
        self._layout = layout
        self._vector = np.zeros(max(layout.size, 1))  # the C reads at least one value
        self._vector[:layout.size] = vector
        self._ptr = self._vector.ctypes.data  # the C reads here: set once, never from outside

    @property
    def ptr(self) -> int:
        """The address of the packed vector (read-only; it lives as long as the object)."""
        return self._ptr

    @property
    def vector(self) -> np.ndarray:
        """A copy of the packed vector (size,), in the policy's parameter layout."""
        return self._vector[:self._layout.size].copy()

    def update(self, **values) -> Parameters:
        """Set the named parameters (checked as a call checks them); returns self."""
        checked = [self._layout.checked(name, value) for name, value in values.items()]
        for p, arr, _ in checked:  # written once all are checked: a refused call changes none
            self._vector[p.offset:p.offset + p.size] = arr.ravel()
        return self

    def __repr__(self) -> str:
        v = self._vector
        return "Parameters(" + ", ".join(
            f"{p.name}={v[p.offset:p.offset + p.size].tolist()}"
            for p in self._layout.items.values()) + ")"


class Policy:
    """A compiled transform-tree policy.

    Attributes: ``name``; ``joint_names`` (the order of q); ``params`` (the
    parameter layout); ``functions`` (CasADi Functions by role: ``policy``,
    ``terms``, ``potential``, ``task_<node>``, ``leaf_<leaf>``); ``native_message``
    (why the C fast path is not used, or None).

    Calls check their input: q must have shape (dof,) (``batch``: (N, dof)),
    parameters their names and sizes. NaN or infinity in q or the parameters, or
    in the result, raise :class:`~treespec.errors.NonFiniteError` with the
    exported C's status (1 input, 2 result), on the C and the CasADi path alike.
    A policy may be called from several threads at once. ``threads``: on the C path a
    batch of at least 4096 states is split over this many threads (default None: every
    CPU the process may use; 1: the calling thread only); the results are the same.
    """

    def __init__(self, tree: Tree, functions: Mapping[str, ca.Function], manifest: dict,
                 native: NativeFunction | None = None, native_message: str | None = None,
                 deployed: DeployedC | None = None):
        self.name, self.joint_names, self.params = tree.name, list(tree.robot.joint_names), \
            tree.params
        self.functions = functions
        self.manifest = manifest
        self.dof = len(self.joint_names)
        self._qshape = (self.dof,)
        self._tree = tree  # the deployed C is generated from it when first asked for
        self._deployed = deployed
        self._native = native
        self.native_message = native_message
        self._maps: dict[int, ca.Function] = {}
        # batches of at least 2 x 2048 states on the C path run on this many threads
        # (None: every CPU this process may use; 1: the calling thread only)
        self._threads: int | None = None

    @property
    def threads(self) -> int | None:
        """Threads for a batch of at least 2 x 2048 states on the C path: None (every CPU
        this process may use) or a whole number >= 1."""
        return self._threads

    @threads.setter
    def threads(self, value: int | None) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(
                value, int | np.integer) or value < 1):
            raise TreespecError(f"threads must be None or a whole number >= 1, got {value!r} "
                                f"({type(value).__name__})")
        self._threads = None if value is None else int(value)

    def deployed_c(self) -> DeployedC:
        """The deployed policy's C text (generated once): what the export writes and the
        native library is built from."""
        if self._deployed is None:
            self._deployed = deployed_c(self._tree)
        return self._deployed

    @property
    def backend(self) -> str:
        return "c" if self._native is not None else "casadi"

    # ------------------------------------------------------------- calling
    def parameters(self, **values) -> Parameters:
        """``values`` (name -> value, the others at their defaults) checked and packed
        once: pass the result as ``policy(q, P)`` or ``policy.batch(Q, P)``."""
        return Parameters(self.params, self.params.pack(values))

    def _pvec(self, params: dict) -> np.ndarray:
        return self.params.pack(params) if params else self.params.defaults

    def _prepared(self, prepared, params: dict) -> np.ndarray:
        """The vector of a Parameters argument, checked to be one made for this policy."""
        if type(prepared) is not Parameters:
            raise TreespecError(f"the argument after q must be a Parameters object from "
                                f"policy.parameters(...), got {type(prepared).__name__}; "
                                "give parameters by name: policy(q, target=...)")
        if prepared._layout is not self.params:
            raise TreespecError("these Parameters were made by another policy; make them with "
                                "this one's parameters(...)")
        if params:
            raise TreespecError(f"parameters by name ({', '.join(params)}) beside a "
                                "Parameters object: update the object instead")
        return prepared._vector[:self.params.size]

    @property
    def command_limits(self) -> dict[str, np.ndarray]:
        """The robot's command limits, per joint (``velocity`` bounds the policy;
        ``acceleration`` and ``jerk`` are the rate-limited step's); inf: unbounded."""
        robot = self._tree.robot
        return {k: np.full(self.dof, np.inf) if getattr(robot, k, None) is None
                else np.array(getattr(robot, k), float)
                for k in ("velocity", "acceleration", "jerk")}

    def step(self, rate: float = 1000.0, limited: bool = True):
        """A :class:`~treespec.policy.limiter.PolicyStep`: this policy behind the rate
        limiter at ``rate`` Hz (``limited`` False: the policy's command as it is)."""
        from .limiter import PolicyStep

        return PolicyStep(self, rate, limited)

    def _as_q(self, q) -> np.ndarray:
        """q as a float array of shape (dof,), or a TreespecError saying what it is."""
        arr = real_array(q, f"q ({self.dof} joints: {', '.join(self.joint_names)})")
        if arr.shape != self._qshape:
            hint = "; for many states use policy.batch" if arr.ndim == 2 else ""
            raise TreespecError(f"q must have shape ({self.dof},), one value per joint "
                                f"({', '.join(self.joint_names)}); got shape {arr.shape}{hint}")
        return arr

    def __call__(self, q, prepared: Parameters | None = None, /, **params) -> np.ndarray:
        """qd (dof,) for q (dof,); parameters by name override their defaults, or come
        packed in ``prepared`` (:meth:`parameters`)."""
        native = self._native
        if prepared is not None:
            if type(prepared) is not Parameters or prepared._layout is not self.params \
                    or params:
                self._prepared(prepared, params)  # raises, saying which
            if native is None:
                return self._casadi_one(q, prepared._vector[:self.params.size])
        elif native is None:
            return self._casadi_one(q, self._pvec(params))
        try:  # this thread's buffers (the checks here cost about 0.1 us)
            b = native._local.b
        except AttributeError:
            b = native.buffers()
        if type(q) is not np.ndarray or q.shape != self._qshape or \
                q.dtype.kind not in REAL_KINDS:  # a list, a wrong shape, not real numbers
            q = self._as_q(q)
        b.q[:] = q
        if prepared is not None:
            rc = native._one(b.pq, prepared._ptr, b.pout)
        elif params:
            b.p[:self.params.size] = self._pvec(params)
            rc = native._one(b.pq, b.pp, b.pout)
        else:
            rc = native._one(b.pq, native.defaults_ptr, b.pout)
        if rc:
            raise self._nonfinite(rc, b.q, self._batch_params(None, prepared, params))
        return b.out.copy()

    def _casadi_one(self, q, pv: np.ndarray) -> np.ndarray:
        qv = self._as_q(q)
        if not (np.isfinite(qv).all() and np.isfinite(pv).all()):
            raise self._nonfinite(1, qv, pv)
        out = np.asarray(self.functions["policy"](qv, pv)).reshape(-1)
        if not np.isfinite(out).all():
            raise self._nonfinite(2, qv, pv)
        return out

    def _nonfinite(self, status: int, q: np.ndarray, pv: np.ndarray) -> NonFiniteError:
        if status == 1:
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            bad += [p.name for p in self.params.items.values()
                    if not np.isfinite(pv[p.offset:p.offset + p.size]).all()]
            return NonFiniteError(f"NaN or infinity in the input ({', '.join(bad)}); the "
                                  "policy returns nothing for it (status 1)", 1)
        return NonFiniteError("the policy's result is not finite at this q (a singular "
                              "metric with regularization 0, or a formula outside its "
                              "domain); status 2", 2)

    def batch(self, Q, prepared: Parameters | None = None, /, **params) -> np.ndarray:
        """qd (N, dof) for Q (N, dof). A parameter may be given per state, shape (N, size),
        or all of them packed in ``prepared`` (:meth:`parameters`).

        Raises :class:`~treespec.errors.NonFiniteError` for the first state whose input
        or result is not finite; :meth:`batch_status` reports each state instead.
        """
        out, status = self.batch_status(Q, prepared, **params)
        if status is not None and status.any():
            k = int(np.flatnonzero(status)[0])
            P = self._batch_params(len(status), prepared, params)
            raise NonFiniteError(f"state {k} of {len(status)}: " + str(self._nonfinite(
                int(status[k]), np.asarray(Q, float)[k], P if P.ndim == 1 else P[k]
            ).issues[0].message), int(status[k]))
        return out

    def _batch_params(self, n: int | None, prepared, params: dict) -> np.ndarray:
        if prepared is not None:
            return self._prepared(prepared, params)
        return self.params.pack(params, states=n) if params else self.params.defaults

    def batch_status(self, Q, prepared: Parameters | None = None, /,
                     **params) -> tuple[np.ndarray, np.ndarray | None]:
        """(qd (N, dof), status): each state's status (0 ok, 1 input, 2 result not
        finite; its qd zeroed), or None when all succeeded."""
        Q = self._as_batch(Q)
        n = Q.shape[0]
        P = self._batch_params(n, prepared, params)
        if n == 0:
            return np.zeros((0, self.dof)), None
        if self._native is not None:
            return self._native.many(Q, P, self.threads or usable_cpus())
        f = self._maps.get(n)
        if f is None:
            f = self._maps[n] = self.functions["policy"].map(n, "serial")
        Pm = np.broadcast_to(P, (n, self.params.size)) if P.ndim == 1 else P
        out = np.asarray(f(Q.T, Pm.T)).T.reshape(n, self.dof)
        status = np.where(np.isfinite(Q).all(1) & np.isfinite(Pm).all(1), 0, 1)
        status[(status == 0) & ~np.isfinite(out).all(1)] = 2
        if not status.any():
            return out, None
        out[status != 0] = 0.0
        return out, status.astype(np.intc)

    def _as_batch(self, Q) -> np.ndarray:
        arr = real_array(Q, f"Q (N states x {self.dof} joints)")
        if arr.ndim != 2 or arr.shape[1] != self.dof:
            raise TreespecError(f"Q must have shape (N, {self.dof}), one row per state and "
                                f"one column per joint; got shape {arr.shape}")
        return arr

    def _call(self, role: str, q, params: dict):
        if role not in self.functions:
            known = [k for k in self.functions if k.startswith(role.split("_")[0])]
            raise TreespecError(f"no function '{role}'" + did_you_mean(role, known))
        qv, pv = self._as_q(q), self._pvec(params)
        if not (np.isfinite(qv).all() and np.isfinite(pv).all()):
            raise self._nonfinite(1, qv, pv)
        out = self.functions[role](qv, pv)
        out = tuple(np.asarray(o) for o in (out if isinstance(out, tuple) else (out,)))
        if not all(np.isfinite(o).all() for o in out):
            raise NonFiniteError(f"{role}: " + str(self._nonfinite(2, qv, pv).issues[0].message),
                                 2)
        return out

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

    def distances(self, leaf: str, q, **params) -> tuple[np.ndarray, np.ndarray]:
        """A collision leaf's signed pair distances d (pairs,) and dd/dq (pairs x dof),
        in the order of ``pair_names(leaf)``."""
        d, J = self._call(f"distances_{leaf}", q, params)
        return d.reshape(-1), J

    def pair_names(self, leaf: str) -> list[str]:
        """``<body>_<i>_<object>`` or ``<body>_<i>_<body>_<j>`` for each pair of a
        collision leaf."""
        names = self.manifest.get("collision", {}).get(leaf)
        if names is None:
            raise TreespecError(f"'{leaf}' is not a collision leaf" + did_you_mean(
                leaf, self.manifest.get("collision", {})))
        return list(names)

    # ------------------------------------------------------------- storage
    def save(self, directory: str | Path, force: bool = False) -> Path:
        """Write the policy as data: its spec, URDF and weights, every CasADi Function
        (for use without treespec) and ``manifest.json`` (see :mod:`treespec.policy.saved`).
        ``directory`` is new or empty, or was written by treespec before (``force=True``
        replaces it); it is written whole or not at all."""
        return save_policy(self, directory, force)

    def export_c(self, directory: str | Path, build: bool = True, force: bool = False):
        """Write the dependency-free C99 export (see :mod:`treespec.backend.codegen`) into
        a new or empty folder, or one treespec wrote before (``force=True``)."""
        return export_c(self, directory, build, force)

    def __reduce__(self):
        """Pickling and deep copies send the policy's data (its merged spec, its URDF's
        text, its weights as safetensors bytes) and rebuild it from them on the other side,
        as :func:`load_policy` does; no compiled code or CasADi object is pickled."""
        tree = self._tree
        if tree is None:
            raise TreespecError("this policy was not compiled from a tree and cannot be "
                                "pickled or copied")
        return (_rebuild, (policy_state(self),))

    def __repr__(self) -> str:
        return (f"Policy('{self.name}', dof={self.dof}, params={list(self.params.items)}, "
                f"backend={self.backend})")


def build_manifest(tree) -> dict:
    return {
        "treespec_version": __version__,
        "format": 2,
        "name": tree.name,
        "spec_sha256": tree.source.sha256,
        "weights_key": weights_key(tree),
        "dof": tree.robot.dof,
        "joint_names": tree.robot.joint_names,
        "parameters": tree.params.layout(),
        "regularization": tree.regularization,
        "nodes": {n: {"dim": node.dim, "parent": node.parent,
                      "map": node.map.type if node.map else None}
                  for n, node in tree.nodes.items()},
        "leaves": {n: {"type": leaf.type, "node": leaf.node} for n, leaf in tree.leaves.items()},
        "collision": {n: [p.name(g.spheres) for p in g.pairs] for n, g in tree.groups.items()},
        "weights": weights_record(tree),
    }


def policy_state(policy: Policy) -> dict:
    """What :func:`_rebuild` needs to make ``policy`` again: text and bytes only."""
    import tempfile

    tree = policy._tree
    state = {"spec": tree.source.text, "file": tree.source.source.file,
             "urdf": None if tree.robot.urdf_path is None else
             read_regular(tree.robot.urdf_path, MAX_URDF_BYTES, "URDF"),
             "weights": None, "native": policy._native is not None,
             "threads": policy.threads, "manifest": policy.manifest}
    if any(leaf.learnable for leaf in tree.leaves.values()):
        with tempfile.TemporaryDirectory(prefix="treespec-copy-") as tmp:
            state["weights"] = save_weights(Path(tmp) / "w.safetensors",
                                            tree_weights(tree)).read_bytes()
    return state


def _rebuild(state: dict) -> Policy:
    """The policy of a :func:`policy_state` (an unpickled or deep-copied policy)."""
    import atexit
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="treespec-copy-"))  # the tree reads its URDF later
    atexit.register(shutil.rmtree, folder, True)
    urdf = None
    if state["urdf"] is not None:
        urdf = folder / "robot.urdf"
        urdf.write_bytes(state["urdf"])
    tree = build_tree(load_spec_text(state["spec"], state["file"], folder), urdf)
    if state["weights"] is not None:
        path = folder / "weights.safetensors"
        path.write_bytes(state["weights"])
        tree = tree.copy()
        apply_weights(tree, load_weights(path), path)
    policy = assemble(tree, state["native"])
    policy.threads = state["threads"]
    if policy.manifest != state["manifest"]:
        raise TreespecError(f"{policy.name}: the rebuilt policy differs from the one sent "
                            "(another treespec version on the receiving side?)")
    return policy


def assemble(tree: Tree, native: bool = True) -> Policy:
    """The policy of ``tree``: its CasADi Functions and, with ``native``, its deployed C
    built by the back end (cached); a build that fails is one warning naming the cause,
    and the policy then runs on CasADi's virtual machine."""
    functions, manifest = compile_functions(tree), build_manifest(tree)
    untrained = untrained_leaves(tree)
    if untrained:
        warnings.warn(f"the learned leaves {', '.join(untrained)} hold their initial "
                      "(untrained) weights: their part of the policy is arbitrary; train "
                      "them (treespec train) and compile with --weights", TreespecWarning,
                      stacklevel=4)
    if not native:
        return Policy(tree, functions, manifest)
    deployed = deployed_c(tree)
    try:
        library = build_native(deployed.name + "_casadi_policy", deployed.text, deployed.sizes,
                               deployed.native, tree.robot.dof, tree.params.defaults)
    except NativeBuildError as exc:
        message = f"{exc}; the policy runs on CasADi's virtual machine instead (10-30x slower)"
        warnings.warn(message, TreespecWarning, stacklevel=4)
        return Policy(tree, functions, manifest, None, message, deployed)
    return Policy(tree, functions, manifest, library, None, deployed)


def compile_policy(tree: Tree, weights: str | Path | None = None, native: bool = True,
                   check_spec: bool = True) -> Policy:
    """Compile ``tree`` into a callable :class:`Policy`.

    ``weights``: a file written by ``treespec train``; its learned weights are baked
    into the CasADi graph as constants (no torch at run time). ``check_spec=False``
    uses weights trained for other learned leaves or another tree above them, as long
    as the shapes fit. ``native``: call the policy through a compiled C library (built
    once and cached) when a C compiler is available.
    """
    if weights is not None:
        if not any(s.type == "learned" for s in tree.source.spec.leaves.values()):
            raise TreespecError(f"{weights}: the spec '{tree.name}' has no learned leaves, so "
                                "there is nothing to set weights for; leave the weights out")
        tree = tree.copy()
        loaded = load_weights(weights)
        if not loaded.complete:
            warnings.warn(f"{weights}: a checkpoint of training run {loaded.run} at epoch "
                          f"{loaded.epoch}, which had not finished (its best weights so far)",
                          TreespecWarning, stacklevel=3)
        apply_weights(tree, loaded, weights, check_spec=check_spec)
    return assemble(tree, native)


@dataclass
class CompilableTree(Tree):
    """A tree that compiles itself (what :func:`treespec.load` returns):
    ``tree.compile(...)`` is :func:`compile_policy` ``(tree, ...)``."""

    def compile(self, weights: str | Path | None = None, native: bool = True,
                check_spec: bool = True) -> Policy:
        return compile_policy(self, weights, native, check_spec)


def compilable(tree: Tree) -> CompilableTree:
    """``tree`` with a ``compile`` method (the same data, not a copy)."""
    if isinstance(tree, CompilableTree):
        return tree
    return CompilableTree(**{f.name: getattr(tree, f.name) for f in fields(Tree)})


def load(path: str | Path) -> CompilableTree:
    """Read a spec file and build its tree (located errors on bad input)."""
    return compilable(build_tree(load_spec(path)))


def load_policy(directory: str | Path, native: bool = True) -> Policy:
    """Load a policy written by :meth:`Policy.save`: checked, then rebuilt from its data."""
    tree, manifest = read_saved(directory)
    policy = assemble(tree, native)
    cross_check(Path(directory), manifest, policy)
    return policy
