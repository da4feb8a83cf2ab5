"""Errors that treespec reports to its users.

Every user-facing error carries one or more :class:`Issue` records, each with
the file, line and column of the offending value and its dotted path in the
spec, so that the CLI can print ``FILE:LINE:COL: dotted.path: message`` lines.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Location:
    """A position in a source file; line and column are 1-based."""

    file: str
    line: int = 0
    column: int = 0

    def __str__(self) -> str:
        if self.line <= 0:
            return self.file
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True)
class Issue:
    """One located problem: where, which value (dotted path) and what is wrong."""

    location: Location
    path: str
    message: str

    def __str__(self) -> str:
        where = f"{self.location}: " if self.location.file else ""
        what = f"{self.path}: " if self.path else ""
        return f"{where}{what}{self.message}"


class TreespecError(Exception):
    """Base class of every error treespec raises on purpose."""

    def __init__(self, issues: Issue | Sequence[Issue] | str):
        if isinstance(issues, str):
            issues = [Issue(Location(""), "", issues)]
        elif isinstance(issues, Issue):
            issues = [issues]
        self.issues: list[Issue] = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


class SpecError(TreespecError):
    """The spec file does not parse, does not validate or is inconsistent."""


class RobotError(SpecError):
    """The robot description cannot be used (missing, unparsable, floating base)."""


class WeightsError(TreespecError):
    """A weights file does not match the spec it is used with."""


class ExportError(TreespecError):
    """Generated code could not be written or built."""


class NativeBuildError(ExportError):
    """The C fast path could not be built: no compiler, a failing one, an unwritable cache."""


class NonFiniteError(TreespecError, ValueError):
    """A policy was called with, or returned, NaN or infinity (the C's status 1 and 2)."""

    def __init__(self, message: str, status: int):
        super().__init__(message)
        self.status = status


class TreespecWarning(UserWarning):
    """Something worked, but not as well as it could (the slower path was taken, ...)."""


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """Return ``"; known: a, b"`` plus a close match suggestion, for error texts."""
    known = list(dict.fromkeys(known))
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    if len(known) <= 12:
        listing = ", ".join(known)
    else:  # the twelve most like the name, so that a long list is not cut before them
        nearest = difflib.get_close_matches(name, known, n=12, cutoff=0.0)
        listing = ", ".join(nearest) + f", ... ({len(known)} in all)"
    return f"; known: {listing}{hint}"
