"""Robot models: URDF -> Pinocchio model -> CasADi forward kinematics.

treespec's configuration ``q`` has one coordinate per *active* joint (one
angle for revolute and continuous joints, one length for prismatic ones).
Pinocchio parses the URDF and is the reference the tests compare against; the
kinematics used by compiled policies are written here in CasADi from
Pinocchio's joint placements, joint axes and frame placements, with analytic
(geometric) Jacobians.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import os
import sys
import tempfile
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import RobotError, SpecError, did_you_mean
from ..spec.models import MAX_DOF, PointRobotSpec, UrdfRobotSpec
from ..spec.source import SourceMap
from .urdf import UrdfProblem, joint_axis, read_urdf

# example-robot-data names -> URDF paths below its robots/ folder
ROBOTS: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "panda_collision": "panda_description/urdf/panda_collision.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",  # ur3.urdf itself does not parse
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur3_gripper": "ur_description/urdf/ur3_gripper.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous":
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "talos_left_arm": "talos_data/robots/talos_left_arm.urdf",
}

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
               "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
_FLOATING = {"JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical",
             "JointModelSphericalZYX", "JointModelTranslation"}


@cache
def robots_dir() -> Path:
    """The ``robots/`` folder of the installed example-robot-data package: where its
    wheels put it, else found in the package's file list (reading that list is most of
    the time ``treespec validate`` spends on a robot by name)."""
    dist = importlib.metadata.distribution("example-robot-data")
    usual = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if (usual / "panda_description" / "urdf" / "panda.urdf").is_file():
        return usual
    for f in dist.files or []:
        if str(f).endswith("panda_description/urdf/panda.urdf"):
            return Path(str(f.locate())).parents[2]
    raise RobotError("example-robot-data is installed without its URDF files")


@dataclass(frozen=True)
class Joint:
    """One Pinocchio joint as treespec sees it."""

    pin_id: int
    name: str
    kind: str  # 'revolute', 'continuous' or 'prismatic'
    axis: np.ndarray  # unit axis in the joint frame
    placement: np.ndarray  # 4x4 transform parent joint -> this joint at q = 0
    parent: int  # Pinocchio id of the parent joint (0 = universe)
    index: int | None  # index in treespec's q, or None when locked or mimicking
    locked_value: float = 0.0
    # a <mimic> joint: value = multiplier * q[follows] + offset (``follows`` None: the joint
    # it mimics is locked, and ``locked_value`` already holds the result)
    follows: int | None = None
    multiplier: float = 1.0
    offset: float = 0.0

    def value(self, q):
        """This joint's coordinate for treespec's ``q`` (numpy or CasADi)."""
        if self.index is not None:
            return q[self.index]
        if self.follows is not None:
            return self.multiplier * q[self.follows] + self.offset
        return self.locked_value


@dataclass
class Robot:
    """A fixed-base kinematic tree with active and locked joints.

    ``q`` (shape (dof,)) lists the active joints in ``joint_names`` order;
    ``lower``/``upper`` are their limits (inf where unbounded); ``velocity``,
    ``acceleration`` and ``jerk`` the command limits (inf where unbounded).
    """

    name: str
    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    model: Any = None  # pinocchio.Model (no type stubs), None for point systems
    joints: list[Joint] = field(default_factory=list)
    urdf_path: Path | None = None
    velocity: np.ndarray | None = None  # set by build_robot: (dof,), inf where unbounded
    acceleration: np.ndarray | None = None
    jerk: np.ndarray | None = None

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def frame_names(self) -> list[str]:
        if self.model is None:
            return []
        return list(dict.fromkeys(f.name for f in self.model.frames))

    def frame_id(self, name: str) -> int:
        """Pinocchio's id of a frame; where a joint and a body share a name, the body."""
        import pinocchio as pin

        ids = [i for i, f in enumerate(self.model.frames) if f.name == name]
        bodies = [i for i in ids if self.model.frames[i].type == pin.FrameType.BODY]
        return (bodies or ids)[0]

    def summary(self) -> str:
        if self.urdf_path is None:
            src = "point system"
        elif self.urdf_path.is_relative_to(robots_dir()):
            src = f"example-robot-data {self.urdf_path.relative_to(robots_dir())}"
        else:
            src = f"URDF {self.urdf_path}"
        return f"{self.name}: {self.dof} dof ({src})"

    def pinocchio_q(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration for treespec's ``q`` (cos/sin for continuous joints)."""
        import pinocchio as pin

        qp = pin.neutral(self.model)
        for j in self.joints:
            jm = self.model.joints[j.pin_id]
            value = j.value(q)
            if j.kind == "continuous":
                qp[jm.idx_q:jm.idx_q + 2] = [np.cos(value), np.sin(value)]
            else:
                qp[jm.idx_q] = value
        return qp

    def kinematics(self, q: ca.SX) -> Kinematics:
        return Kinematics(self, q)

    def collision_model(self, what: str):
        """Pinocchio's geometry model of the URDF's <collision> elements (meshes found
        through example-robot-data's share folder or the URDF's own folder)."""
        import pinocchio as pin

        if self.model is None or self.urdf_path is None:
            raise RobotError(f"{what} needs a URDF robot")
        dirs = [str(robots_dir().parents[1]), str(self.urdf_path.parent)]
        try:
            return pin.buildGeomFromUrdf(self.model, str(self.urdf_path), pin.COLLISION,
                                         package_dirs=dirs)
        except ValueError as exc:
            raise RobotError(f"{self.urdf_path}: collision geometry: {exc}") from None


def _skew(a: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]),
                      ca.horzcat(-a[1], a[0], 0))


