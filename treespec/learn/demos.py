"""Demonstrations: joint trajectories with times, from .npz files or CSV folders.

Formats (both documented in docs/learning.md):

- ``.npz`` (read with ``allow_pickle=False``): ``joint_names`` (strings) and,
  per demonstration i, ``demo<i>_t`` (T,) and ``demo<i>_q`` (T, joints);
  optionally ``demo<i>_qd`` (T, joints).
- a folder of ``*.csv`` files, one per demonstration, with a header ``t`` and
  the joint names (in any order), one row per sample.

Velocities not given are the Savitzky-Golay derivative (scipy) of q, which
needs uniform sampling. Columns are reordered to the robot's joint order;
columns of locked joints are ignored.
"""

from __future__ import annotations

import csv
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TreespecError, did_you_mean


class DemoError(TreespecError):
    """A demonstration file that cannot be used."""


@dataclass
class Demo:
    name: str
    t: np.ndarray  # (T,)
    q: np.ndarray  # (T, dof), robot order
    qd: np.ndarray  # (T, dof)


def _check(name: str, t, q, joints: list[str], robot, locked: set[str]) -> list[int]:
    if q.ndim != 2 or q.shape[1] != len(joints):
        raise DemoError(f"{name}: q has shape {q.shape}, expected (samples, {len(joints)}) for "
                        f"joints {joints}")
    if t.ndim != 1 or t.shape[0] != q.shape[0]:
        raise DemoError(f"{name}: t has {t.size} entries for {q.shape[0]} samples")
    if q.shape[0] < 2:
        raise DemoError(f"{name}: needs at least 2 samples")
    for arr, what in ((t, "t"), (q, "q")):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise DemoError(f"{name}: {what} is not finite at row {bad[0][0]}")
    step = np.diff(t)
    if np.any(step <= 0):
        row = int(np.argmax(step <= 0)) + 1
        raise DemoError(f"{name}: time is not strictly increasing at row {row}")
    cols = []
    for j in robot.joint_names:
        if j not in joints:
            raise DemoError(f"{name}: no column for joint '{j}'; columns: {joints}")
        cols.append(joints.index(j))
    for j in joints:
        if j not in robot.joint_names and j not in locked:
            raise DemoError(f"{name}: unknown joint '{j}'" + did_you_mean(j, robot.joint_names))
    return cols


def savgol_velocity(t: np.ndarray, q: np.ndarray, window: int, order: int, name: str):
    """dq/dt by a Savitzky-Golay filter (scipy.signal.savgol_filter, deriv=1)."""
    from scipy.signal import savgol_filter

    dt = np.diff(t)
    if np.ptp(dt) > 1e-3 * dt.mean():
        raise DemoError(f"{name}: the samples are not evenly spaced in time (steps from "
                        f"{dt.min():.4g} to {dt.max():.4g} s); resample, or give velocities")
    n = q.shape[0]
    window = min(window, n if n % 2 else n - 1)
    order = min(order, window - 1)
    if window < 3:
        return np.gradient(q, t, axis=0)
    return savgol_filter(q, window, order, deriv=1, delta=float(dt.mean()), axis=0)


def trim_start(demo: Demo, fraction: float) -> Demo:
    """Drop the samples before the joint speed first reaches ``fraction`` of its peak."""
    if fraction <= 0:
        return demo
    speed = np.linalg.norm(demo.qd, axis=1)
    first = int(np.argmax(speed >= fraction * speed.max()))
    return Demo(demo.name, demo.t[first:] - demo.t[first], demo.q[first:], demo.qd[first:])


def load_spec_demos(tree, path: str | Path) -> list[Demo]:
    """Demonstrations read with the settings of the spec's ``train:`` section."""
    t = tree.source.spec.train
    demos = load_demos(path, tree.robot, getattr(tree.source.spec.robot, "locked", {}),
                       t.savgol_window, t.savgol_order)
    return [trim_start(d, t.trim) for d in demos]


