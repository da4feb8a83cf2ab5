"""``treespec robot``: what a robot offers a spec, read from its URDF.

Its joints in treespec's q order with their kind and limits (locked and mimic joints
named as such), its links with their collision geometry (what ``treespec spheres``
fits and the mesh checks use), and the frames a ``frame_point`` or ``frame_axis`` map
may name, links and joints listed apart.
"""

from __future__ import annotations

import numpy as np


def _limits(lo: float, hi: float) -> str:
    if not (np.isfinite(lo) or np.isfinite(hi)):
        return "unbounded"
    return f"[{lo:g}, {hi:g}]"


def _geometry(g) -> str:
    """One collision geometry: its shape, and for a mesh its file and triangle count."""
    shape = g.geometry
    kind = type(shape).__name__
    if hasattr(shape, "num_tris"):
        name = g.meshPath.rsplit("/", 1)[-1] if g.meshPath else "mesh"
        return f"mesh {name} ({shape.num_tris} triangles)"
    for attr in ("radius", "halfSide", "halfLength"):
        if hasattr(shape, attr):
            value = getattr(shape, attr)
            value = np.round(np.asarray(value, dtype=float), 4).tolist()
            return f"{kind.lower()} {attr} {value}"
    return kind.lower()


def describe_robot(robot) -> list[str]:
    """The lines ``treespec robot`` prints."""
    lines = [f"robot {robot.summary()}"]
    if robot.model is None:
        lines.append(f"  q: {', '.join(robot.joint_names)} (a point system: no links or "
                     "frames)")
        return lines
    model = robot.model
    lines.append(f"joints in q order ({robot.dof}), rad or m:")
    for i, name in enumerate(robot.joint_names):
        joint = next(j for j in robot.joints if j.name == name)
        lines.append(f"  q[{i}] {name}: {joint.kind}, limits "
                     f"{_limits(robot.lower[i], robot.upper[i])}")
    others = [j for j in robot.joints if j.index is None]
    if others:
        lines.append("joints not in q:")
        for j in others:
            if j.follows is not None:
                how = (f"mimics {robot.joint_names[j.follows]} (x {j.multiplier:g} + "
                       f"{j.offset:g})")
            else:
                how = f"locked at {j.locked_value:g}"
            lines.append(f"  {j.name}: {j.kind}, {how}")
    try:
        geom = robot.collision_model("treespec robot")
    except Exception as exc:  # a mesh that does not load: say so, list the rest
        geom, problem = None, str(exc)
    import pinocchio as pin

    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    joint_frames = [f.name for f in model.frames if f.type == pin.FrameType.JOINT]
    other_frames = [f.name for f in model.frames
                    if f.type not in (pin.FrameType.BODY, pin.FrameType.JOINT)]
    lines.append(f"links ({len(bodies)}) and their collision geometry:")
    per_link: dict[str, list[str]] = {}
    if geom is not None:
        for g in geom.geometryObjects:
            link = model.frames[g.parentFrame].name if g.parentFrame < len(model.frames) \
                else g.name
            per_link.setdefault(link, []).append(_geometry(g))
    for link in bodies:
        shapes = per_link.get(link)
        lines.append(f"  {link}: " + ("; ".join(shapes) if shapes else "no collision geometry"))
    if geom is None:
        lines.append(f"  (the collision geometry did not load: {problem})")
    lines.append("frames a map may name: the links above, and the joints: "
                 + (", ".join(joint_frames) or "none"))
    if other_frames:
        lines.append("  and fixed or operational frames: " + ", ".join(other_frames))
    return lines
