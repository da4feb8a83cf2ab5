"""A synthetic demonstrator: task-space intent tracked by differential IK.

It is deliberately *not* a treespec policy. A demonstration is

1. an intent in task space: a start pose, via-points through the task's
   constraint, a goal pose; a smooth path through the points (a cubic spline
   over the chord length, scipy) with a human-like minimum-jerk speed profile
   s(t) = 10 u^3 - 15 u^4 + 6 u^5, u = t / T, and the hand's orientation
   interpolated by slerp (scipy) along the same s(t);
2. tracked by damped least-squares differential IK on the 6-D hand pose,

       qd = J^+ (xd_des + K e) + (I - J^+ J) k_n (q_pref - q),

   with a null-space preference q_pref of its own per demonstration, so that
   demonstrations agree in task space and disagree in joint space (the
   situation the paper describes).

Kinematics are Pinocchio's; a demonstration that collides with the scene or
leaves the joint limits (with a margin) is rejected and redrawn.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Intent:
    """What one demonstration should do, in the world frame."""

    start: np.ndarray  # (3,) hand position
    via: list[np.ndarray]  # via-points (3,) each
    goal: np.ndarray  # (3,)
    start_rpy: np.ndarray  # hand orientation at the start (roll, pitch, yaw)
    goal_rpy: np.ndarray
    duration: float  # s
    q_pref: np.ndarray  # null-space preference (dof,)


@dataclass
class DemonstratorConfig:
    frame: str = "panda_hand"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.1)  # tracked point in the frame
    dt: float = 0.005  # integration step (s)
    record_every: int = 6  # record at dt * record_every (30 ms)
    gain: float = 10.0  # K, 1/s
    null_gain: float = 2.0  # k_n, 1/s
    damping: float = 1e-3
    settle: float = 2.0  # s of IK to reach the start pose before recording
    limit_margin: float = 0.05  # rad: the joint_limits leaf's margin
    limit_clearance: float = 0.05  # rad: states keep this much beyond the margin
    limit_band: float = 0.15  # rad: within it of the margin, the null space pushes away
    limit_gain: float = 2.0  # 1/s, that push at the margin
    end_tolerance: float = 0.01  # m: the tracked point ends this close to the goal


@dataclass
class Demonstration:
    t: np.ndarray
    q: np.ndarray  # (T, dof)
    pose: np.ndarray  # (T, 7): tracked point position and quaternion (x, y, z, w)
    intent: Intent
    tracking_error: float  # largest position error against the intent (m)
    notes: list[str] = field(default_factory=list)


def min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def intent_path(intent: Intent):
    """Functions s -> position (3,) and s -> rotation matrix, for s in [0, 1]."""
    from scipy.interpolate import CubicSpline
    from scipy.spatial.transform import Rotation, Slerp

    pts = np.array([intent.start, *intent.via, intent.goal])
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    spline = CubicSpline(chord / chord[-1], pts, bc_type="clamped")
    slerp = Slerp([0.0, 1.0], Rotation.from_euler("xyz", [intent.start_rpy, intent.goal_rpy]))
    return spline, (lambda s: slerp(np.clip(s, 0.0, 1.0)).as_matrix())


class Demonstrator:
    def __init__(self, tree, config: DemonstratorConfig | None = None, checker=None):
        self.tree, self.robot = tree, tree.robot
        self.config = config or DemonstratorConfig()
        self.checker = checker
        self.model = self.robot.model
        self.data = self.model.createData()
        self.fid = self.robot.frame_id(self.config.frame)
        self.cols = [self.model.joints[j.pin_id].idx_v for j in sorted(
            (j for j in self.robot.joints if j.index is not None), key=lambda j: j.index)]

    def pose(self, q):
        """Tracked point position (3,), frame rotation (3, 3), 6 x dof Jacobian (world)."""
        import pinocchio as pin

        qp = self.robot.pinocchio_q(q)
        pin.computeJointJacobians(self.model, self.data, qp)
        M = pin.updateFramePlacement(self.model, self.data, self.fid)
        J = pin.getFrameJacobian(self.model, self.data, self.fid, pin.LOCAL_WORLD_ALIGNED)
        J = J[:, self.cols]
        off = M.rotation @ np.asarray(self.config.offset)
        Jp = J[:3] - pin.skew(off) @ J[3:]
        return M.translation + off, M.rotation, np.vstack([Jp, J[3:]])

    def _step(self, q, x_des, xd_des, R_des, w_des, q_pref):
        import pinocchio as pin

        c = self.config
        x, R, J = self.pose(q)
        err = np.concatenate([x_des - x, pin.log3(R_des @ R.T)])
        v = np.concatenate([xd_des, w_des]) + c.gain * err
        JJt = J @ J.T + c.damping * np.eye(6)
        Jpinv = J.T @ np.linalg.inv(JJt)
        null = c.null_gain * (q_pref - q) + self._limit_push(q)
        qd = Jpinv @ v + (np.eye(len(q)) - Jpinv @ J) @ null
        return qd, np.linalg.norm(x_des - x)

    def _limit_push(self, q):
        """A null-space velocity away from the joint limits: zero farther than the band
        from the margin, rising linearly to ``limit_gain`` rad/s at the margin."""
        c = self.config
        lo, hi = self.robot.lower + c.limit_margin, self.robot.upper - c.limit_margin
        with np.errstate(invalid="ignore"):  # unbounded joints: inf - inf
            up = np.clip((c.limit_band - (q - lo)) / c.limit_band, 0.0, None)
            down = np.clip((c.limit_band - (hi - q)) / c.limit_band, 0.0, None)
        return c.limit_gain * np.nan_to_num(up - down)

    def settle(self, position, rpy, q_pref, q_seed, seconds: float | None = None) -> np.ndarray:
        """A configuration with the tracked point at ``position`` and the frame at ``rpy``,
        reached by the IK from ``q_seed`` under the null-space preference ``q_pref``."""
        from scipy.spatial.transform import Rotation

        c = self.config
        R = Rotation.from_euler("xyz", rpy).as_matrix()
        q = np.array(q_seed, dtype=float)
        for _ in range(int((seconds or c.settle) / c.dt)):
            qd, _ = self._step(q, np.asarray(position), np.zeros(3), R, np.zeros(3), q_pref)
            q = q + c.dt * qd
        return q

    def run(self, intent: Intent, q_seed: np.ndarray) -> Demonstration:
        """Settle at the start pose from ``q_seed``, then track the intent."""
        from scipy.spatial.transform import Rotation

        c = self.config
        spline, rot = intent_path(intent)
        q = self.settle(spline(0.0), intent.start_rpy, intent.q_pref, q_seed)
        steps = int(round(intent.duration / c.dt))
        T = intent.duration
        ts, qs, poses, worst = [], [], [], 0.0
        for k in range(steps + 1):
            t = k * c.dt
            s, u = min_jerk(np.array(t / T)), t / T
            sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / T if u < 1 else 0.0
            x_des, xd_des = spline(s), spline(s, 1) * sd
            ds = 1e-4
            Rm, Rp = rot(s - ds), rot(s + ds)
            w_des = Rotation.from_matrix(Rp @ Rm.T).as_rotvec() / (2 * ds) * sd
            qd, e = self._step(q, x_des, xd_des, rot(s), w_des, intent.q_pref)
            worst = max(worst, e)
            if k % c.record_every == 0:
                x, R, _ = self.pose(q)
                ts.append(t)
                qs.append(q.copy())
                poses.append(np.concatenate([x, Rotation.from_matrix(R).as_quat()]))
            q = q + c.dt * qd
        return Demonstration(np.array(ts), np.array(qs), np.array(poses), intent, worst)

    def check(self, demo: Demonstration) -> list[str]:
        """Reasons to reject a demonstration: limits (closer than the clearance beyond the
        margin), collisions, poor tracking, an end away from the goal."""
        keep = self.config.limit_margin + self.config.limit_clearance
        lo, hi = self.robot.lower + keep, self.robot.upper - keep
        problems = []
        if np.any(demo.q < lo) or np.any(demo.q > hi):
            problems.append("leaves the joint limits")
        if self.checker is not None and self.checker.first_collision(demo.q) is not None:
            problems.append("collides with the scene")
        if demo.tracking_error > 0.02:
            problems.append(f"tracks the intent only to {demo.tracking_error:.3f} m")
        end = float(np.linalg.norm(demo.pose[-1, :3] - demo.intent.goal))
        if end > self.config.end_tolerance:
            problems.append(f"ends {end:.3f} m from the goal")
        return problems
