"""Runtime parameters: named inputs of a compiled policy, packed in one vector.

A spec value written ``$name`` becomes a :class:`ParamRef` into that vector; a
literal becomes a constant. Both turn into CasADi expressions with ``sx``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import SpecError, did_you_mean
from .spec.source import PathKey, SourceMap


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
        offset = 0
        for name, value in values.items():
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            self.items[name] = Param(name, offset, arr.size, arr)
            offset += arr.size
        self.size = offset
        self.defaults = np.concatenate([p.default for p in self.items.values()]) \
            if self.items else np.zeros(0)

    def pack(self, overrides: dict[str, object] | None = None) -> np.ndarray:
        """The parameter vector with ``overrides`` (name -> value) applied."""
        vec = self.defaults.copy()
        for name, value in (overrides or {}).items():
            if name not in self.items:
                raise KeyError(f"unknown parameter '{name}'" + did_you_mean(name, self.items))
            p = self.items[name]
            arr = np.asarray(value, dtype=float)
            if arr.ndim > 1:
                raise ValueError(f"parameter '{name}' is a vector of size {p.size}, got an "
                                 f"array of shape {arr.shape}")
            arr = arr.ravel()
            if arr.size != p.size:
                raise ValueError(f"parameter '{name}' has size {p.size}, got {arr.size}")
            vec[p.offset:p.offset + p.size] = arr
        return vec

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
