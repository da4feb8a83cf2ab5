"""Text that reaches generated C: escaped or refused by one module (treespec.backend.ctext).

A URDF's joint names are the untrusted text that the export writes into C (the header
documents the joint order); a name holding ``*/`` and C code must stay comment text (a
newline in a name is refused when the URDF is read, test_hostile_files), and a new
emitter cannot bypass the escaping by handing a plain string to the template filler.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest
from hypothesis import given
from hypothesis import strategies as st

from treespec import load
from treespec.backend.ctext import (
    CText,
    code,
    comment,
    fill_template,
    identifier,
    join,
    number,
    numbers,
)
from treespec.errors import ExportError

CC = shutil.which("cc") or shutil.which("gcc")
EVIL = "j1*/ #include \"evil.h\" int evil_global;/*"


def evil_urdf(joint: str = EVIL) -> str:
    return (f"<robot name='u'><link name='base'/><link name='a'/><link name='b'/>"
            f"<joint name='{joint}' type='revolute'><parent link='base'/><child link='a'/>"
            "<axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>"
            "<joint name='j2' type='revolute'><parent link='a'/><child link='b'/>"
            "<origin xyz='0 0 0.3'/><axis xyz='0 1 0'/>"
            "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>")


SPEC = """treespec: 1
name: inj
robot: {urdf: u.urdf}
nodes:
  tip: {parent: root, map: {type: frame_point, frame: b, offset: [0, 0, 0.2]}}
leaves:
  reach: {node: tip, type: attractor, goal: [0.1, 0.1, 0.4]}
"""


@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_urdf_joint_name_cannot_inject_c(tmp_path):
    (tmp_path / "u.urdf").write_text(evil_urdf())
    (tmp_path / "s.yaml").write_text(SPEC)
    policy = load(tmp_path / "s.yaml").compile()
    assert policy.joint_names[0].startswith("j1*/ #include")  # the name reached treespec
    result = policy.export_c(tmp_path / "out")
    assert result.built, result.messages
    for name in ("inj.h", "inj.c", "example_main.c"):
        # the preprocessor drops comments: what is left must not hold the injected code
        pre = subprocess.run([CC, "-E", "-P", "-I", str(tmp_path / "out"),
                              str(tmp_path / "out" / name)], capture_output=True, text=True)
        assert pre.returncode == 0, pre.stderr[-2000:]
        assert "evil" not in pre.stdout, name
    header = (tmp_path / "out" / "inj.h").read_text()
    assert "#include \"evil.h\"" not in header
    assert "j1*\\x2f #include \\x22evil.h\\x22" in header  # still readable, escaped
    assert "#define INJ_Q_J1____INCLUDE__EVIL_H__INT_EVIL_GLOBAL___ 0" in header


@given(st.text())
def test_comment_text_never_ends_or_opens_a_comment(text):
    c = comment(text)
    assert isinstance(c, CText)
    assert c.isascii() and c.isprintable()
    for bad in ("*/", "/*", "\\\n", "?", "@"):
        assert bad not in c
    assert not c.startswith("/") and not c.endswith("*")
    assert "\\" not in c.replace("\\x", "")  # a backslash only begins an escape


def test_identifier_refuses_what_is_not_one():
    assert identifier("panda_reach") == "panda_reach"
    for bad in ("", "1abc", "a-b", "a b", "a\nb", "a*/b", "é"):
        with pytest.raises(ExportError, match="not a C identifier"):
            identifier(bad)


def test_numbers_are_finite_literals():
    assert number(3) == "3" and number(0.1) == "0.1" and numbers([]) == "0.0"
    assert numbers([1, 2], integer=True) == "1, 2"
    for bad in (float("nan"), float("inf"), True):
        with pytest.raises(ExportError):
            number(bad)


def test_the_template_filler_refuses_plain_text():
    values = {"NAME": identifier("x")}
    assert "libx.a" in fill_template("Makefile.in", values)
    with pytest.raises(ExportError, match="without going through treespec.backend.ctext"):
        fill_template("Makefile.in", {"NAME": "x\nall:\n\trm -rf /"})
    with pytest.raises(ExportError, match="unfilled"):
        fill_template("Makefile.in", {})
    # a CText joined with plain text is plain text again
    with pytest.raises(ExportError):
        fill_template("Makefile.in", {"NAME": identifier("x") + "\n"})
    with pytest.raises(ExportError):
        join("\n", [code("a"), "b"])  # type: ignore[list-item]
    with pytest.raises(ExportError, match="printable ASCII"):
        code("int x; // \u2028")
