"""Text that may go into generated C, and the one template filler that enforces it.

Everything treespec writes into an export (``<name>.c``, ``<name>.h``, the example
program, the Makefile and CMakeLists.txt) is a template under ``templates/`` filled by
:func:`fill_template`, plus CasADi's generated code. A template value must be a
:class:`CText`, and the only ways to make one are the functions below, each of which
either escapes its argument or refuses it:

- :func:`identifier` refuses anything but ``[A-Za-z_][A-Za-z0-9_]*`` (names from a spec
  are already that; a URDF's joint names are first mapped by :func:`mangle`);
- :func:`comment` escapes every character outside a small printable-ASCII set as
  ``\\xHH`` (its UTF-8 bytes), so no ``*/``, newline, backslash, ``?`` (trigraphs) or
  ``@`` (a template key) survives: a name from a URDF becomes inert comment text;
- :func:`number` and :func:`numbers` write finite floats as ``repr`` and integers as
  digits, refusing anything else;
- :func:`code` marks text that treespec's own code composed from the above and its own
  string literals (the learned and collision kernels' loops); it refuses text that is
  not plain ASCII, so a non-ASCII name that slipped into such text is caught.

A plain ``str`` given to :func:`fill_template` is an error, so a new emitter cannot put
unescaped text into generated C by forgetting to escape it.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import ExportError

TEMPLATES = Path(__file__).with_name("templates")

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_COMMENT_SAFE = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                          "0123456789 _.,:;()[]=+-<>'#%&|!~^$*/")
_CODE_CHARS = re.compile(r"[\x20-\x7e\n\t]*")


class CText(str):
    """A string known to be safe in generated C (made only by this module's functions)."""

    __slots__ = ()

    def __add__(self, other):  # CText + CText stays CText; + a plain str does not
        joined = str.__add__(self, other)
        return CText(joined) if isinstance(other, CText) else joined


def identifier(text: str) -> CText:
    """``text`` as a C identifier; an :class:`ExportError` when it is not one."""
    if not isinstance(text, str) or _IDENTIFIER.fullmatch(text) is None:
        raise ExportError(f"{text!r} is not a C identifier (letters, digits and '_', not "
                          "starting with a digit)")
    return CText(text)


def mangle(text: str) -> str:
    """Any name as identifier characters: each other character (UTF-8 byte) becomes '_'."""
    return re.sub(r"[^A-Za-z0-9_]", "_", text.encode("utf-8", "surrogatepass")
                  .decode("ascii", "replace"))


def comment(text: str) -> CText:
    """``text`` made inert inside a C ``/* */`` comment: the characters outside a
    printable set become ``\\xHH`` per UTF-8 byte, and so does a ``/`` or ``*`` that
    would make ``*/`` or ``/*`` with its neighbour (or with the template's text beside
    it: a leading ``/``, a trailing ``*``)."""
    out: list[str] = []
    text = str(text)
    for i, ch in enumerate(text):
        prev = out[-1][-1] if out else ""
        opener = ch == "/" and (prev in ("*", "") or text[i + 1:i + 2] == "*")
        closer = ch == "*" and (prev == "/" or i == len(text) - 1)
        if ch in _COMMENT_SAFE and not opener and not closer:
            out.append(ch)
        else:
            out.extend(f"\\x{b:02x}" for b in ch.encode("utf-8", "surrogatepass"))
    return CText("".join(out))


def number(value) -> CText:
    """A finite float (``repr``, exact) or an integer (digits) as a C literal."""
    if isinstance(value, (bool, np.bool_)):
        raise ExportError(f"internal error: {value!r} is not a number for generated C")
    if isinstance(value, (int, np.integer)):
        return CText(str(int(value)))
    x = float(value)
    if not np.isfinite(x):
        raise ExportError(f"internal error: {x!r} is not a finite number for generated C")
    return CText(repr(x))


def numbers(values: Iterable, integer: bool = False) -> CText:
    """Comma-separated literals (``"0.0"`` or ``"0"`` when there are none)."""
    flat = np.asarray(list(values) if not isinstance(values, np.ndarray) else values).ravel()
    items = [number(int(v)) if integer else number(float(v)) for v in flat]
    return CText(", ".join(items) or ("0" if integer else "0.0"))


def code(text: str) -> CText:
    """Text composed by treespec's own emitters; it must be printable ASCII."""
    if isinstance(text, CText):
        return text
    if not isinstance(text, str) or _CODE_CHARS.fullmatch(text) is None:
        raise ExportError("internal error: generated C text holds characters outside "
                          "printable ASCII; please report it")
    return CText(text)


def join(separator: str, parts: Iterable[CText]) -> CText:
    """``separator.join(parts)``, every part already a :class:`CText`."""
    parts = list(parts)
    for p in parts:
        _require(p, "join")
    return CText(code(separator).join(parts))


def _require(value, where: str) -> None:
    if not isinstance(value, CText):
        raise ExportError(f"internal error: {where}: {str(value)[:40]!r} reached generated C "
                          "without going through treespec.backend.ctext; please report it")


def fill_template(name: str, values: dict[str, CText]) -> CText:
    """``templates/<name>`` with every ``@KEY@`` replaced by ``values[KEY]``; every value
    must be a :class:`CText` and every key of the template filled."""
    text = (TEMPLATES / name).read_text()
    for key, value in values.items():
        _require(value, f"template {name}, @{key}@")
        text = text.replace("@" + key + "@", value)
    leftover = re.findall(r"@[A-Z_0-9]+@", text)
    leftover = [k for k in leftover if k not in ("@EVAL_BEGIN@", "@EVAL_END@")]
    if leftover:
        raise ExportError(f"internal error: template {name}: unfilled {leftover}")
    return CText(text)
