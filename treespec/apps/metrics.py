"""The paper's metrics: position and orientation error against demonstrations,
and success from novel starts (goals reached, no collision, limits respected).

Poses come from Pinocchio (the reference kinematics); rotations become unit
quaternions with scipy's ``Rotation``. Errors are averaged over the
trajectory, comparing demonstration and rollout at the same time stamps:

    position error    = mean_t ||p_demo(t) - p_rollout(t)||              (m)
    orientation error = mean_t arccos(|o_demo(t) . o_rollout(t)|)          (rad)

The absolute value makes q and -q, the same rotation, agree.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .rollout import rollout


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), shape (..., 4), of rotation matrices (..., 3, 3)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(*R.shape[:-2], 4)


def position_error(p_demo: np.ndarray, p_roll: np.ndarray) -> float:
    """Mean Euclidean distance between two (T, 3) paths sampled at the same times."""
    return float(np.mean(np.linalg.norm(np.asarray(p_demo) - np.asarray(p_roll), axis=-1)))


def orientation_error(o_demo: np.ndarray, o_roll: np.ndarray) -> float:
    """Mean angle arccos(|<o1, o2>|) between two (T, 4) quaternion series (normalised here)."""
    a = np.asarray(o_demo, float)
    b = np.asarray(o_roll, float)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return float(np.mean(np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0))))


def frame_poses(robot, frame: str, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (..., 3) and quaternions (..., 4) of a frame along configurations (..., dof)."""
    import pinocchio as pin

    Q = np.asarray(Q, dtype=float)
    flat = Q.reshape(-1, Q.shape[-1])
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(frame)
    P, R = np.empty((len(flat), 3)), np.empty((len(flat), 3, 3))
    for k, q in enumerate(flat):
        pin.forwardKinematics(model, data, robot.pinocchio_q(q))
        M = pin.updateFramePlacement(model, data, fid)
        P[k], R[k] = M.translation, M.rotation
    shape = Q.shape[:-1]
    return P.reshape(*shape, 3), quaternions(R).reshape(*shape, 4)


def within_limits(robot, Q: np.ndarray, tolerance: float = 1e-6) -> bool:
    Q = np.asarray(Q)
    return bool(np.all(Q >= robot.lower - tolerance) and np.all(Q <= robot.upper + tolerance))


@dataclass
class DemoScore:
    demo: str
    position_error: float
    orientation_error: float


def score_demonstrations(policy, tree, demos, frame: str, method: str = "rk4",
                         **params) -> list[DemoScore]:
    """Roll out from each demonstration's first state with its time stamps; compare poses."""
    scores = []
    for demo in demos:
        dt = float(np.mean(np.diff(demo.t)))
        traj = rollout(policy, demo.q[0], demo.t[-1] - demo.t[0], dt, method, **params)
        n = min(len(traj), len(demo.q))
        p_d, o_d = frame_poses(tree.robot, frame, demo.q[:n])
        p_r, o_r = frame_poses(tree.robot, frame, traj[:n])
        scores.append(DemoScore(demo.name, position_error(p_d, p_r), orientation_error(o_d, o_r)))
    return scores


@dataclass
class Outcome:
    reached: bool
    collision_free: bool
    within_limits: bool
    final_errors: dict[str, float]
    potential_falls: bool = True  # the root potential never rose (apps.summary.potential_rose)

    @property
    def success(self) -> bool:
        return self.reached and self.collision_free and self.within_limits and \
            self.potential_falls

    def as_dict(self) -> dict:
        return {**asdict(self), "success": self.success}


def goal_errors(tasks, tree, q: np.ndarray, **params) -> dict[str, float]:
    """Distance to the goal of every attractor and learned leaf, at q.

    ``tasks`` is a compiled policy of the tree, used for its task maps only.
    """
    P = tasks.params.pack(params) if params else tasks.params.defaults
    out = {}
    for name, leaf in tree.leaves.items():
        if leaf.type in ("attractor", "learned"):
            z, _ = tasks.task(leaf.node, q, **params)
            out[name] = float(np.linalg.norm(z - leaf.goal.numeric(P)))
    return out


def success_from(policy, tree, starts: np.ndarray, duration: float, dt: float,
                 tolerance: float, checker=None, tasks=None, **params) -> list[Outcome]:
    """Roll out from each start (batched); judge goals, collisions (``checker``) and limits.

    ``tasks``: a compiled policy of the tree for the goals' task maps when ``policy`` has
    none (the joint-space baseline); default ``policy`` itself.
    """
    traj = rollout(policy, np.atleast_2d(starts), duration, dt, "rk4", **params)
    outcomes = judge(tasks or policy, tree, traj, tolerance, checker, **params)
    if tasks is None or tasks is policy:  # a policy of the tree: its potential must fall
        from .summary import potential_rose

        for i, o in enumerate(outcomes):
            o.potential_falls = not potential_rose(
                [policy.potential(q, **params) for q in traj[:, i]])
    return outcomes


def judge(tasks, tree, traj: np.ndarray, tolerance: float, checker=None,
          **params) -> list[Outcome]:
    """The outcome of each rollout of ``traj`` (T, N, dof): goals at its end, collisions
    along it, joint limits."""
    outcomes = []
    for i in range(traj.shape[1]):
        path = traj[:, i]
        errors = goal_errors(tasks, tree, path[-1], **params)
        free = checker is None or checker.first_collision(path) is None
        outcomes.append(Outcome(all(e <= tolerance for e in errors.values()), free,
                                within_limits(tree.robot, path), errors))
    return outcomes


def judge_until(tasks, tree, traj: np.ndarray, dt: float, horizon: float, tolerance: float,
                checker=None, **params) -> tuple[list[Outcome], np.ndarray]:
    """For rollouts ``traj`` (T, N, dof) at step ``dt`` that may run past ``horizon``: each
    one's outcome at the horizon (:func:`judge`) and its first time within the tolerance
    over the whole of it (:func:`first_within`)."""
    steps = int(round(horizon / dt))
    return (judge(tasks, tree, traj[:steps + 1], tolerance, checker, **params),
            first_within(tasks, tree, traj, dt, tolerance, **params))


def time_to_goal(policy, tree, starts: np.ndarray, duration: float, dt: float,
                 tolerance: float, tasks=None, every: int = 10, **params) -> np.ndarray:
    """Per start, the first time (s) at which every goal is within ``tolerance``, checked
    every ``every`` steps of an rk4 rollout of ``duration``; inf where none is."""
    traj = rollout(policy, np.atleast_2d(starts), duration, dt, "rk4", **params)
    return first_within(tasks or policy, tree, traj, dt, tolerance, every, **params)


def first_within(tasks, tree, traj: np.ndarray, dt: float, tolerance: float,
                 every: int = 10, **params) -> np.ndarray:
    """Per rollout of ``traj`` (T, N, dof), the first checked time with every goal within
    ``tolerance`` (every ``every`` steps of ``dt``); inf where none is."""
    out = np.full(traj.shape[1], np.inf)
    for i in range(traj.shape[1]):
        for k in range(0, traj.shape[0], every):
            errors = goal_errors(tasks, tree, traj[k, i], **params)
            if all(e <= tolerance for e in errors.values()):
                out[i] = k * dt
                break
    return out
