"""Scene objects as the tree sees them: shapes whose pose may be a runtime parameter.

``build_scene`` checks the spec's ``scene`` (sizes, parameter references) and
gives each object a ``distance(x, P)``: the signed distance (m) from a world
point to its surface, as a CasADi expression of the point and the parameter
vector. The same objects are the evaluation's collision world (``pose``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ...spec.source import SourceMap
from ..params import Params, Value, resolve_value
from .distance import (
    box_distance,
    capsule_distance,
    cylinder_distance,
    rotation_rpy,
    sphere_distance,
)


@dataclass
class SceneObject:
    """One object: its spec, and its position and angles as parameter-aware values."""

    name: str
    spec: Any
    position: Value
    rpy: Value

    @property
    def type(self) -> str:
        return self.spec.type

    def distance(self, x: Any, P: Any) -> Any:
        """Signed distance from world point x (3) to the surface (m; negative inside)."""
        s, pos, rpy = self.spec, self.position.sx(P), self.rpy.sx(P)
        if s.type == "sphere":
            return sphere_distance(x, pos, s.radius)
        if s.type == "box":
            return box_distance(x, ca.DM(s.size), pos, rpy)
        if s.type == "cylinder":
            return cylinder_distance(x, s.radius, s.length, pos, rpy)
        axis = rotation_rpy(rpy)[:, 2] * (0.5 * s.length)
        return capsule_distance(x, pos - axis, pos + axis, s.radius)

    def pose(self, pvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Numeric position (3) and roll-pitch-yaw (3) for a parameter vector."""
        return (np.asarray(self.position.numeric(pvec), float),
                np.asarray(self.rpy.numeric(pvec), float))

    def describe(self) -> str:
        return self.type


def build_scene(scene: dict, params: Params, smap: SourceMap) -> dict[str, SceneObject]:
    out = {}
    for name, spec in scene.items():
        path = ("scene", name)
        position = resolve_value(spec.position, params, smap, (*path, "position"), 3, "position")
        rpy = resolve_value(getattr(spec, "rpy", [0.0, 0.0, 0.0]), params, smap, (*path, "rpy"),
                            3, "rpy")
        out[name] = SceneObject(name, spec, position, rpy)
    return out
