"""Reading a URDF's XML and checking the structure the URDF format requires.

Pinocchio (through urdfdom and tinyxml2) builds the model, Python's XML parser gives
treespec its own view of the file (mimic joints, the checks below); the two must read
the same tree. So the file is read once (a regular file, bounded in size), and what the
two parsers could read differently is refused:

- a document type declaration (``<!DOCTYPE ...>``, and with it every custom entity:
  expat expands them, tinyxml2 does not);
- a URDF element in an XML namespace (``<robot xmlns="...">``: Python sees
  ``{uri}joint``, urdfdom sees ``joint``);
- names that are empty, repeated or hold control characters;
- a joint without exactly one ``<parent>`` and one ``<child>`` naming known links, a link
  with two parents, more than one root link, a loop;
- an ``<axis>`` that is not three finite numbers, or is zero. The format normalises the
  axis; so does treespec, and the unit axis is checked against Pinocchio's.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from xml.parsers import expat

import numpy as np

from ..files import MiB, read_regular

MAX_URDF_BYTES = 64 * MiB  # the largest URDF of example-robot-data is under 1 MiB
URDF_ELEMENTS = frozenset({"robot", "link", "joint", "parent", "child", "axis", "origin",
                           "limit", "mimic", "dynamics", "safety_controller", "calibration",
                           "inertial", "visual", "collision", "geometry", "material"})


MOVING = ("revolute", "continuous", "prismatic")


class UrdfProblem(ValueError):
    """A structural problem of the URDF; the message names the element."""


def read_urdf(path: Path, error: type[Exception]) -> tuple[str, ET.Element]:
    """The URDF's text and Python's parse of it; ``error`` (a TreespecError class) for a
    file that cannot be read, ``UrdfProblem`` for one that does not parse or is not a tree."""
    raw = read_regular(path, MAX_URDF_BYTES, "URDF", error)  # type: ignore[arg-type]
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UrdfProblem(f"byte {exc.start} is not UTF-8") from None
    _refuse_doctype(text)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfProblem(str(exc)) from None
    check_structure(root)
    return text, root


def _refuse_doctype(text: str) -> None:
    """A first pass of expat that stops at a document type declaration."""
    def refuse(*_):
        raise UrdfProblem("a document type declaration (<!DOCTYPE>, entities) is not allowed "
                          "in a URDF; write the values out")

    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise UrdfProblem(str(exc)) from None


def _names(root: ET.Element, tag: str) -> list[str]:
    out = []
    for el in root.findall(tag):
        name = el.get("name")
        if not name:
            raise UrdfProblem(f"a <{tag}> without a name")
        if not name.isprintable():
            raise UrdfProblem(f"{tag} {name!r}: a name holds a control character")
        if name in out:
            raise UrdfProblem(f"{tag} '{name}' is defined twice")
        out.append(name)
    return out


def check_structure(root: ET.Element) -> None:
    """Refuse what the URDF format does not allow (see the module's docstring)."""
    for el in root.iter():
        if isinstance(el.tag, str) and el.tag.startswith("{") and \
                el.tag.split("}", 1)[1] in URDF_ELEMENTS:
            raise UrdfProblem(f"<{el.tag}>: URDF elements may not be in an XML namespace")
    if root.tag != "robot":
        raise UrdfProblem(f"the root element is <{root.tag}>, not <robot>")
    links = set(_names(root, "link"))
    _names(root, "joint")
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint)
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        ends = []
        for end in ("parent", "child"):
            found = joint.findall(end)
            if len(found) != 1 or found[0].get("link") not in links:
                raise UrdfProblem(f"joint '{name}' needs one <{end} link=...> naming a link; "
                                  f"found {[e.get('link') for e in found]}")
            ends.append(str(found[0].get("link")))
        parent, child = ends
        if child in parent_of:
            raise UrdfProblem(f"link '{child}' has two parents: joints '{parent_of[child][1]}' "
                              f"and '{name}' (a URDF is a tree)")
        parent_of[child] = (parent, name)
        joint_axis(joint)
    roots = sorted(links - set(parent_of))
    if len(roots) != 1:
        raise UrdfProblem(f"{len(roots)} root links ({', '.join(roots) or 'a loop'}); a URDF "
                          "has exactly one link that is no joint's child")
    for start in parent_of:
        link, seen = start, {start}
        while link in parent_of:
            link, via = parent_of[link]
            if link in seen:
                raise UrdfProblem(f"joint '{via}' closes a loop through link '{link}'")
            seen.add(link)


def joint_axis(joint: ET.Element) -> np.ndarray | None:
    """The joint's ``<axis xyz>`` as a unit vector; None where it has no axis element or
    does not move along one (fixed, floating, planar joints ignore it)."""
    el = joint.find("axis")
    if el is None or joint.get("type") not in MOVING:
        return None
    name = joint.get("name")
    try:
        xyz = np.array([float(v) for v in el.get("xyz", "1 0 0").split()], dtype=float)
    except ValueError:
        xyz = np.zeros(0)
    if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
        raise UrdfProblem(f"joint '{name}': <axis xyz='{el.get('xyz')}'> is not three numbers")
    scale = float(np.abs(xyz).max())
    if scale == 0.0:
        raise UrdfProblem(f"joint '{name}' has a zero axis; give <axis xyz=...> a non-zero "
                          "vector")
    xyz = xyz / scale
    return xyz / float(np.linalg.norm(xyz))
