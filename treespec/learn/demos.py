"""Demonstrations: joint trajectories with times, from .npz files or CSV folders.

Formats (both documented in docs/learning.md):

- ``.npz`` (read with ``allow_pickle=False``): ``joint_names`` (strings) and,
  per demonstration i, ``demo<i>_t`` (T,) and ``demo<i>_q`` (T, joints);
  optionally ``demo<i>_qd`` (T, joints).
- a folder of ``*.csv`` files, one per demonstration, with a header ``t`` and
  the joint names (in any order), one row per sample; or one such ``.csv`` file.

Velocities not given are the Savitzky-Golay derivative (scipy) of q, which
needs uniform sampling. Columns are reordered to the robot's joint order;
columns of locked joints are ignored.
"""

from __future__ import annotations

import csv
import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..arrays import REAL_KINDS
from ..errors import TreespecError, did_you_mean
from ..files import MiB, open_regular, printable, read_regular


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
            raise DemoError(f"{name}: unknown joint '{j}'" + did_you_mean(j, robot.joint_names)
                            + " (a column that is not a joint: list it in the spec's "
                            "train.ignore_columns)")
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
                       t.savgol_window, t.savgol_order, t.ignore_columns)
    return [trim_start(d, t.trim) for d in demos]


def load_demos(path: str | Path, robot, locked=(), window: int = 9, order: int = 3,
               ignore=()) -> list[Demo]:
    """Demonstrations of ``robot``'s joints; columns of ``locked`` joints and the ``ignore``
    columns are left out, any other column that is not a joint is an error."""
    path = Path(path)
    if not path.exists():
        raise DemoError(f"{path}: no such file or folder")
    if path.is_dir():
        raw = [_read_csv(f) for f in sorted(path.glob("*.csv"))]
    elif path.suffix == ".npz":
        raw = _read_npz(path)
    elif path.suffix == ".csv":  # one demonstration
        raw = [_read_csv(path)]
    else:
        raise DemoError(f"{path}: demonstrations must be an .npz file, a .csv file or a folder "
                        "of .csv files")
    demos = []
    for name, joints, t, q, qd in raw:
        cols = _check(name, t, q, joints, robot, set(locked) | set(ignore))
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
        raise DemoError(f"{path}: no demonstrations found (an .npz needs 'joint_names' and "
                        "'demo<i>_t', 'demo<i>_q' for each demonstration i, or the 't' and "
                        "'q' of a treespec rollout; a folder needs *.csv files)")
    return demos


MAX_FILE_BYTES = 256 * MiB  # one .npz or .csv file as stored
MAX_ARRAY_BYTES = 512 * MiB  # all the arrays of one .npz, uncompressed (declared sizes)


def _read_npz(path: Path):
    """Every array of the file, read without pickle; any damage is a DemoError. The
    sizes the archive and each array's header declare are checked against the bounds
    before anything is decompressed or allocated (a zip bomb, a header claiming 1e12
    rows)."""
    with open_regular(path, MAX_FILE_BYTES, "demonstrations", DemoError) as fh:
        try:
            return _npz_demos(path, _npz_arrays(path, fh))
        except DemoError:
            raise
        except (ValueError, TypeError, KeyError, OSError, EOFError, zipfile.BadZipFile,
                RuntimeError) as exc:
            raise DemoError(f"{path}: cannot read ({exc}); an .npz of numeric arrays (object "
                            "arrays are refused)") from None


def _npz_arrays(path: Path, fh) -> dict[str, np.ndarray]:
    from numpy.lib import format as npy

    if fh.read(6) == b"\x93NUMPY":
        raise DemoError(f"{path}: a single array (.npy), not an .npz archive of "
                        "demonstrations")
    fh.seek(0)
    with zipfile.ZipFile(fh) as zf:
        members = zf.infolist()
        declared = sum(m.file_size for m in members)
        if declared > MAX_ARRAY_BYTES:
            raise DemoError(f"{path}: the archive declares {declared} bytes of arrays; "
                            f"treespec reads up to {MAX_ARRAY_BYTES} ({MAX_ARRAY_BYTES // MiB} "
                            "MiB)")
        out = {}
        for m in members:
            if not m.filename.endswith(".npy") or len(members) > 100_000:
                raise DemoError(f"{path}: '{printable(m.filename)[:80]}' is not an array of an "
                                ".npz archive")
            with zf.open(m) as f:
                version = npy.read_magic(f)
                read_header = npy.read_array_header_1_0 if version == (1, 0) else \
                    npy.read_array_header_2_0
                shape, _, dtype = read_header(f)
            need = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if need > m.file_size:
                raise DemoError(f"{path}: array '{m.filename[:-4]}' claims shape {shape} "
                                f"({need} bytes) in {m.file_size} bytes")
            with zf.open(m) as f:
                out[m.filename[:-4]] = npy.read_array(f, allow_pickle=False)
    return out


