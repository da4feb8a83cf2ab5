"""Geometry: signed distances to the primitives of a scene (and, later, robot bodies)."""

from .distance import (
    SHAPES,
    box_distance,
    capsule_distance,
    cylinder_distance,
    plane_distance,
    rotation_rpy,
    safe_norm,
    sphere_distance,
)

__all__ = ["SHAPES", "box_distance", "capsule_distance", "cylinder_distance", "plane_distance",
           "rotation_rpy", "safe_norm", "sphere_distance"]
