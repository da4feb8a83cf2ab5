"""``treespec sim``: a policy's rate-limited commands in a control loop on a MuJoCo model.

The model is built from what treespec itself reads, so the simulation sees the geometry
treespec's own collision check sees: Pinocchio's model of the URDF gives the body tree
(one body per joint, the joint placements, axes, limits and inertias), and the URDF's
collision geometry (meshes and primitives, as ``treespec spheres`` loads them) becomes
inline mesh geoms; every scene object is a static geom at its parameter pose. No mesh
file is handed to MuJoCo, so a format it cannot read never matters. MuJoCo collides
meshes by their convex hulls: a contact is a hull's, which can only overstate one.

The robot's joint controller is a gravity-compensated velocity servo per joint: a
MuJoCo velocity actuator, force ``kv (qd_cmd - qd)`` with ``kv = KV M_ii`` (KV = 200 1/s,
``M_ii`` the joint's diagonal of the mass matrix at the start: a 5 ms time constant),
limited to the URDF's effort, and gravity compensation routed through the actuators
(``gravcomp``, ``actuatorgravcomp``: it counts against the effort limit, as on a real
arm). The actuators are integrated implicitly (MuJoCo's implicitfast), which keeps the
loop stable however the joints couple: an explicit servo on the diagonal alone let the
Panda's joints 1 and 3, about nearly the same axis, drive each other to their torque
limits. Joints the spec locks are held at their value by position actuators (KP = 400
1/s^2, KD = 40 1/s, scaled the same way). The physics steps every millisecond; the
controller ticks at ``rate``.

Each tick the step function (the C library of the exported policy through ctypes, or
the Python :class:`~treespec.policy.limiter.PolicyStep`) gets the simulated ``q`` and
gives the command, applied ``latency`` ticks later.
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TreespecError

KV = 200.0  # 1/s, the velocity servo's gain (times the joint's mass-matrix diagonal)
KP, KD = 400.0, 40.0  # 1/s^2, 1/s: the hold of locked joints (the same way scaled)
TIMESTEP = 1e-3  # s, physics
PENETRATION = 1e-3  # m: a contact deeper than this is a collision
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 3  # robot geoms meet the robot and the scene
SCENE_CONTYPE, SCENE_CONAFFINITY = 2, 1  # scene geoms meet the robot only


def require_mujoco():
    # offscreen frames: EGL renders on a headless machine (Mesa's libEGL; Debian's
    # libegl-mesa0), where the default (GLFW) needs a display; a user's choice stands
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:
        raise TreespecError("treespec sim needs MuJoCo: pip install 'treespec[sim]' "
                            "(or pip install mujoco)") from None
    return mujoco


def _quat(R: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _obj_geom(name: str, obj, pvec: np.ndarray) -> str:
    from scipy.spatial.transform import Rotation

    position, rpy = obj.pose(pvec)
    quat = _quat(Rotation.from_euler("xyz", rpy).as_matrix())
    s = obj.spec
    size: Any
    if obj.type == "sphere":
        kind, size = "sphere", [s.radius]
    elif obj.type == "box":
        kind, size = "box", np.asarray(s.size, float) / 2
    elif obj.type == "cylinder":
        kind, size = "cylinder", [s.radius, s.length / 2]
    elif obj.type == "capsule":
        kind, size = "capsule", [s.radius, s.length / 2]
    else:
        raise TreespecError(f"scene object '{name}': type {obj.type} has no MuJoCo geom")
    return (f'<geom name="scene_{name}" type="{kind}" size="{_fmt(size)}" '
            f'pos="{_fmt(position)}" quat="{_fmt(quat)}" contype="{SCENE_CONTYPE}" '
            f'conaffinity="{SCENE_CONAFFINITY}" rgba="0.8 0.3 0.3 0.6"/>')


def build_mjcf(tree, pvec: np.ndarray) -> tuple[str, dict[str, list[str]]]:
    """The MJCF text of the robot and scene, and each link's geom names."""
    from ..tree.geometry.spheres import link_pieces

    robot = tree.robot
    if robot.model is None:
        raise TreespecError("treespec sim needs a robot from a URDF (a point system has no "
                            "bodies to simulate)")
    model = robot.model
    by_joint: dict[int, list[tuple[str, np.ndarray, np.ndarray, Any]]] = {}
    # a URDF without collision geometry gives bodies without geoms
    for link, pieces in link_pieces(robot, allow_empty=True).items():
        frame = model.frames[model.getFrameId(link)]
        for k, piece in enumerate(pieces):
            by_joint.setdefault(frame.parentJoint, []).append(
                (f"{link}_{k}", piece.V, piece.F, frame.placement))
    assets: list[str] = []
    actuators: list[str] = []
    geoms_of: dict[str, list[str]] = {}
    joints = {j.pin_id: j for j in robot.joints}

    def geoms(jid: int) -> list[str]:
        out = []
        for gname, V, F, X in by_joint.get(jid, []):
            assets.append(f'<mesh name="{gname}" vertex="{_fmt(V)}" '
                          f'face="{" ".join(str(int(i)) for i in F.ravel())}"/>')
            out.append(f'<geom name="{gname}" type="mesh" mesh="{gname}" '
                       f'pos="{_fmt(X.translation)}" quat="{_fmt(_quat(X.rotation))}" '
                       f'contype="{ROBOT_CONTYPE}" conaffinity="{ROBOT_CONAFFINITY}" '
                       'rgba="0.7 0.7 0.75 1"/>')
            geoms_of.setdefault(gname.rsplit("_", 1)[0], []).append(gname)
        return out

    def body(jid: int) -> str:
        j = joints[jid]
        X = model.jointPlacements[jid]
        inertia = model.inertias[jid]
        mass = float(inertia.mass)
        rot = np.asarray(inertia.inertia, float)
        if mass <= 0:
            mass, rot = 1e-3, np.eye(3) * 1e-6
        full = [rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2]]
        kind = "slide" if j.kind == "prismatic" else "hinge"
        lo, hi = (float(model.lowerPositionLimit[model.joints[jid].idx_q]),
                  float(model.upperPositionLimit[model.joints[jid].idx_q]))
        limited = j.kind != "continuous" and np.isfinite(lo) and np.isfinite(hi)
        rng = f' range="{lo!r} {hi!r}"' if limited else ""
        effort = float(model.effortLimit[model.joints[jid].idx_v])
        force = f' forcelimited="true" forcerange="{-effort!r} {effort!r}"' if effort > 0 else ""
        total = (f' actuatorfrclimited="true" actuatorfrcrange="{-effort!r} {effort!r}"'
                 if effort > 0 else "")  # the servo and the gravity compensation together
        inner = [f'<inertial pos="{_fmt(inertia.lever)}" mass="{mass!r}" '
                 f'fullinertia="{_fmt(full)}"/>',
                 f'<joint name="{j.name}" type="{kind}" axis="{_fmt(j.axis)}" '
                 f'limited="{str(limited).lower()}"{rng} actuatorgravcomp="true"{total}/>',
                 *geoms(jid)]
        inner += [body(k) for k in range(1, model.njoints) if model.parents[k] == jid]
        # gains are set per start (_one); a held joint's servo is on position
        servo = "velocity" if j.index is not None else 'position kp="1"'
        actuators.append(f'<{servo} name="servo_{j.name}" joint="{j.name}" kv="1"{force}/>')
        return (f'<body name="body_{j.name}" pos="{_fmt(X.translation)}" '
                f'quat="{_fmt(_quat(X.rotation))}" gravcomp="1">' + "".join(inner) + "</body>")

    world = ['<light pos="0 0 3" dir="0 0 -1" directional="true"/>',
             '<geom name="floor" type="plane" size="2 2 0.01" contype="0" conaffinity="0" '
             'rgba="0.9 0.9 0.9 1"/>']  # seen in the frames, touched by nothing
    world += geoms(0) + [body(k) for k in range(1, model.njoints) if model.parents[k] == 0]
    world += [_obj_geom(n, o, pvec) for n, o in tree.scene.items()]
    xml = (f'<mujoco model="{tree.name}"><compiler angle="radian"/>'
           f'<option timestep="{TIMESTEP!r}" integrator="implicitfast"/>'
           f'<asset>{"".join(assets)}</asset><worldbody>{"".join(world)}</worldbody>'
           f'<actuator>{"".join(actuators)}</actuator></mujoco>')
    return xml, geoms_of