def _numeric(where: str, a: np.ndarray) -> np.ndarray:
    """A real float or integer array as float64; complex, time, text, object and masked
    arrays are refused (they would be converted to something)."""
    if a.dtype.kind not in REAL_KINDS:
        raise DemoError(f"{where}: dtype {a.dtype} is not a real number type (float or "
                        "integer arrays only)")
    return a.astype(float)


def _npz_demos(path: Path, data: dict[str, np.ndarray]):
    if "joint_names" not in data:
        raise DemoError(f"{path}: missing 'joint_names' (found {sorted(data)[:8]})")
    names = data["joint_names"]
    if names.dtype.kind != "U" or names.ndim != 1:
        raise DemoError(f"{path}: joint_names must be a 1-D array of strings, found "
                        f"{names.dtype} of shape {names.shape}")
    joints = [str(j) for j in names]
    if "q" in data and "t" in data and not any(k.startswith("demo") for k in data):
        return _rollout_demos(path, joints, data)
    ids = sorted({k[4:].split("_")[0] for k in data if k.startswith("demo")},
                 key=lambda i: (not i.isdigit(), int(i) if i.isdigit() else 0, i))
    out = []
    for i in ids:
        if f"demo{i}_q" not in data or f"demo{i}_t" not in data:
            raise DemoError(f"{path}: demo{i} needs both demo{i}_t and demo{i}_q")
        where = f"{path}:demo{i}"
        qd = _numeric(f"{where}_qd", data[f"demo{i}_qd"]) if f"demo{i}_qd" in data else None
        out.append((where, joints, _numeric(f"{where}_t", data[f"demo{i}_t"]),
                    _numeric(f"{where}_q", data[f"demo{i}_q"]), qd))
    return out


def _rollout_demos(path: Path, joints: list[str], data: dict[str, np.ndarray]):
    """The trajectories of a ``treespec rollout`` file (``t`` (T,), ``q`` (T, N, dof)) as N
    demonstrations (``q`` (T, dof): one)."""
    t, q = _numeric(f"{path}:t", data["t"]), _numeric(f"{path}:q", data["q"])
    if q.ndim == 2:
        q = q[:, None, :]
    if t.ndim != 1 or q.ndim != 3 or q.shape[0] != t.shape[0] or q.shape[2] != len(joints):
        raise DemoError(f"{path}: 't' {t.shape} and 'q' {q.shape} are not a rollout's "
                        f"(T,) and (T, N, {len(joints)} joints)")
    return [(f"{path}:rollout{i}", joints, t, q[:, i], None) for i in range(q.shape[1])]


def _read_csv(f: Path):
    """One demonstration from a CSV file: a header naming 't' and the joints, then rows."""
    text = read_regular(f, MAX_FILE_BYTES, "demonstrations", DemoError)
    try:
        rows = list(csv.reader(io.StringIO(text.decode("utf-8-sig"), newline="")))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise DemoError(f"{f}: not a UTF-8 CSV file ({exc})") from None
    if not rows or "t" not in rows[0]:
        raise DemoError(f"{f}:1: the header must name a 't' column and the joints")
    header = [h.strip() for h in rows[0]]
    body = [(line, r) for line, r in enumerate(rows[1:], start=2) if r]
    values = np.zeros((len(body), len(header)))
    for k, (line, r) in enumerate(body):
        if len(r) != len(header):
            raise DemoError(f"{f}:{line}: {len(r)} values; the header names "
                            f"{len(header)} columns")
        try:
            values[k] = [float(x) for x in r]
        except ValueError as exc:
            raise DemoError(f"{f}:{line}: not a number ({exc})") from None
    ti = header.index("t")
    joints = [h for i, h in enumerate(header) if i != ti]
    return str(f), joints, values[:, ti], np.delete(values, ti, axis=1), None


def save_demos_npz(path: str | Path, joint_names: list[str], demos: list[tuple]) -> Path:
    """Write (t, q[, qd]) tuples in the .npz format above."""
    arrays: dict[str, np.ndarray] = {"joint_names": np.array(joint_names)}
    for i, d in enumerate(demos):
        arrays[f"demo{i}_t"], arrays[f"demo{i}_q"] = d[0], d[1]
        if len(d) > 2:
            arrays[f"demo{i}_qd"] = d[2]
    np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool
    return Path(path)