def _rodrigues(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    k = ca.DM(_skew_np(axis))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _skew_np(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


class Kinematics:
    """Symbolic world placements of joints and frames for one ``q`` symbol.

    Placements are built on demand and cached, so every frame shares the one
    kinematic chain (each joint's transform appears once in the graph).
    """

    def __init__(self, robot: Robot, q: ca.SX):
        self.robot, self.q = robot, q
        self._by_id = {j.pin_id: j for j in robot.joints}
        self._world: dict[int, tuple[ca.SX, ca.SX]] = {0: (ca.SX.eye(3), ca.SX.zeros(3))}

    def joint_placement(self, jid: int) -> tuple[ca.SX, ca.SX]:
        """World rotation (3x3) and position (3) of joint ``jid``."""
        if jid not in self._world:
            j = self._by_id[jid]
            R0, p0 = self.joint_placement(j.parent)
            value = j.value(self.q)
            Rp, pp = ca.DM(j.placement[:3, :3]), ca.DM(j.placement[:3, 3])
            R = R0 @ Rp
            p = p0 + R0 @ pp
            if j.kind == "prismatic":
                p = p + R @ ca.DM(j.axis) * value
            else:
                R = R @ _rodrigues(j.axis, value)
            self._world[jid] = (R, p)
        return self._world[jid]

    def frame(self, name: str) -> tuple[ca.SX, ca.SX, int]:
        """World rotation, position and parent joint id of a named frame."""
        model = self.robot.model
        f = model.frames[self.robot.frame_id(name)]
        R0, p0 = self.joint_placement(f.parentJoint)
        Rf, pf = ca.DM(f.placement.rotation), ca.DM(f.placement.translation)
        return R0 @ Rf, p0 + R0 @ pf, f.parentJoint

    def point(self, frame: str, offset) -> tuple[ca.SX, ca.SX]:
        """World position (3) of a point fixed in a named frame, and its Jacobian (3 x dof)."""
        R, p, jid = self.frame(frame)
        z = p + R @ ca.DM(offset)
        return z, self.point_jacobian(jid, z)

    def _active_chain(self, jid: int) -> list[tuple[Joint, int, float]]:
        """The joints that move joint ``jid`` with q: (joint, column in q, d value / d q)."""
        chain = [self._by_id[i] for i in self.robot.model.supports[jid] if i in self._by_id]
        out = [(j, j.index, 1.0) for j in chain if j.index is not None]
        return out + [(j, j.follows, j.multiplier) for j in chain
                      if j.index is None and j.follows is not None]

    def point_jacobian(self, jid: int, point: ca.SX) -> ca.SX:
        """d(point)/dq for a point rigidly attached to joint ``jid`` (3 x dof)."""
        J = ca.SX.zeros(3, self.robot.dof)
        for j, col, k in self._active_chain(jid):
            R, o = self.joint_placement(j.pin_id)
            a = R @ ca.DM(j.axis)
            J[:, col] += k * (a if j.kind == "prismatic" else ca.cross(a, point - o))
        return J

    def angular_jacobian(self, jid: int) -> ca.SX:
        """World angular velocity Jacobian of joint ``jid``'s body (3 x dof)."""
        J = ca.SX.zeros(3, self.robot.dof)
        for j, col, k in self._active_chain(jid):
            if j.kind != "prismatic":
                R, _ = self.joint_placement(j.pin_id)
                J[:, col] += k * (R @ ca.DM(j.axis))
        return J


# ------------------------------------------------------------------ loading
def _joint_kind(shortname: str) -> str | None:
    if shortname in _REVOLUTE:
        return "revolute"
    if shortname in _CONTINUOUS:
        return "continuous"
    if shortname in _PRISMATIC:
        return "prismatic"
    return None


def _joint_axis(jm) -> np.ndarray | None:
    """The joint's unit axis; None when the URDF gives a zero (or non-finite) axis."""
    inner = jm.extract()
    axis = getattr(inner, "axis", None)
    if axis is None:
        axis = inner.getMotionAxis()
    axis = np.asarray(axis, dtype=float).reshape(3)
    norm = float(np.linalg.norm(axis))
    if not np.isfinite(norm) or norm < 1e-9:
        return None
    return axis / norm


def _mimics(xml) -> dict[str, tuple[str, float, float]]:
    """``<mimic>`` elements of the URDF (its parsed XML root): joint -> (joint it follows,
    multiplier, offset)."""
    out = {}
    for joint in xml.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            try:
                mult = float(mimic.get("multiplier", "1"))
                off = float(mimic.get("offset", "0"))
            except ValueError:
                mult = off = float("nan")
            out[str(joint.get("name"))] = (str(mimic.get("joint")), mult, off)
    return out


def _resolve_urdf(spec: UrdfRobotSpec, base_dir: Path, smap: SourceMap) -> tuple[str, Path]:
    value = spec.urdf
    if value in ROBOTS:
        return value, robots_dir() / ROBOTS[value]
    path = (base_dir / value).resolve()
    if not (value.endswith(".urdf") or "/" in value):
        raise RobotError(smap.issue(("robot", "urdf"), f"unknown robot '{value}'; give a path to "
                                    "a .urdf file or an example-robot-data name"
                                    + did_you_mean(value, ROBOTS)))
    if not path.exists():
        raise RobotError(smap.issue(("robot", "urdf"), f"URDF file not found: {path}"))
    return path.stem, path


def _parse_urdf(path: Path, smap: SourceMap):
    """(Pinocchio's model, the XML root): the file read once and checked
    (:mod:`treespec.tree.urdf`), then Pinocchio's parse of the same text."""
    import pinocchio as pin

    def fail(why: str) -> RobotError:
        return RobotError(smap.issue(("robot", "urdf"), f"the URDF does not parse: {path}: "
                                     f"{why}"))

    try:
        text, xml = read_urdf(path, RobotError)
    except UrdfProblem as exc:
        raise fail(str(exc)) from None
    except RobotError as exc:  # not a regular file, or too large
        raise RobotError(smap.issue(("robot", "urdf"), str(exc))) from None
    with _captured_stderr() as log:
        try:
            return pin.buildModelFromXML(text), xml
        except Exception as exc:  # pinocchio raises ValueError/RuntimeError with C++ text
            text = str(exc).strip() or type(exc).__name__
            failure = text.splitlines()[0]
        sys.stderr.flush()
        log.seek(0)
        detail = " ".join(line.strip() for line in log.read().splitlines()
                          if line.strip().startswith("Error:"))
    raise fail(failure + (f" ({detail})" if detail else ""))


@contextlib.contextmanager
def _captured_stderr():
    """Capture what C++ code (urdfdom) writes to file descriptor 2."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield tmp
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def build_urdf_robot(spec: UrdfRobotSpec, base_dir: Path, smap: SourceMap,
                     urdf: Path | None = None) -> Robot:
    """Parse the URDF, check joints, and split them into active, mimicking and locked."""
    if urdf is None:
        name, path = _resolve_urdf(spec, base_dir, smap)
    else:
        name, path = spec.urdf if spec.urdf in ROBOTS else Path(spec.urdf).stem, urdf
    model, xml = _parse_urdf(path, smap)
    mimics = _mimics(xml)
    movable: dict[str, tuple[int, str]] = {}
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        kind = _joint_kind(jm.shortname())
        if kind is None:
            what = "a floating base" if jm.shortname() in _FLOATING else "an unsupported joint"
            raise RobotError(smap.issue(("robot", "urdf"), f"joint '{model.names[jid]}' "
                                        f"({jm.shortname()}) makes {what}; treespec supports "
                                        "fixed-base robots with revolute, continuous and "
                                        "prismatic joints"))
        movable[model.names[jid]] = (jid, kind)
    active = list(spec.joints) if spec.joints is not None else \
        [n for n in movable if n not in spec.locked and n not in mimics]
    _check_joint_names(active, spec.locked, movable, smap)
    limits = {n: _limits(model, jid, kind, n, path, smap) for n, (jid, kind) in movable.items()}
    _check_mimics(mimics, active, spec.locked, movable, smap)
    joints = []
    xml_axes = {str(j.get("name")): joint_axis(j) for j in xml.findall("joint")}
    for jname, (jid, kind) in movable.items():
        jm = model.joints[jid]
        axis = _joint_axis(jm)
        if axis is None:
            raise RobotError(smap.issue(("robot", "urdf"), f"{path.name}: joint '{jname}' has "
                                        "a zero axis; give <axis xyz=...> a non-zero vector"))
        want = xml_axes.get(jname)
        want = np.array([1.0, 0.0, 0.0]) if want is None else want  # the URDF's default
        if not np.allclose(axis, want, rtol=0.0, atol=1e-9):
            raise RobotError(smap.issue(("robot", "urdf"), f"{path.name}: joint '{jname}': "
                                        f"Pinocchio reads its axis as {axis.round(9).tolist()}"
                                        f", the file says {want.round(9).tolist()}; write the "
                                        "unit axis out"))
        lo, hi = limits[jname]
        locked = _locked_value(spec, jname, lo, hi, smap)
        joints.append(Joint(jid, jname, kind, axis, model.jointPlacements[jid].homogeneous,
                            model.parents[jid], active.index(jname) if jname in active else None,
                            locked))
    joints = _resolve_mimics(joints, mimics, active)
    lower = np.array([limits[j][0] for j in active])
    upper = np.array([limits[j][1] for j in active])
    return Robot(name, active, lower, upper, model, joints, path)


def _limits(model, jid: int, kind: str, name: str, path: Path, smap: SourceMap):
    """(lower, upper) of a joint: +-inf for continuous ones; ordered and not NaN."""
    if kind == "continuous":
        return -np.inf, np.inf
    idx = model.joints[jid].idx_q
    lo, hi = float(model.lowerPositionLimit[idx]), float(model.upperPositionLimit[idx])
    if np.isnan(lo) or np.isnan(hi) or lo > hi:
        raise RobotError(smap.issue(("robot", "urdf"), f"{path.name}: joint '{name}' has lower "
                                    f"limit {lo} above its upper limit {hi}; fix its <limit>"))
    return lo, hi


def _locked_value(spec: UrdfRobotSpec, name: str, lo: float, hi: float, smap: SourceMap) -> float:
    if name not in spec.locked:
        return float(np.clip(0.0, lo, hi))
    value = spec.locked[name]
    if not lo - 1e-12 <= value <= hi + 1e-12:
        raise RobotError(smap.issue(("robot", "locked", name), f"joint '{name}' is locked at "
                                    f"{value}, outside its limits [{lo}, {hi}]"))
    return value


def _check_mimics(mimics, active, locked, movable, smap: SourceMap) -> None:
    """A <mimic> joint follows another: it is never active, and locked only consistently."""
    issues = []
    for name, (master, mult, off) in mimics.items():
        if name not in movable:
            continue
        where = ("robot", "joints", active.index(name)) if name in active else ("robot", "urdf")
        why = None
        if master not in movable or master in mimics or not (np.isfinite(mult)
                                                              and np.isfinite(off)):
            why = (f"joint '{name}' mimics '{master}', which is not a movable joint of its own "
                   "or has a non-finite multiplier or offset; treespec cannot follow it")
        elif name in active:
            why = (f"joint '{name}' mimics '{master}' (value = {mult:g} x {master} + {off:g}) "
                   f"and cannot be active; list '{master}' instead")
        elif name in locked:
            want = mult * locked[master] + off if master in locked else None
            if want is None or abs(locked[name] - want) > 1e-9:
                where = ("robot", "locked", name)
                why = (f"joint '{name}' mimics '{master}' (value = {mult:g} x {master} + "
                       f"{off:g}); " + (f"locking it at {locked[name]} disagrees with "
                                        f"{want:g}" if want is not None else
                                        f"it follows '{master}', which is not locked") +
                       "; leave it out of 'locked'")
        if why:
            issues.append(smap.issue(where, why))
    if issues:
        raise SpecError(issues)


def _resolve_mimics(joints: list[Joint], mimics, active: list[str]) -> list[Joint]:
    """Mimic joints follow an active joint through q, or a locked one's value."""
    by_name = {j.name: j for j in joints}
    out = []
    for j in joints:
        if j.name in mimics and j.index is None:
            master, mult, off = mimics[j.name]
            m = by_name[master]
            if m.index is not None:
                j = replace(j, follows=m.index, multiplier=mult, offset=off)
            else:
                j = replace(j, locked_value=mult * m.locked_value + off)
        out.append(j)
    return out


def _check_joint_names(active, locked, movable, smap: SourceMap) -> None:
    issues = []
    for i, n in enumerate(active):
        if n not in movable:
            issues.append(smap.issue(("robot", "joints", i),
                                     f"unknown joint '{n}'" + did_you_mean(n, movable)))
        elif active.index(n) != i:
            issues.append(smap.issue(("robot", "joints", i), f"joint '{n}' is listed twice"))
    for n in locked:
        if n not in movable:
            issues.append(smap.issue(("robot", "locked", n),
                                     f"unknown joint '{n}'" + did_you_mean(n, movable)))
        elif n in active:
            issues.append(smap.issue(("robot", "locked", n),
                                     f"joint '{n}' is both active and locked"))
    if not active and not issues:
        issues.append(smap.issue(("robot",), "no active joints"))
    if len(active) > MAX_DOF:
        issues.append(smap.issue(("robot",), f"{len(active)} active joints; treespec compiles "
                                 f"policies of up to {MAX_DOF} (lock the others, or list "
                                 "'joints')"))
    if issues:
        raise SpecError(issues)


def build_point_robot(spec: PointRobotSpec, smap: SourceMap) -> Robot:
    n = spec.dof
    lower = np.full(n, -np.inf) if spec.lower is None else np.asarray(spec.lower, float)
    upper = np.full(n, np.inf) if spec.upper is None else np.asarray(spec.upper, float)
    for key, arr in (("lower", lower), ("upper", upper)):
        if arr.shape != (n,):
            raise SpecError(smap.issue(("robot", key), f"expected {n} values (one per dof), "
                                       f"found {arr.size}"))
    if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
        raise SpecError(smap.issue(("robot", "lower" if np.any(np.isnan(lower)) else "upper"),
                                   "limits must be numbers or +-.inf, not NaN"))
    if np.any(lower >= upper):
        raise SpecError(smap.issue(("robot", "lower"), "every lower limit must be below its upper"))
    return Robot(f"point{n}", [f"q{i}" for i in range(n)], lower, upper)


def command_limits(robot: Robot, spec: UrdfRobotSpec | PointRobotSpec,
                   smap: SourceMap) -> None:
    """The robot section's ``limits`` per active joint, checked: positive, not NaN, a
    value or one per joint; velocity defaults to the URDF's (0 there, which URDF files
    use for "not given", counts as unbounded)."""
    n = robot.dof
    urdf_velocity = np.full(n, np.inf)
    if robot.model is not None:
        for j in robot.joints:
            if j.index is not None:
                v = float(robot.model.velocityLimit[robot.model.joints[j.pin_id].idx_v])
                urdf_velocity[j.index] = v if v > 0 else np.inf
    for key in ("velocity", "acceleration", "jerk"):
        given = getattr(spec.limits, key)
        if given is None:
            value = urdf_velocity if key == "velocity" else np.full(n, np.inf)
        else:
            value = np.asarray(given, float)
            if value.ndim == 0:
                value = np.full(n, float(value))
            if value.shape != (n,):
                raise SpecError(smap.issue(("robot", "limits", key), f"expected a value or "
                                           f"{n} (one per active joint: "
                                           f"{', '.join(robot.joint_names)}), found "
                                           f"{value.size}"))
            bad = ~(value > 0)  # NaN too
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise SpecError(smap.issue(("robot", "limits", key), f"{key} limit of "
                                           f"{robot.joint_names[i]} is {value[i]}; limits "
                                           "must be positive (.inf: unbounded)"))
        setattr(robot, key, value)


def build_robot(spec: UrdfRobotSpec | PointRobotSpec, base_dir: Path, smap: SourceMap,
                urdf: Path | None = None) -> Robot:
    """The spec's robot; ``urdf`` replaces the file it names (a saved policy's copy)."""
    if isinstance(spec, PointRobotSpec):
        robot = build_point_robot(spec, smap)
    else:
        robot = build_urdf_robot(spec, base_dir, smap, urdf)
    command_limits(robot, spec, smap)
    return robot