class CStep:
    """The exported C's ``<name>_step`` through ctypes: the policy exported into a
    temporary folder, built as a shared library (the same flags as the export's test
    build, plus -fPIC -shared)."""

    def __init__(self, policy, rate: float, folder: Path):
        from ..backend.codegen import STRICT_FLAGS
        from ..backend.native import compiler_command

        cmd = compiler_command()
        if cmd is None:
            raise TreespecError("--backend c needs a C compiler (gcc or clang, or CC); "
                                "--backend python runs without one")
        policy.export_c(folder / "c")
        name = policy.name
        lib = folder / f"lib{name}.so"
        proc = subprocess.run([*cmd, *STRICT_FLAGS, "-O2", "-fPIC", "-shared", "-o", str(lib),
                               str(folder / "c" / f"{name}.c"), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode:
            raise TreespecError(f"building the exported C failed: {proc.stderr[-2000:]}")
        self.lib = ctypes.CDLL(str(lib))
        for f in ("step_state_size", "workspace_size"):
            getattr(self.lib, f"{name}_{f}").restype = ctypes.c_ulong
        self._init = getattr(self.lib, f"{name}_step_init")
        self._init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
        self._step = getattr(self.lib, f"{name}_step")
        self._step.argtypes = [ctypes.c_void_p] * 5
        self.state = ctypes.create_string_buffer(
            getattr(self.lib, f"{name}_step_state_size")())
        self.ws = ctypes.create_string_buffer(getattr(self.lib, f"{name}_workspace_size")())
        self.rate, self.dof = rate, policy.dof
        # buffers and their addresses made once: a tick then costs one foreign call
        self.q, self.p = np.zeros(policy.dof), np.zeros(max(policy.params.size, 1))
        self.out = np.zeros(policy.dof)
        self._args = [ctypes.c_void_p(a) for a in (
            self.q.ctypes.data, self.p.ctypes.data, ctypes.addressof(self.state),
            self.out.ctypes.data, ctypes.addressof(self.ws))]
        self.status = 0

    def reset(self, qd=None) -> None:
        v = np.zeros(self.dof) if qd is None else np.ascontiguousarray(qd, float)
        if self._init(ctypes.addressof(self.state), v.ctypes.data, self.rate):
            raise TreespecError("the C step refused the rate or the measured velocity")

    def __call__(self, q: np.ndarray, pvec: np.ndarray) -> np.ndarray:
        """The command for ``q`` (a view of a buffer the next call overwrites)."""
        self.q[:] = q
        self.p[:len(pvec)] = pvec
        self.status = self._step(*self._args)
        return self.out


class _Joints:
    """Where treespec's joints sit in the sim's MuJoCo model: ``qadr``/``vadr`` of the
    active ones in q's order, and of each joint the spec does not move (locked, or a
    mimic following another) with its Joint; :meth:`set_q` poses them all for a q."""

    def __init__(self, model, robot):
        def adr(j):
            jid = model.joint(j.name).id
            return int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])

        active = sorted((j for j in robot.joints if j.index is not None), key=lambda j: j.index)
        self.active = active
        self.qadr = np.array([adr(j)[0] for j in active], int)
        self.vadr = np.array([adr(j)[1] for j in active], int)
        self.held = [(*adr(j), j) for j in robot.joints if j.index is None]

    def set_q(self, qpos: np.ndarray, q: np.ndarray) -> None:
        qpos[self.qadr] = q
        for a, _, j in self.held:
            qpos[a] = j.locked_value if j.follows is None else \
                j.multiplier * q[j.follows] + j.offset


