"""Runtime parameters: named inputs of a compiled policy, packed in one vector.

A spec value written ``$name`` becomes a :class:`ParamRef` into that vector; a
literal becomes a constant. Both turn into CasADi expressions with ``sx``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..arrays import real_array
from ..errors import SpecError, TreespecError, did_you_mean
from ..spec.source import PathKey, SourceMap


@dataclass(frozen=True)
class Param:
    name: str
    offset: int
    size: int
    default: np.ndarray


class Params:
    """The layout of the parameter vector: name -> (offset, size, default)."""

    def __init__(self, values: dict[str, float | list[float]]):
        self.items: dict[str, Param] = {}
        self.poses: set[str] = set()  # the parameters some goal uses as a pose (resolve_goal)
        offset = 0
        for name, value in values.items():
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            self.items[name] = Param(name, offset, arr.size, arr)
            offset += arr.size
        self.size = offset
        self.defaults = np.concatenate([p.default for p in self.items.values()]) \
            if self.items else np.zeros(0)

    def pack(self, overrides: dict[str, object] | None = None,
             states: int | None = None, base: np.ndarray | None = None) -> np.ndarray:
        """The parameter vector (size,) with ``overrides`` (name -> value) applied to
        ``base`` (default: the defaults).

        With ``states`` = N a value may also be given per state, shape (N, size); the
        result is then (N, size). The one check of runtime parameters: an unknown name,
        a value that is not numbers or of the wrong size or shape, and a goal pose that
        is not finite or whose quaternion is not of unit length raise
        :class:`~treespec.errors.TreespecError` saying which.
        """
        vec = (self.defaults if base is None else base).copy()
        per_state: dict[str, np.ndarray] = {}
        for name, value in (overrides or {}).items():
            p, arr, per_row = self.checked(name, value, states)
            if per_row:
                per_state[name] = arr
            else:
                vec[p.offset:p.offset + p.size] = arr.ravel()
        if not per_state or states is None:
            return vec
        P = np.tile(vec, (states, 1))
        for name, arr in per_state.items():
            p = self.items[name]
            P[:, p.offset:p.offset + p.size] = arr
        return P

    def checked(self, name: str, value: object,
                states: int | None = None) -> tuple[Param, np.ndarray, bool]:
        """(the parameter, ``value`` as floats, whether it is given per state): the checks
        of :meth:`pack` for one named value."""
        p = self.items.get(name)
        if p is None:
            raise TreespecError(f"unknown parameter '{name}'" + did_you_mean(name, self.items))
        arr = real_array(value, f"parameter '{name}'")
        per_row = states is not None and arr.ndim == 2
        if per_row and arr.shape != (states, p.size):
            raise TreespecError(f"parameter '{name}' per state must have shape "
                                f"({states}, {p.size}); got {arr.shape}")
        if not per_row and arr.ndim > 1:
            raise TreespecError(f"parameter '{name}' is a vector of size {p.size}, got an "
                                f"array of shape {arr.shape}")
        if not per_row and arr.size != p.size:
            raise TreespecError(f"parameter '{name}' has size {p.size}, got {arr.size}")
        if name in self.poses:
            for row in arr.reshape(-1, p.size):
                try:
                    check_pose(name, row)
                except ValueError as exc:
                    raise TreespecError(str(exc)) from None
        return p, arr, per_row

    def layout(self) -> list[dict]:
        return [{"name": p.name, "offset": p.offset, "size": p.size,
                 "default": p.default.tolist()} for p in self.items.values()]


@dataclass(frozen=True)
class Value:
    """A constant (``param`` None) or a reference to a parameter (``const`` unused)."""

    const: np.ndarray
    param: Param | None = None

    @property
    def size(self) -> int:
        return self.param.size if self.param else int(self.const.size)

    def sx(self, P: Any) -> Any:
        if self.param is not None:
            return P[self.param.offset:self.param.offset + self.param.size]
        return ca.DM(self.const)

    def numeric(self, pvec: np.ndarray) -> np.ndarray:
        if self.param is not None:
            return pvec[self.param.offset:self.param.offset + self.param.size]
        return self.const


def resolve_value(raw, params: Params, smap: SourceMap, path: PathKey,
                  size: int | None = None, what: str = "value") -> Value:
    """Turn a spec value (number, list or ``$name``) into a :class:`Value`.

    Raises a located :class:`SpecError` for unknown parameters and wrong sizes.
    """
    if isinstance(raw, str):
        name = raw[1:]
        if name not in params.items:
            raise SpecError(smap.issue(path, f"unknown parameter '${name}'"
                                       + did_you_mean(name, params.items)))
        val = Value(np.zeros(0), params.items[name])
    else:
        val = Value(np.atleast_1d(np.asarray(raw, dtype=float)))
    if size is not None and val.size != size:
        src = f" (parameter '{raw}')" if isinstance(raw, str) else ""
        raise SpecError(smap.issue(path, f"{what} must have {size} entries to match the node's "
                                   f"dimension, found {val.size}{src}"))
    return val


POSE_SIZE = 7  # x, y, z, qw, qx, qy, qz
UNIT_TOLERANCE = 1e-3  # hand-written quaternions (0.7071, ...); normalised where used


def check_pose(name: str, pose: np.ndarray) -> None:
    """A runtime goal pose: finite, its quaternion of unit length (ValueError)."""
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"parameter '{name}' is a goal pose; {pose.tolist()} is not finite")
    norm = float(np.linalg.norm(pose[3:7]))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(f"parameter '{name}' is a goal pose whose quaternion "
                         f"{pose[3:7].tolist()} is not of unit length (|q| = {norm:.6g})")


def _rotation_rows(w: Any, x: Any, y: Any, z: Any, s: Any) -> list[list[Any]]:
    """R = I + s [[-(y^2 + z^2), xy - wz, xz + wy], ...] for s = 2 / |q|^2, in any
    arithmetic (numbers, CasADi, :class:`_C` text)."""
    return [[1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
            [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
            [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)]]


def pose_rotation(quat: Any) -> Any:
    """The rotation of quaternion (w, x, y, z), normalised (numbers, numpy or CasADi)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    rows = _rotation_rows(w, x, y, z, 2.0 / (w * w + x * x + y * y + z * z))
    if isinstance(w, ca.SX | ca.MX):
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])
    return np.array(rows, dtype=float)


