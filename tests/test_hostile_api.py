"""The Python API on inputs that are not numbers, and the cache on libraries that are not
what it built: refused with the argument's name, never a crash of the interpreter."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hostile import api, assert_refused, run_limited

ROOT = Path(__file__).resolve().parents[1]
PLANAR = ROOT / "examples" / "planar_reach.yaml"
SETUP = f"policy = treespec.load({str(PLANAR)!r}).compile()\nassert policy.backend == 'c'\n"

TYPES = {  # name: (an expression for q, words in the message)
    "complex": ("np.zeros(3, complex)", "complex128"),
    "datetime": ("np.zeros(3, 'datetime64[s]')", "datetime64[s]"),
    "timedelta": ("np.zeros(3, 'timedelta64[s]')", "timedelta64[s]"),
    "bool": ("np.zeros(3, bool)", "bool"),
    "object": ("np.array([0.1, None, 0.2], dtype=object)", "object"),
    "text_array": ("np.array(['0.1', '0.2', '0.3'])", "<U3"),
    "text_list": ("['0.1', '0.2', '0.3']", "list of <U3"),
    "masked": ("np.ma.masked_array(np.zeros(3), mask=[0, 1, 0])", "a masked array"),
    "ragged": ("[[0.1], [0.2, 0.3]]", "ragged"),
    "decimal": ("[__import__('decimal').Decimal('0.1')] * 3", "of objects"),
}

CALLS = {  # name: (the call, how the message names the argument)
    "call": ("policy({q})", "q (3 joints: j1, j2, j3)"),
    "batch": ("policy.batch([{q}, {q}])", "Q (N states x 3 joints)"),
    "potential": ("policy.potential({q})", "q (3 joints: j1, j2, j3)"),
    "terms": ("policy.terms({q})", "q (3 joints: j1, j2, j3)"),
    "task": ("policy.task('tip', {q})", "q (3 joints: j1, j2, j3)"),
    "param": ("policy(np.zeros(3), goal={q})", "parameter 'goal'"),
    "parameters": ("policy.parameters(goal={q})", "parameter 'goal'"),
}
LOOP = """
for case, q in CASES.items():
    try:
        {call}
        print(case, "|no error")
    except TreespecError as exc:
        print(case, "|" + str(exc).replace("\\n", " "))