def effort_limits(robot) -> np.ndarray:
    """The URDF's effort limit of each active joint in q's order (inf where it gives 0)."""
    active = sorted((j for j in robot.joints if j.index is not None), key=lambda j: j.index)
    e = np.array([robot.model.effortLimit[robot.model.joints[j.pin_id].idx_v] for j in active])
    return np.where(e > 0, e, np.inf)


@dataclass
class SimRun:
    """One start's log: a row per control tick."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qd_cmd: np.ndarray
    tau: np.ndarray
    contacts: list[dict] = field(default_factory=list)  # deepest per (robot geom, other)
    unstable_at: int | None = None  # the tick where MuJoCo's state stopped being finite
    warnings: list[str] = field(default_factory=list)  # MuJoCo's, at that tick
    messages: list[str] = field(default_factory=list)  # the text of MuJoCo's warnings
    seconds: dict = field(default_factory=dict)  # wall time: physics, policy, loop


def simulate(tree, policy, starts: np.ndarray, duration: float, rate: float = 1000.0,
             latency: int = 0, backend: str = "python", limited: bool = True,
             pvec: np.ndarray | None = None, params: dict | None = None,
             servo: float = KV, mjcf: tuple | None = None) -> list[SimRun]:
    """Run each start for ``duration`` seconds; one :class:`SimRun` per start. ``servo``
    is the velocity loop's gain (1/s); ``mjcf`` the model's :func:`build_mjcf`, where
    the caller has it."""
    mujoco = require_mujoco()
    if not (np.isfinite(rate) and rate > 0):
        raise TreespecError(f"--rate must be a positive number of ticks per second, not {rate}")
    if latency < 0:
        raise TreespecError(f"--latency must be 0 or more ticks, not {latency}")
    if backend == "c" and not limited:
        raise TreespecError("--no-rate-limit runs the Python backend (the exported C "
                            "always limits)")
    per_tick = 1.0 / rate / TIMESTEP
    substeps = int(round(per_tick))
    if substeps < 1 or abs(per_tick - substeps) > 1e-9:
        raise TreespecError(f"--rate {rate}: the control period must be a whole number of "
                            f"physics steps of {TIMESTEP * 1e3:g} ms (rates 1000, 500, 250, ...)")
    pvec = tree.params.defaults if pvec is None else pvec
    starts = np.atleast_2d(np.asarray(starts, float))
    lo, hi = tree.robot.lower, tree.robot.upper
    outside = (starts < lo) | (starts > hi)
    if outside.any():
        i, j = map(int, np.argwhere(outside)[0])
        raise TreespecError(f"start {i}: {tree.robot.joint_names[j]} = {starts[i, j]} is "
                            f"outside its limits [{lo[j]}, {hi[j]}] (degrees typed as "
                            "radians?)")
    xml, geoms_of = mjcf or build_mjcf(tree, pvec)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except Exception as exc:  # MuJoCo's own message says what it could not load
        raise TreespecError(f"MuJoCo could not load the robot's model: {exc}") from None
    runs: list[SimRun] = []
    messages: list[str] = []
    # MuJoCo's own warning handler prints and writes MUJOCO_LOG.TXT into the working
    # folder; its messages are kept with the run instead
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            step = CStep(policy, rate, Path(tmp)) if backend == "c" else \
                policy.step(rate, limited)
            for start in starts:
                messages.clear()
                runs.append(_one(mujoco, model, tree, step, backend == "c", start, duration,
                                 rate, latency, substeps, geoms_of, pvec, params or {}, servo))
                runs[-1].messages = list(messages)
    finally:
        mujoco.set_mju_user_warning(previous)
    return runs


def _one(mujoco, model, tree, step, c_backend, start, duration, rate, latency, substeps,
         geoms_of, pvec, params, servo):
    data = mujoco.MjData(model)
    joints = _Joints(model, tree.robot)
    qadr, vadr = joints.qadr, joints.vadr
    act = np.array([model.actuator(f"servo_{j.name}").id for j in joints.active])
    joints.set_q(data.qpos, start)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    for i, v in zip(act, vadr, strict=True):  # gains scaled by the inertia at the start
        model.actuator_gainprm[i, 0] = servo * M[v, v]
        model.actuator_biasprm[i, 2] = -servo * M[v, v]
    for a, v, j in joints.held:
        i = model.actuator(f"servo_{j.name}").id
        model.actuator_gainprm[i, 0] = KP * M[v, v]
        model.actuator_biasprm[i, 1:3] = (-KP * M[v, v], -KD * M[v, v])
        data.ctrl[i] = data.qpos[a]
    step.reset(np.zeros(len(qadr)))
    n = int(round(duration * rate))
    dof = len(qadr)
    log = {k: np.zeros((n, dof)) for k in ("q", "qd", "qd_cmd", "tau")}
    pending = [np.zeros(dof) for _ in range(latency)]
    deepest: dict[tuple[str, str], float] = {}
    robot_geoms = {model.geom(g).id: link for link, gs in geoms_of.items() for g in gs}
    run = SimRun(np.arange(n) / rate, **log)
    t_policy = t_physics = 0.0
    # MuJoCo's arrays as numpy views, taken once (each attribute access builds a new one)
    qpos, qvel, ctrl, force = data.qpos, data.qvel, data.ctrl, data.qfrc_actuator
    mj_step, perf = mujoco.mj_step, time.perf_counter
    log_q, log_qd, log_cmd, log_tau = log["q"], log["qd"], log["qd_cmd"], log["tau"]
    unstable = np.array([int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                          mujoco.mjtWarning.mjWARN_BADQVEL,
                                          mujoco.mjtWarning.mjWARN_BADQACC,
                                          mujoco.mjtWarning.mjWARN_BADCTRL)])
    wall0 = perf()
    for k in range(n):
        q, qd = qpos[qadr], qvel[vadr]
        t0 = perf()
        cmd = step(q, pvec) if c_backend else step(q, **params)
        t1 = perf()
        if latency:
            pending.append(cmd.copy())
            applied = pending.pop(0)
        else:
            applied = cmd
        ctrl[act] = applied
        mj_step(model, data, substeps)
        t2 = perf()
        t_policy += t1 - t0
        t_physics += t2 - t1
        log_q[k], log_qd[k], log_cmd[k], log_tau[k] = q, qd, applied, force[vadr]
        ncon = data.ncon
        if ncon:
            contact = data.contact
            for g1, g2, dist in zip(contact.geom[:ncon, 0], contact.geom[:ncon, 1],
                                    contact.dist[:ncon], strict=True):
                g1, g2 = int(g1), int(g2)
                if dist < 0 and (g1 in robot_geoms or g2 in robot_geoms):
                    a = robot_geoms.get(g1, model.geom(g1).name)
                    b = robot_geoms.get(g2, model.geom(g2).name)
                    key = (a, b) if a <= b else (b, a)
                    deepest[key] = max(deepest.get(key, 0.0), -float(dist))
        # MuJoCo resets a state that turns NaN, infinite or huge and counts a warning:
        # either ends the run here
        bad = data.warning.number[unstable].any()
        if bad or not math.isfinite(qpos.sum() + qvel.sum()):
            run.unstable_at = k
            run.warnings = [str(mujoco.mjtWarning(int(i)).name) for i in unstable
                            if data.warning.number[i]]
            for v in log.values():
                v[k + 1:] = np.nan
            break
    run.seconds = {"physics": t_physics, "policy": t_policy,
                   "loop": perf() - wall0 - t_physics - t_policy}
    scene_names = {f"scene_{n}" for n in tree.scene}
    run.contacts = [{"bodies": list(key), "depth": d,
                     "with": "scene" if any(x in scene_names for x in key) else "self"}
                    for key, d in sorted(deepest.items())]
    return run


def violations(cmds: np.ndarray, limits: dict, rate: float, v0=None,
               tolerance: float = 1e-9) -> dict[str, int]:
    """Ticks whose command breaks each limit, recomputed from the commands alone (the
    first tick's change from ``v0``, at rest by default)."""
    v0 = np.zeros(cmds.shape[1]) if v0 is None else v0
    v = np.concatenate([v0[None], cmds])
    a = np.diff(v, axis=0) * rate
    j = np.diff(np.concatenate([np.zeros((1, v.shape[1])), a]), axis=0) * rate
    out = {}
    for key, x in (("velocity", cmds), ("acceleration", a), ("jerk", j)):
        lim = np.asarray(limits[key], float)
        out[key] = int((np.abs(x) > lim * (1 + tolerance)).any(1).sum())
    return out


def run_metrics(tree, policy, r: SimRun, rate: float, tolerance: float,
                params: dict | None = None) -> dict[str, Any]:
    """One run judged: success as ``evaluate`` judges it (goals within ``tolerance`` at
    the end, the joint limits kept) but with MuJoCo's contacts (robot against the scene
    deeper than PENETRATION) and a stable run; the command-limit violations recomputed
    from the logged commands; the worst velocity tracking error; the peak torque as a
    fraction of the effort limit; the time split and the real-time factor."""
    from .metrics import goal_errors, within_limits

    good = slice(0, r.unstable_at + 1 if r.unstable_at is not None else len(r.t))
    errors = goal_errors(policy, tree, r.q[good][-1], **(params or {}))
    deep = [c for c in r.contacts if c["with"] == "scene" and c["depth"] > PENETRATION]
    reached = bool(errors) and all(e <= tolerance for e in errors.values())
    kept = within_limits(tree.robot, r.q[good])
    return {
        "reached": reached, "final_errors": errors, "contact_free": not deep,
        "within_limits": kept, "stable": r.unstable_at is None,
        "unstable_at_tick": r.unstable_at, "mujoco_warnings": r.warnings,
        "mujoco_messages": r.messages,
        "success": reached and not deep and r.unstable_at is None and kept,
        "contacts": r.contacts,
        "violations": violations(r.qd_cmd[good], policy.command_limits, rate),
        "tracking_error": float(np.abs(r.qd[good] - r.qd_cmd[good]).max()),
        "peak_torque_fraction": float((np.abs(r.tau[good]) /
                                       effort_limits(tree.robot)).max()),
        "seconds": r.seconds,
        "real_time_factor": float(len(r.t) / rate / max(sum(r.seconds.values()), 1e-12)),
    }


def run_sim(tree, policy, starts: np.ndarray, duration: float, rate: float, latency: int,
            backend: str, limited: bool, params: dict, out: Path, tolerance: float,
            force: bool = False, inputs=(), frames: bool = True) -> dict:
    """Simulate each start and write ``out``: ``log.npz`` (a row per control tick; a
    leading axis per start when there are several) and ``metrics.json``: per start,
    success as ``evaluate`` judges it but with MuJoCo's contacts (robot against the scene
    deeper than PENETRATION), the command-limit violations recomputed from the logged
    commands, the worst velocity tracking error, the peak torque as a fraction of the
    effort limit, the real-time factor and where the time went."""
    import json

    from ..files import OutputFolder

    pvec = tree.params.pack(params) if params else tree.params.defaults
    mjcf = build_mjcf(tree, pvec)  # the meshes read once, for the runs and the frames
    wall = time.perf_counter()
    runs = simulate(tree, policy, starts, duration, rate, latency, backend, limited, pvec,
                    params, mjcf=mjcf)
    wall = time.perf_counter() - wall
    rows = [{"start": i, **run_metrics(tree, policy, r, rate, tolerance, params)}
            for i, r in enumerate(runs)]
    ticks = sum(len(r.t) for r in runs)
    report: dict[str, Any] = {
        "rate": rate, "latency_ticks": latency, "backend": backend, "rate_limited": limited,
        "duration": duration, "tolerance": tolerance, "servo_gain": KV,
        "physics_step": TIMESTEP, "success_rate": float(np.mean([r["success"] for r in rows])),
        "violations_per_1000_ticks": {
            k: 1000.0 * sum(r["violations"][k] for r in rows) / max(ticks, 1)
            for k in ("velocity", "acceleration", "jerk")},
        "wall_seconds": wall, "runs": rows}
    with OutputFolder(out, "treespec sim", [*tree.input_files(), *inputs], force) as staged:
        arrays: dict[str, Any] = {k: np.stack([getattr(r, k) for r in runs]) for k in
                                  ("q", "qd", "qd_cmd", "tau")}
        if len(runs) == 1:
            arrays = {k: v[0] for k, v in arrays.items()}
        arrays["t"] = runs[0].t
        arrays["joint_names"] = np.array(tree.robot.joint_names)
        np.savez(staged / "log.npz", **arrays)
        report["frames"] = report["frames_error"] = None
        if frames:  # the first start's run
            try:
                report["frames"] = [p.name for p in render(tree, runs[0].q, rate, staged,
                                                           pvec, mjcf=mjcf)]
            except TreespecError as exc:
                report["frames_error"] = str(exc)
        (staged / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


FRAMES = 12  # in the contact sheet
GIF_FPS = 10


def render(tree, q: np.ndarray, rate: float, out: Path, pvec: np.ndarray,
           size: tuple[int, int] = (320, 240), mjcf: tuple | None = None) -> list[Path]:
    """``frames.png`` (a contact sheet of FRAMES moments) and ``motion.gif`` (GIF_FPS
    frames a second of simulated time) of one run's joint path ``q`` (ticks, dof), drawn
    by MuJoCo's offscreen renderer on the model the run used. Raises TreespecError where
    rendering is not available (no EGL or OSMesa, no Pillow)."""
    mujoco = require_mujoco()
    try:
        from PIL import Image
    except ImportError:
        raise TreespecError("frames need Pillow (pip install pillow)") from None
    xml, _ = mjcf or build_mjcf(tree, pvec)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, size[1], size[0])
    except Exception as exc:  # no GL context: EGL or OSMesa missing
        raise TreespecError(f"offscreen rendering is not available here ({exc}); set "
                            "MUJOCO_GL=egl or osmesa (with its library installed) before "
                            "mujoco is first imported") from None
    camera = mujoco.MjvCamera()
    camera.lookat[:] = (0.3, 0.0, 0.35)
    camera.distance, camera.azimuth, camera.elevation = 1.9, 135.0, -25.0
    joints = _Joints(model, tree.robot)
    good = q[np.isfinite(q).all(1)]

    def frame(row: np.ndarray) -> np.ndarray:
        joints.set_q(data.qpos, row)
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera)
        return renderer.render().copy()

    try:
        sheet_rows = np.linspace(0, len(good) - 1, FRAMES).astype(int)
        tiles = [frame(good[i]) for i in sheet_rows]
        cols = 4
        h, w = tiles[0].shape[:2]
        sheet = np.full((h * -(-FRAMES // cols), w * cols, 3), 255, np.uint8)
        for n, tile in enumerate(tiles):
            sheet[(n // cols) * h:(n // cols + 1) * h, (n % cols) * w:(n % cols + 1) * w] = tile
        Image.fromarray(sheet).save(out / "frames.png")
        stride = max(1, int(round(rate / GIF_FPS)))
        images = [Image.fromarray(frame(row)) for row in good[::stride]]
        images[0].save(out / "motion.gif", save_all=True, append_images=images[1:],
                       duration=int(1000 / GIF_FPS), loop=0)
    finally:
        renderer.close()
    return [out / "frames.png", out / "motion.gif"]


def mujoco_penetrations(tree, Q: np.ndarray, pvec: np.ndarray | None = None) -> np.ndarray:
    """Per joint state of ``Q`` (N, dof), the deepest contact MuJoCo finds between the
    robot and the scene on the sim's model (m, 0 where none): collision detection at
    each state, no dynamics. For comparing MuJoCo's contacts with treespec's own check
    (apps.scene.CollisionChecker) state by state."""
    mujoco = require_mujoco()
    pvec = tree.params.defaults if pvec is None else pvec
    xml, geoms_of = build_mjcf(tree, pvec)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    robot_geoms = {model.geom(g).id for gs in geoms_of.values() for g in gs}
    scene = {model.geom(f"scene_{n}").id for n in tree.scene}
    joints = _Joints(model, tree.robot)
    out = np.zeros(len(Q))
    for k, q in enumerate(np.atleast_2d(Q)):
        joints.set_q(data.qpos, q)
        mujoco.mj_forward(model, data)
        n = data.ncon
        if n:
            g, dist = data.contact.geom[:n], data.contact.dist[:n]
            hit = [(int(a) in robot_geoms and int(b) in scene) or
                   (int(b) in robot_geoms and int(a) in scene) for a, b in g]
            depth = -dist[np.array(hit, bool)]
            out[k] = max(0.0, float(depth.max())) if depth.size else 0.0
    return out
