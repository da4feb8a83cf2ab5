"""Signed distances from a point to the primitives users place in a scene.

Every function takes CasADi expressions (SX or MX) or numbers and returns the
signed distance d (m): positive outside, zero on the surface, negative inside,
where |d| inside is the distance to the nearest point of the surface. The
values are exact (the tests compare them with coal's distance queries).

The non-smooth set, and what the compiled policy does there:

- Norms are ``safe_norm``: |v| for |v| >= 1e-12, and |v|^2 / 1e-12 below, so
  the value is off by at most 1e-12 and the gradient is finite (zero at v = 0)
  where |v| has none: at a sphere's centre, on a capsule's segment, on a
  cylinder's axis, on a box's surface seen from outside.
- Box edges and corners, outside: the gradient is the unit vector from the
  nearest surface point, continuous around the edge. Inside, the distance is
  the largest of the per-axis face distances, so on the planes where two faces
  are equally near (the box's medial planes) the gradient jumps from one
  face's normal to the other's; either is a direction out of the box.
- ``|x|`` at x = 0 (the box's and cylinder's mid-planes) has CasADi's
  derivative sign(0) = 0 there: finite.

Poses are a position and roll-pitch-yaw angles (rad, R = Rz(yaw) Ry(pitch)
Rx(roll), as in URDF), either of which may be a runtime parameter.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

EPS = 1e-12  # below this length, norms are replaced by a smooth quadratic


def safe_norm(v: Any) -> Any:
    """|v| with a finite gradient everywhere: |v|^2 / sqrt(max(|v|^2, EPS^2)).

    (The square root of the clamped square: the derivative of sqrt at 0 is infinite,
    and CasADi's fmax(sqrt(s), EPS) would multiply it by 0, giving NaN.)
    """
    s = ca.sumsqr(v)
    return s / ca.sqrt(ca.fmax(s, EPS * EPS))


def rotation_rpy(rpy: Any) -> Any:
    """The rotation matrix (3x3) of roll, pitch, yaw (rad): Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy[0], rpy[1], rpy[2]
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr))


def to_local(x: Any, position: Any, rpy: Any) -> Any:
    """World point x (3) in the frame of a pose: R^T (x - position)."""
    return rotation_rpy(rpy).T @ (x - position)


def sphere_distance(x: Any, center: Any, radius: Any) -> Any:
    return safe_norm(x - center) - radius


def plane_distance(x: Any, normal: Any, point: Any) -> Any:
    """Signed distance to the plane through ``point`` with ``normal`` (any length)."""
    return ca.dot(normal, x - point) / ca.norm_2(normal)


def box_distance(x: Any, size: Any, position: Any, rpy: Any) -> Any:
    """A box of full side lengths ``size`` (3), centred at ``position``, rotated by ``rpy``."""
    p = to_local(x, position, rpy)
    q = ca.fabs(p) - 0.5 * size
    outside = safe_norm(ca.fmax(q, 0.0))
    inside = ca.fmin(ca.fmax(q[0], ca.fmax(q[1], q[2])), 0.0)
    return outside + inside


def cylinder_distance(x: Any, radius: Any, length: Any, position: Any, rpy: Any) -> Any:
    """A solid cylinder along its local z axis, ``length`` long, centred at ``position``."""
    p = to_local(x, position, rpy)
    a = safe_norm(p[:2]) - radius
    b = ca.fabs(p[2]) - 0.5 * length
    outside = safe_norm(ca.vertcat(ca.fmax(a, 0.0), ca.fmax(b, 0.0)))
    return outside + ca.fmin(ca.fmax(a, b), 0.0)


def capsule_distance(x: Any, a: Any, b: Any, radius: Any) -> Any:
    """The points within ``radius`` of the segment from ``a`` to ``b`` (3 each)."""
    ab = b - a
    t = ca.fmin(ca.fmax(ca.dot(x - a, ab) / ca.fmax(ca.sumsqr(ab), EPS), 0.0), 1.0)
    return safe_norm(x - a - t * ab) - radius


SHAPES = ("sphere", "box", "cylinder", "capsule", "plane")
