"""Shared fixtures: example paths, spec builders and the CLI runner.

The suite writes only into temporary folders: the C build cache, matplotlib's and
torch's compile caches point into one made for the session (before any test imports
matplotlib or torch), hypothesis keeps no database, and a run that leaves a
file in the checkout or in the cache folders of a home fails. The home is one made for
the session (HOME points there for the tests and every process they start), so a write
that escaped the redirection is found there, and what other processes of the user
write into the real home's caches meanwhile is not blamed on the tests.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import settings

from treespec.policy import compilable
from treespec.spec import load_spec_text
from treespec.tree import build_tree

# before any test imports what reads them (treespec reads its cache folder at each build)
SESSION_TMP = Path(tempfile.mkdtemp(prefix="treespec-tests-"))
atexit.register(shutil.rmtree, SESSION_TMP, ignore_errors=True)
for _var, _sub in (("TREESPEC_CACHE", "treespec"), ("MPLCONFIGDIR", "matplotlib"),
                   ("TORCHINDUCTOR_CACHE_DIR", "inductor"), ("TRITON_CACHE_DIR", "triton")):
    os.environ[_var] = str(SESSION_TMP / _sub)
REAL_HOME = os.environ.get("HOME", "")
SESSION_HOME = SESSION_TMP / "home"
SESSION_HOME.mkdir()
os.environ["HOME"] = str(SESSION_HOME)
os.environ["XDG_CACHE_HOME"] = str(SESSION_HOME / ".cache")

# the same examples on every run: a failure in CI is one a developer can reproduce
settings.register_profile("treespec", derandomize=True, print_blob=True, database=None)
settings.load_profile("treespec")

ROOT = Path(__file__).resolve().parents[1]
# the Panda's seven arm joints, the fingers locked open: the robot section of the test specs
PANDA_ROBOT = """robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
           panda_joint7]
  locked: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
"""
EXAMPLES = sorted((ROOT / "examples").glob("*.yaml"))
# a point system with one small learned leaf, trained for one epoch: the command-line tests'
LEARN = ("treespec: 1\nname: h\nrobot: {dof: 2}\nleaves:\n  f: {node: root, type: learned, "
         "goal: [0.0, 0.0], layers: 2, features: 8, hidden: [8]}\n  limits: {node: root, "
         "type: posture}\ntrain: {epochs: 1, batch_size: 16}\n")


def write_learn(folder: Path, starts=((0.5, 0.2),)) -> None:
    """LEARN as ``folder/l.yaml`` and ``folder/d.npz``: one decaying demonstration per
    start (40 samples over 2 s)."""
    from treespec.learn.demos import save_demos_npz

    (folder / "l.yaml").write_text(LEARN)
    t = np.linspace(0, 2, 40)
    save_demos_npz(folder / "d.npz", ["q0", "q1"],
                   [(t, np.stack([np.exp(-t) * a, np.exp(-t) * b], 1)) for a, b in starts])


# tool caches that running the suite may write into the checkout (Python's and pytest's)
CACHES = ("__pycache__", ".pytest_cache", ".hypothesis", ".ruff_cache", ".mypy_cache")


def _checkout_state() -> set[str] | None:
    """Every changed, untracked or ignored path of the checkout but the virtual
    environment and the tool caches (None outside a git checkout)."""
    import subprocess

    try:
        proc = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all",
                               "--ignored"], cwd=ROOT, capture_output=True, text=True,
                              timeout=60, env=dict(os.environ, HOME=REAL_HOME))
    except (OSError, subprocess.TimeoutExpired):
        return None
    if proc.returncode != 0:
        return None
    paths = {line[3:] for line in proc.stdout.splitlines()}
    return {p for p in paths if not p.startswith((".venv", "treespec.egg-info"))
            and not any(c in p.split("/") for c in CACHES)}


USER_CACHES = [SESSION_HOME / ".cache" / name for name in ("treespec", "matplotlib", "torch")]


def _user_cache_state() -> set[str]:
    """Every file (with its size and time) under the session home's caches: where the
    suite would write if it did not point the caches elsewhere (no other process uses
    this home)."""
    out = set()
    for root in USER_CACHES:
        if root.is_dir():
            for path in root.rglob("*"):
                if path.is_file():
                    st = path.stat()
                    out.add(f"{path} {st.st_size} {st.st_mtime_ns}")
    return out


def pytest_sessionstart(session):
    session.config._checkout_before = _checkout_state()
    session.config._caches_before = _user_cache_state()


def pytest_sessionfinish(session, exitstatus):
    """A file the suite left in the checkout or in the user's caches fails the run."""
    before = getattr(session.config, "_checkout_before", None)
    after = _checkout_state()
    if before is not None and after is not None:
        new = sorted(after - before)
        if new:
            print(f"\nthe tests wrote into the checkout: {new}")
            session.exitstatus = pytest.ExitCode.TESTS_FAILED
    changed = sorted(_user_cache_state() - getattr(session.config, "_caches_before", set()))
    if changed:
        print(f"\nthe tests wrote into the user's caches: {changed[:5]}")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def tree_from_text(text: str, base_dir: Path = ROOT / "examples", file: str = "spec.yaml"):
    """Build a Tree from inline YAML (dedented), with its ``compile`` method."""
    return compilable(build_tree(load_spec_text(textwrap.dedent(text), file, base_dir)))


def central_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central finite differences of f: R^n -> R^m at x, shape (m, n)."""
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.fixture
def planar(tmp_path):
    """The planar example and its URDF copied into a folder of the test's own."""
    shutil.copy(ROOT / "examples" / "planar_reach.yaml", tmp_path / "spec.yaml")
    shutil.copy(ROOT / "examples" / "planar3.urdf", tmp_path / "planar3.urdf")
    return tmp_path


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def validate_edited(runner, tmp_path, text: str, old: str, new: str):
    """``treespec validate`` on ``text`` with ``old`` replaced by ``new``: (result, text, file)."""
    from treespec.cli import cli

    assert old in text
    edited = text.replace(old, new, 1)
    spec = tmp_path / "spec.yaml"
    spec.write_text(edited)
    return runner.invoke(cli, ["validate", str(spec)]), edited, spec


def assert_located(result, text: str, needle: str, spec, message: str) -> None:
    """Exit 2, the first line at FILE:LINE:COL of ``needle`` in ``text``, ``message``, no
    traceback."""
    assert result.exit_code == 2, result.output
    offset = text.index(needle)
    line = text.count("\n", 0, offset) + 1
    col = offset - (text.rfind("\n", 0, offset) + 1) + 1
    first = result.stderr.splitlines()[0]
    assert first.startswith(f"{spec}:{line}:{col}: "), first
    assert message in result.stderr and "Traceback" not in result.stderr
