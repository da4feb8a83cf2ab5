"""Edge maps: the registry from a spec's ``map.type`` to its class."""

from __future__ import annotations

from .affine import Affine
from .base import EdgeMap, MapContext
from .expression import Expression
from .frame_axis import FrameAxis
from .frame_point import FramePoint
from .frame_rotation import FrameRotation
from .joints import JointsSelect
from .object_distance import ObjectDistance
from .plane_distance import PlaneDistance
from .point_distance import PointDistance
from .sphere_distance import SphereDistance

MAPS: dict[str, type[EdgeMap]] = {
    "frame_point": FramePoint,
    "frame_axis": FrameAxis,
    "frame_rotation": FrameRotation,
    "sphere_distance": SphereDistance,
    "plane_distance": PlaneDistance,
    "object_distance": ObjectDistance,
    "point_distance": PointDistance,
    "joints": JointsSelect,
    "affine": Affine,
    "expression": Expression,
}

__all__ = ["MAPS", "EdgeMap", "MapContext"]