"""


@pytest.mark.parametrize("call", sorted(CALLS))
def test_values_that_are_not_real_numbers_are_refused(call, tmp_path):
    """Each call on every case in one child process (a crash fails the whole call)."""
    form, name = CALLS[call]
    cases = "CASES = {" + ", ".join(f"{k!r}: {v}" for k, (v, _) in TYPES.items()) + "}\n"
    proc = api(SETUP + cases + LOOP.format(call=form.format(q="q")) +
               "raise TreespecError('done')", tmp_path)
    assert_refused(proc, "done")
    got = dict(line.split(" |", 1) for line in proc.stdout.splitlines() if " |" in line)
    for case, (_, words) in TYPES.items():
        message = got.get(case, "")
        assert message.startswith(name) and words in message, (case, message)
        if case not in ("masked", "ragged"):
            assert "must be real numbers (float or integer), got" in message, message


@pytest.mark.parametrize("value", ["2.0", "'2'", "0", "-1", "True", "[2]"])
def test_threads_is_checked_where_it_is_set(value, tmp_path):
    assert_refused(api(SETUP + f"policy.threads = {value}", tmp_path),
                   "threads must be None or a whole number >= 1")


def test_threads_accepts_whole_numbers_and_none(tmp_path):
    proc = api(SETUP + "policy.threads = np.int64(2)\nassert policy.threads == 2\n"
               "policy.threads = None\nassert policy.threads is None\n"
               "raise TreespecError('done')", tmp_path)
    assert_refused(proc, "done")


def test_a_torch_tensor_that_requires_grad_is_read_as_its_values(tmp_path):
    body = SETUP + (
        "import torch\n"
        "q = torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64, requires_grad=True)\n"
        "want = policy(np.array([0.1, 0.2, 0.3]))\n"
        "assert np.array_equal(policy(q), want)\n"
        "assert np.array_equal(policy.batch(torch.stack([q, q]))[1], want)\n"
        "assert np.array_equal(policy(q.detach(), goal=torch.zeros(3, requires_grad=True)),"
        " policy(np.array([0.1, 0.2, 0.3]), goal=np.zeros(3)))\n"
        "raise TreespecError('same')")
    assert_refused(api(body, tmp_path), "same")


def test_the_parameters_pointer_cannot_be_set(tmp_path):
    body = SETUP + ("P = policy.parameters()\n"
                    "try:\n    P.ptr = 0\nexcept AttributeError:\n"
                    "    raise TreespecError('read-only')\n")
    assert_refused(api(body, tmp_path), "read-only")


NONFINITE = (
    "treespec: 1\nname: logz\nrobot: {dof: 2}\nnodes:\n  e: {parent: root, map: {type: "
    "expression, expr: ['log(x[0])']}}\nleaves:\n  r: {node: e, type: regularizer}\n"
    "  a: {node: root, type: attractor, goal: [0.5, 0.5]}\n")


@pytest.mark.parametrize("call", ["policy(np.zeros(2))", "policy.terms(np.zeros(2))",
                                  "policy.task('e', np.zeros(2))",
                                  "policy.leaf('r', np.zeros(2))",
                                  "policy.potential(np.array([0.1, np.nan]))",
                                  "policy.task('e', np.array([np.inf, 0.0]))"])
@pytest.mark.parametrize("native", [True, False])
def test_every_evaluation_path_raises_on_non_finite_values(call, native, tmp_path):
    (tmp_path / "s.yaml").write_text(NONFINITE)
    body = f"policy = treespec.load('s.yaml').compile(native={native})\n{call}\n"
    assert_refused(api(body, tmp_path), "status")


# --- the cache of built libraries -----------------------------------------------------

def _child(cache: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    code = (f"import numpy as np, treespec\np = treespec.load({str(PLANAR)!r}).compile()\n"
            "assert p.backend == 'c', p.native_message\nprint(p(np.zeros(3)).tolist())\n")
    return run_limited([sys.executable, "-c", code], tmp_path, env={"TREESPEC_CACHE":
                                                                      str(cache)})


@pytest.mark.parametrize("damage", ["truncated", "replaced", "unrecorded", "emptied"])
def test_a_damaged_cached_library_is_built_again_not_loaded(damage, tmp_path):
    cache = tmp_path / "cache"
    first = _child(cache, tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    libs = sorted(cache.glob("*.so"))
    assert libs
    for lib in libs:
        data = lib.read_bytes()
        if damage == "truncated":
            lib.write_bytes(data[:len(data) // 3])
        elif damage == "replaced":  # same size, other bytes: a file the cache did not build
            lib.write_bytes(bytes(len(data)))
        elif damage == "unrecorded":
            lib.with_name(lib.name + ".sha256").unlink()
            lib.write_bytes(data[:100])
        else:
            lib.write_bytes(b"")
    again = _child(cache, tmp_path)
    assert again.returncode == 0, (again.returncode, again.stderr[-2000:])  # no SIGBUS
    assert again.stdout == first.stdout
    for lib in libs:  # built again, and recorded
        assert lib.read_bytes()[:4] == b"\x7fELF"
        size, digest = lib.with_name(lib.name + ".sha256").read_text().split()
        assert int(size) == lib.stat().st_size
    assert os.environ.get("TREESPEC_CACHE") != str(cache)


@pytest.mark.parametrize("text,words", [
    ("treespec: 1\nname: '\ud800'\n", "2:8: a character that is not text"),
    ("treespec: 1\nname: a\x00b\n", "unacceptable character #x0000"),
])
def test_spec_text_from_the_api_with_characters_that_are_not_text(text, words, tmp_path):
    """load_spec_text gets a str that no file decoding checked (libyaml reads UTF-8)."""
    proc = api(f"from treespec.spec import load_spec_text\nload_spec_text({text!r})", tmp_path)
    assert_refused(proc, words)
