"""``treespec rollout`` and ``treespec evaluate``: run a policy, score it, draw it."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..errors import TreespecError, did_you_mean
from ..files import MiB, OutputFolder, printable, read_regular
from .rollout import MAX_STARTS, rollout

MAX_STARTS_FILE = 64 * MiB  # a .npy or .csv file of starts


def default_frame(tree) -> str:
    """The frame of the first attractor's ``frame_point`` node, else the URDF's last frame."""
    for leaf in tree.leaves.values():
        node = tree.nodes[leaf.node]
        if leaf.type in ("attractor", "learned") and node.map is not None \
                and node.map.type == "frame_point":
            return node.map.spec.frame
    if tree.robot.model is None:
        raise TreespecError("rollouts of a point system have no end-effector frame")
    return tree.robot.frame_names[-1]


def parse_starts(values: list[str], dof: int) -> np.ndarray:
    """``--q0`` values: comma-separated numbers, or a .npy / .csv file of starts."""
    rows: list[np.ndarray] = []
    for v in values:
        path = Path(v)
        if path.suffix in (".npy", ".csv") and path.exists():
            raw = read_regular(path, MAX_STARTS_FILE, "starts")
            try:
                arr = np.load(io.BytesIO(raw), allow_pickle=False) if path.suffix == ".npy" \
                    else np.loadtxt(io.StringIO(raw.decode("utf-8")), delimiter=",", ndmin=2)
            except (ValueError, TypeError, OSError, EOFError, UnicodeDecodeError) as exc:
                raise TreespecError(f"{printable(path)}: not a table of starts ({exc})") \
                    from None
            if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "fiu":
                raise TreespecError(f"{printable(path)}: starts must be real numbers, found "
                                    f"dtype {getattr(arr, 'dtype', type(arr).__name__)}")
            rows.extend(np.atleast_2d(arr.astype(float)))
            if len(rows) > MAX_STARTS:
                raise TreespecError(f"--q0: more than {MAX_STARTS} starts")
        else:
            try:
                rows.append(np.array([float(x) for x in v.split(",")]))
            except ValueError:
                raise TreespecError(f"--q0 {v!r}: expected {dof} comma-separated numbers or "
                                    "a .npy/.csv file") from None
    try:
        Q = np.array(rows, dtype=float)
    except ValueError:
        raise TreespecError(f"--q0: each start needs {dof} joint values") from None
    if Q.ndim != 2 or Q.shape[1] != dof:
        raise TreespecError(f"--q0: each start needs {dof} joint values, found "
                            f"{Q.shape[-1] if Q.size else 0}")
    if not np.isfinite(Q).all():
        raise TreespecError(f"--q0: start {int(np.argmax(~np.isfinite(Q).all(1)))} holds NaN "
                            "or infinity")
    return Q


def warn_outside_limits(tree, Q: np.ndarray, what: str = "--q0") -> None:
    """One warning for the starts that lie outside the joint limits (degrees typed as
    radians, a wrong joint order): the joint-limit leaves push back from there."""
    import warnings

    from ..errors import TreespecWarning

    lo, hi = tree.robot.lower, tree.robot.upper
    outside = (Q < lo - 1e-9) | (Q > hi + 1e-9)
    if not outside.any():
        return
    i, j = (int(k) for k in np.argwhere(outside)[0])
    hint = " (degrees? q is in rad)" if abs(Q[i, j]) > 2 * np.pi else ""
    warnings.warn(f"{what}: {int(outside.any(1).sum())} of {len(Q)} starts lie outside the "
                  f"joint limits; start {i}: {tree.robot.joint_names[j]} = {Q[i, j]:g}, "
                  f"limits [{lo[j]:g}, {hi[j]:g}]{hint}", TreespecWarning, stacklevel=2)


def parse_params(values: list[str], layout) -> dict[str, list[float]]:
    out = {}
    for v in values:
        name, sep, rest = v.partition("=")
        if not layout.items:
            raise TreespecError(f"--param {v!r}: this spec has no runtime parameters")
        if not sep:
            raise TreespecError(f"--param {v!r}: expected NAME=V1,V2,... with NAME one of "
                                f"{', '.join(layout.items)}")
        if name not in layout.items:
            raise TreespecError(f"--param {v!r}: unknown parameter '{name}'"
                                + did_you_mean(name, layout.items))
        try:
            out[name] = [float(x) for x in rest.split(",")]
        except ValueError:
            raise TreespecError(f"--param {v!r}: values must be numbers") from None
        if not all(np.isfinite(out[name])):
            raise TreespecError(f"--param {v!r}: values must be finite")
        try:
            layout.pack({name: out[name]})  # the parameters' own checks: size, a goal pose
        except TreespecError as exc:
            raise TreespecError(f"--param {v!r}: {exc.issues[0].message}") from None
    return out


def run_rollout(tree, policy, starts, duration, dt, method, params, out: Path,
                demos=None, frame: str | None = None, explain: bool = False,
                force: bool = False, inputs=()) -> dict:
    """Roll out from ``starts`` and write ``out``: a new or empty folder, or one treespec
    wrote before (``force``), written whole or not at all and never over an input."""
    from .metrics import frame_poses

    out = Path(out)
    if tree.robot.model is not None:
        frame = frame or default_frame(tree)
        if frame not in tree.robot.frame_names:
            raise TreespecError(f"--frame: unknown frame '{frame}'"
                                + did_you_mean(frame, tree.robot.frame_names))
    with OutputFolder(out, "treespec rollout", [*tree.input_files(), *inputs],
                      force) as staged:
        traj = rollout(policy, starts, duration, dt, method, **params)
        t = np.arange(traj.shape[0]) * dt
        arrays = {"t": t, "q": traj, "joint_names": np.array(tree.robot.joint_names)}
        files = [staged / "rollout.npz"]
        if tree.robot.model is not None and frame is not None:
            from .plots import plot_paths

            P, quats = frame_poses(tree.robot, frame, traj)
            arrays.update(position=P, quaternion=quats, frame=np.array(frame))
            demo_paths = [frame_poses(tree.robot, frame, d.q)[0] for d in demos or []]
            pvec = tree.params.pack(params) if params else tree.params.defaults
            files.append(plot_paths(P, staged / "path.png", demo_paths, tree.scene,
                                    pvec=pvec))
        np.savez(staged / "rollout.npz", **arrays)
        from .plots import plot_joints

        files.append(plot_joints(t, traj, tree.robot.joint_names, staged / "joints.png",
                                 tree.robot.lower, tree.robot.upper))
        if explain:  # the first start's rollout, at most 500 samples of it
            files += explain_rollout(tree, policy, traj[:, 0], dt, params, staged,
                                     max(1, traj.shape[0] // 500))
    return {"steps": traj.shape[0] - 1, "starts": traj.shape[1], "traj": traj,
            "files": [str(out / Path(f).name) for f in files]}


def explain_rollout(tree, policy, traj: np.ndarray, dt: float, params: dict, out: Path,
                    stride: int = 1) -> list[Path]:
    """Which leaf is in charge where: along one rollout (T, dof), each leaf's share of
    the root metric, tr(J_k^T M_k J_k) / tr(M_r), and each goal's distance |z_k - goal_k|
    (the leaves with a goal), as ``explain.csv`` and ``explain.png``."""
    from .metrics import goal_errors
    from .plots import plot_explain

    steps = np.arange(0, traj.shape[0], stride)
    names = list(tree.leaves)
    share = np.zeros((len(steps), len(names)))
    errors = []
    for i, s in enumerate(steps):
        q = traj[s]
        total = float(np.trace(policy.terms(q, **params)[0]))
        for j, k in enumerate(names):
            share[i, j] = float(np.trace(policy.leaf(k, q, **params)[1])) / max(total, 1e-300)
        errors.append(goal_errors(policy, tree, q, **params))
    goals = list(errors[0])
    dist = np.array([[e[k] for k in goals] for e in errors]).reshape(len(steps), len(goals))
    t = steps * dt
    header = ["t", *(f"share_{k}" for k in names), *(f"distance_{k}" for k in goals)]
    table = np.column_stack([t, share, dist])
    csv = out / "explain.csv"
    np.savetxt(csv, table, delimiter=",", header=",".join(header), comments="", fmt="%.6g")
    png = plot_explain(t, share, names, dist, goals, out / "explain.png")
    return [csv, png]


def _scores(tree, policy, demos, starts, duration, dt, tolerance, frame) -> dict:
    from .metrics import score_demonstrations, success_from
    from .scene import CollisionChecker

    scores = score_demonstrations(policy, tree, demos, frame)
    checker = CollisionChecker.from_tree(tree) if tree.source.spec.scene else None
    outcomes = success_from(policy, tree, starts, duration, dt, tolerance, checker) \
        if starts is not None and len(starts) else []
    return {
        "position_error": float(np.mean([s.position_error for s in scores])),
        "orientation_error": float(np.mean([s.orientation_error for s in scores])),
        "demos": [vars(s) for s in scores],
        "success_rate": float(np.mean([o.success for o in outcomes])) if outcomes else None,
        "outcomes": [o.as_dict() for o in outcomes],
    }


def run_evaluate(tree, policy, demos, starts, duration, dt, tolerance, out: Path,
                 force: bool = False, inputs=(), default=None) -> dict:
    """Score ``policy`` against ``demos`` (and from ``starts``); with ``default`` (the
    hand-designed part of the tree, compiled: ``(tree, policy)``), score it the same way
    beside it, under ``"hand_designed"``."""
    frame = default_frame(tree)
    report = {"frame": frame, **_scores(tree, policy, demos, starts, duration, dt, tolerance,
                                        frame)}
    if default is not None:
        report["hand_designed"] = _scores(default[0], default[1], demos, starts, duration,
                                          dt, tolerance, frame)
    with OutputFolder(out, "treespec evaluate", [*tree.input_files(), *inputs],
                      force) as staged:
        (staged / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    return report