def load_demos(path: str | Path, robot, locked=(), window: int = 9, order: int = 3) -> list[Demo]:
    path = Path(path)
    if not path.exists():
        raise DemoError(f"{path}: no such file or folder")
    if path.is_dir():
        raw = _read_csv_dir(path)
    elif path.suffix == ".npz" and path.is_file():
        raw = _read_npz(path)
    else:
        raise DemoError(f"{path}: demonstrations must be an .npz file or a folder of .csv files")
    demos = []
    for name, joints, t, q, qd in raw:
        cols = _check(name, t, q, joints, robot, set(locked))
        q = q[:, cols]
        if qd is not None and qd.shape != (t.shape[0], len(joints)):
            raise DemoError(f"{name}: qd has shape {qd.shape}, q {(t.shape[0], len(joints))}")
        if qd is None:
            qd = savgol_velocity(t, q, window, order, name)
        else:
            if qd.shape != (q.shape[0], len(joints)) or not np.all(np.isfinite(qd)):
                raise DemoError(f"{name}: qd must be finite, of the same shape as q")
            qd = qd[:, cols]
        demos.append(Demo(name, t, q, qd))
    if not demos:
        raise DemoError(f"{path}: no demonstrations found")
    return demos


def _read_npz(path: Path):
    """Every array of the file, read without pickle; any damage is a DemoError."""
    try:
        return _npz_demos(path, np.load(path, allow_pickle=False))
    except DemoError:
        raise
    except (ValueError, TypeError, KeyError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise DemoError(f"{path}: cannot read ({exc}); an .npz of numeric arrays (object "
                        "arrays are refused)") from None


def _npz_demos(path: Path, data):
    if not hasattr(data, "files"):
        raise DemoError(f"{path}: a single array, not an .npz archive of demonstrations")
    if "joint_names" not in data:
        raise DemoError(f"{path}: missing 'joint_names'")
    joints = [str(j) for j in data["joint_names"]]
    ids = sorted({k[4:].split("_")[0] for k in data.files if k.startswith("demo")},
                 key=lambda i: (not i.isdigit(), int(i) if i.isdigit() else 0, i))
    out = []
    for i in ids:
        if f"demo{i}_q" not in data or f"demo{i}_t" not in data:
            raise DemoError(f"{path}: demo{i} needs both demo{i}_t and demo{i}_q")
        qd = data[f"demo{i}_qd"].astype(float) if f"demo{i}_qd" in data else None
        out.append((f"{path}:demo{i}", joints, data[f"demo{i}_t"].astype(float),
                    data[f"demo{i}_q"].astype(float), qd))
    return out


def _read_csv_dir(path: Path):
    out = []
    for f in sorted(path.glob("*.csv")):
        with f.open(newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or "t" not in rows[0]:
            raise DemoError(f"{f}:1: the header must name a 't' column and the joints")
        header = [h.strip() for h in rows[0]]
        try:
            values = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
        except ValueError as exc:
            raise DemoError(f"{f}: not a number ({exc})") from None
        if values.ndim != 2 or values.shape[1] != len(header):
            raise DemoError(f"{f}: every row must have {len(header)} values")
        ti = header.index("t")
        joints = [h for i, h in enumerate(header) if i != ti]
        out.append((str(f), joints, values[:, ti], np.delete(values, ti, axis=1), None))
    return out


def save_demos_npz(path: str | Path, joint_names: list[str], demos: list[tuple]) -> Path:
    """Write (t, q[, qd]) tuples in the .npz format above."""
    arrays: dict[str, np.ndarray] = {"joint_names": np.array(joint_names)}
    for i, d in enumerate(demos):
        arrays[f"demo{i}_t"], arrays[f"demo{i}_q"] = d[0], d[1]
        if len(d) > 2:
            arrays[f"demo{i}_qd"] = d[2]
    np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool
    return Path(path)