class _C:
    """A C expression built by Python arithmetic, so that one formula writes C too."""

    def __init__(self, text: str):
        self.text = text

    @staticmethod
    def of(v: Any) -> str:
        return v.text if isinstance(v, _C) else repr(float(v))

    def _op(self, op: str, other: Any, swap: bool = False) -> _C:
        a, b = (self.of(other), self.text) if swap else (self.text, self.of(other))
        return _C(f"({a} {op} {b})")

    def __add__(self, o: Any) -> _C: return self._op("+", o)
    def __radd__(self, o: Any) -> _C: return self._op("+", o, True)
    def __sub__(self, o: Any) -> _C: return self._op("-", o)
    def __rsub__(self, o: Any) -> _C: return self._op("-", o, True)
    def __mul__(self, o: Any) -> _C: return self._op("*", o)
    def __rmul__(self, o: Any) -> _C: return self._op("*", o, True)


@dataclass(frozen=True)
class PoseGoal:
    """A goal fixed in a runtime pose parameter [x, y, z, qw, qx, qy, qz]: the point
    p + R offset, or (``translate`` False) the direction R axis. Moving the pose moves
    every goal given in it. The quaternion is normalised where it is used."""

    param: Param
    vector: np.ndarray
    translate: bool
    const: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def size(self) -> int:
        return 3

    def sx(self, P: Any) -> Any:
        g = P[self.param.offset:self.param.offset + POSE_SIZE]
        out = pose_rotation(g[3:7]) @ ca.DM(self.vector)
        return g[0:3] + out if self.translate else out

    def numeric(self, pvec: np.ndarray) -> np.ndarray:
        g = np.asarray(pvec[self.param.offset:self.param.offset + POSE_SIZE], float)
        out = pose_rotation(g[3:7]) @ self.vector
        return g[0:3] + out if self.translate else out

    def c_code(self, out: str, par: str) -> str:
        """C statements that set ``double out[3]`` from the parameter pointer ``par``
        (the rotation of :func:`pose_rotation`, written as C)."""
        g = [_C(f"{par}[{self.param.offset + i}]") for i in range(POSE_SIZE)]
        w, x, y, z = g[3:7]
        rows = _rotation_rows(w, x, y, z, _C("s"))
        lines = [f"  {{ const double s = 2.0 / {(w * w + x * x + y * y + z * z).text};"]
        for i in range(3):
            value = sum((rows[i][j] * float(self.vector[j]) for j in range(3)),
                        start=g[i] if self.translate else _C("0.0"))
            lines.append(f"    {out}[{i}] = {value.text};")
        return "\n".join(lines) + " }\n"


def resolve_goal(raw, params: Params, smap: SourceMap, path: PathKey, size: int):
    """A leaf's goal: a value (see :func:`resolve_value`) or a goal in a pose parameter
    (``{pose: $name, offset: [...]}`` or ``{pose: $name, axis: [...]}``)."""
    if not hasattr(raw, "pose"):
        return resolve_value(raw, params, smap, path, size, "goal")
    name = raw.pose[1:]
    where = (*path, "pose")
    if name not in params.items:
        raise SpecError(smap.issue(where, f"unknown parameter '${name}'"
                                   + did_you_mean(name, params.items)))
    p = params.items[name]
    issues = []
    if p.size != POSE_SIZE:
        issues.append(smap.issue(("parameters", name), f"'{name}' is a goal pose: 7 numbers "
                                 f"[x, y, z, qw, qx, qy, qz], found {p.size}"))
    else:
        try:
            check_pose(name, p.default)
        except ValueError as exc:
            issues.append(smap.issue(("parameters", name), str(exc)))
    if size != 3:
        issues.append(smap.issue(path, f"a goal in a pose is a 3-D point or direction; this "
                                 f"leaf's node has dimension {size}"))
    if issues:
        raise SpecError(issues)
    params.poses.add(name)
    translate = raw.axis is None
    vector = np.asarray(raw.axis if not translate else raw.offset or [0.0, 0.0, 0.0], float)
    return PoseGoal(p, vector, translate)
