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
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .errors import RobotError, SpecError, did_you_mean
from .spec.models import PointRobotSpec, UrdfRobotSpec
from .spec.source import SourceMap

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
    "talos_left_arm": "talos_left_arm.urdf",
}

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
               "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
_FLOATING = {"JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical",
             "JointModelSphericalZYX", "JointModelTranslation"}


@cache
def robots_dir() -> Path:
    """The ``robots/`` folder of the installed example-robot-data package."""
    for f in importlib.metadata.files("example-robot-data") or []:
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
    index: int | None  # index in treespec's q, or None when locked
    locked_value: float = 0.0


@dataclass
class Robot:
    """A fixed-base kinematic tree with active and locked joints.

    ``q`` (shape (dof,)) lists the active joints in ``joint_names`` order;
    ``lower``/``upper`` are their limits (inf where unbounded).
    """

    name: str
    joint_names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    model: Any = None  # pinocchio.Model (no type stubs), None for point systems
    joints: list[Joint] = field(default_factory=list)
    urdf_path: Path | None = None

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
            value = q[j.index] if j.index is not None else j.locked_value
            if j.kind == "continuous":
                qp[jm.idx_q:jm.idx_q + 2] = [np.cos(value), np.sin(value)]
            else:
                qp[jm.idx_q] = value
        return qp

    def kinematics(self, q: ca.SX) -> Kinematics:
        return Kinematics(self, q)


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
            value = self.q[j.index] if j.index is not None else ca.SX(j.locked_value)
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

    def _active_chain(self, jid: int) -> list[tuple[Joint, int]]:
        """The active joints that move joint ``jid``, with their index in q."""
        chain = [self._by_id[i] for i in self.robot.model.supports[jid] if i in self._by_id]
        return [(j, j.index) for j in chain if j.index is not None]

    def point_jacobian(self, jid: int, point: ca.SX) -> ca.SX:
        """d(point)/dq for a point rigidly attached to joint ``jid`` (3 x dof)."""
        J = ca.SX.zeros(3, self.robot.dof)
        for j, col in self._active_chain(jid):
            R, o = self.joint_placement(j.pin_id)
            a = R @ ca.DM(j.axis)
            J[:, col] = a if j.kind == "prismatic" else ca.cross(a, point - o)
        return J

    def angular_jacobian(self, jid: int) -> ca.SX:
        """World angular velocity Jacobian of joint ``jid``'s body (3 x dof)."""
        J = ca.SX.zeros(3, self.robot.dof)
        for j, col in self._active_chain(jid):
            if j.kind != "prismatic":
                R, _ = self.joint_placement(j.pin_id)
                J[:, col] = R @ ca.DM(j.axis)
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


def _joint_axis(jm) -> np.ndarray:
    inner = jm.extract()
    axis = getattr(inner, "axis", None)
    if axis is None:
        axis = inner.getMotionAxis()
    axis = np.asarray(axis, dtype=float).reshape(3)
    return axis / np.linalg.norm(axis)


def _resolve_urdf(spec: UrdfRobotSpec, base_dir: Path, smap: SourceMap) -> tuple[str, Path]:
    value = spec.urdf
    if value in ROBOTS:
        return value, robots_dir() / ROBOTS[value]
    path = (base_dir / value).resolve()
    if not (value.endswith(".urdf") or "/" in value):
        raise RobotError(smap.issue(("robot", "urdf"), f"unknown robot '{value}'; give a path to "
                                    "a .urdf file or an example-robot-data name"
                                    + did_you_mean(value, ROBOTS)))
    if not path.is_file():
        raise RobotError(smap.issue(("robot", "urdf"), f"URDF file not found: {path}"))
    return path.stem, path


def _parse_urdf(path: Path, smap: SourceMap):
    """Parse with Pinocchio; XML errors first through the standard library (with a line)."""
    import xml.etree.ElementTree as ET

    import pinocchio as pin

    try:
        ET.parse(path)
    except ET.ParseError as exc:
        raise RobotError(smap.issue(("robot", "urdf"), f"the URDF does not parse: {path}: "
                                    f"{exc}")) from None
    with _captured_stderr() as log:
        try:
            return pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises ValueError/RuntimeError with C++ text
            text = str(exc).strip() or type(exc).__name__
            failure = text.splitlines()[0]
        sys.stderr.flush()
        log.seek(0)
        detail = " ".join(line.strip() for line in log.read().splitlines()
                          if line.strip().startswith("Error:"))
    raise RobotError(smap.issue(("robot", "urdf"), f"the URDF does not parse: {failure}"
                                + (f" ({detail})" if detail else "")))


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


def build_urdf_robot(spec: UrdfRobotSpec, base_dir: Path, smap: SourceMap) -> Robot:
    """Parse the URDF, check joints, and split them into active and locked."""
    name, path = _resolve_urdf(spec, base_dir, smap)
    model = _parse_urdf(path, smap)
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
        [n for n in movable if n not in spec.locked]
    _check_joint_names(active, spec.locked, movable, smap)
    joints, lower, upper = [], [], []
    for jname, (jid, kind) in movable.items():
        jm = model.joints[jid]
        index = active.index(jname) if jname in active else None
        lo, hi = (-np.inf, np.inf) if kind == "continuous" else \
            (model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q])
        locked = spec.locked.get(jname, float(np.clip(0.0, lo, hi)))
        joints.append(Joint(jid, jname, kind, _joint_axis(jm),
                            model.jointPlacements[jid].homogeneous, model.parents[jid],
                            index, locked))
    for jname in active:
        j = joints[[x.name for x in joints].index(jname)]
        jm = model.joints[j.pin_id]
        if j.kind == "continuous":
            lower.append(-np.inf)
            upper.append(np.inf)
        else:
            lower.append(model.lowerPositionLimit[jm.idx_q])
            upper.append(model.upperPositionLimit[jm.idx_q])
    return Robot(name, active, np.array(lower), np.array(upper), model, joints, path)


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
    if np.any(lower >= upper):
        raise SpecError(smap.issue(("robot", "lower"), "every lower limit must be below its upper"))
    return Robot(f"point{n}", [f"q{i}" for i in range(n)], lower, upper)


def build_robot(spec: UrdfRobotSpec | PointRobotSpec, base_dir: Path, smap: SourceMap) -> Robot:
    if isinstance(spec, PointRobotSpec):
        return build_point_robot(spec, smap)
    return build_urdf_robot(spec, base_dir, smap)
