"""YAML loading that remembers where every value came from.

``load_yaml`` returns plain Python data plus a :class:`SourceMap` from each
value's path (a tuple of mapping keys and list indices) to its line and column,
so that later passes can report errors against the spec text.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import Issue, Location, SpecError

PathKey = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Maps value paths to their position in one file."""

    file: str
    positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)
    key_positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)

    def locate(self, path: PathKey) -> Location:
        """The position of ``path``, or of its nearest recorded ancestor."""
        path = tuple(path)
        while path and path not in self.positions:
            path = path[:-1]
        line, col = self.positions.get(path, (1, 1))
        return Location(self.file, line, col)

    def resolve(self, loc: tuple[Any, ...]) -> PathKey:
        """Drop the parts of a pydantic error location that are not data keys.

        Pydantic adds union tags (``'frame_point'``) and type names to its
        locations; only keys that exist in the data are kept.
        """
        out: list[str | int] = []
        for part in loc:
            cand = (*out, part)
            if cand in self.positions:
                out.append(part)
        return tuple(out)

    def issue(self, path: PathKey, message: str, at_key: bool = False) -> Issue:
        """An issue at ``path``'s value, or at its key when ``at_key`` (unknown fields)."""
        if at_key and tuple(path) in self.key_positions:
            line, col = self.key_positions[tuple(path)]
            return Issue(Location(self.file, line, col), dotted(path), message)
        return Issue(self.locate(path), dotted(path), message)


def dotted(path: PathKey) -> str:
    """``('nodes', 'hand', 'map')`` -> ``'nodes.hand.map'``; list items as ``[i]``."""
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text


def _mark(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


class _Builder:
    def __init__(self, smap: SourceMap):
        self.smap = smap
        self.constructor = yaml.SafeLoader("")  # scalar resolution only

    def build(self, node: yaml.Node, path: PathKey) -> Any:
        self.smap.positions[path] = _mark(node)
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for knode, vnode in node.value:
                key = self.constructor.construct_object(knode)
                if not isinstance(key, str | int | float | bool):
                    raise SpecError(self.smap.issue(path, "mapping keys must be plain scalars"))
                key = str(key)
                if key in out:
                    line, col = _mark(knode)
                    raise SpecError(Issue(Location(self.smap.file, line, col),
                                          dotted((*path, key)), "duplicate key"))
                self.smap.key_positions[path + (key,)] = _mark(knode)
                out[key] = self.build(vnode, (*path, key))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
        return self.constructor.construct_object(node)


def load_yaml(text: str, file: str) -> tuple[Any, SourceMap]:
    """Parse YAML ``text`` (safe tags only) and record each value's position."""
    smap = SourceMap(file)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        msg = f"YAML syntax error: {exc.problem or exc.context}"
        raise SpecError(Issue(Location(file, line, col), "", msg)) from None
    except yaml.YAMLError as exc:
        raise SpecError(Issue(Location(file, 1, 1), "", f"YAML error: {exc}")) from None
    if node is None:
        raise SpecError(Issue(Location(file, 1, 1), "", "the file is empty"))
    try:
        data = _Builder(smap).build(node, ())
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        issue = Issue(Location(file, line, col), "", f"YAML error: {exc.problem}")
        raise SpecError(issue) from None
    return data, smap


def read_yaml(path: str | Path) -> tuple[Any, SourceMap]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        issue = Issue(Location(str(path)), "", f"cannot read the spec: {exc.strerror}")
        raise SpecError(issue) from None
    return load_yaml(text, str(path))
