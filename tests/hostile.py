"""Running untrusted input in a child process with a time and a memory limit.

Used by the hostile-input corpus and its property-based sibling: a case passes
when the child exits with status 2 (or returns the documented exception) and
prints a message that names the problem, with no traceback, no crash, no hang.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

MEMORY = 3 << 30  # bytes of address space per case (a Panda compile needs under 2 GiB)
TIMEOUT = 120  # seconds per case; the slowest legitimate case (a cold C build) takes ~5


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def run_limited(argv: list[str], cwd: Path, env: dict | None = None,
                timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    """Run ``argv`` under the limits; a hang becomes a failed assertion, not a stuck suite."""
    full_env = dict(os.environ, **(env or {}))
    try:
        return subprocess.run(argv, cwd=cwd, env=full_env, capture_output=True, text=True,
                              timeout=timeout, preexec_fn=_limits, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{argv[:4]}... did not finish in {timeout} s") from None


def cli(args: list[str], cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return run_limited([sys.executable, "-m", "treespec.cli", *args], cwd, env)


HARNESS = """
import sys
import numpy as np
import treespec
from treespec.errors import TreespecError
try:
{body}
except TreespecError as exc:
    print(f"{{type(exc).__name__}}: {{exc}}", file=sys.stderr)
    sys.exit(2)
print("no error", file=sys.stderr)
"""


def api(body: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``body`` (Python) under the limits; a TreespecError exits with status 2."""
    code = HARNESS.format(body=textwrap.indent(textwrap.dedent(body), "    "))
    return run_limited([sys.executable, "-c", code], cwd, env)


def assert_refused(proc: subprocess.CompletedProcess, needle: str) -> None:
    """Exit 2, the expected words, and neither a traceback nor a crash."""
    err = proc.stderr
    assert "Traceback" not in err, err[-3000:]
    assert proc.returncode == 2, (proc.returncode, err[-3000:])
    assert needle in err, (needle, err[-3000:])
