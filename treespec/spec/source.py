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

from ..errors import Issue, Location, SpecError, TreespecError
from ..files import printable, read_regular

PathKey = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Maps value paths to their position in one file."""

    file: str
    positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)
    key_positions: dict[PathKey, tuple[int, int]] = field(default_factory=dict)
    files: dict[PathKey, str] = field(default_factory=dict)  # values from included files

    def file_of(self, path: PathKey) -> str:
        for k in range(len(path), 0, -1):
            if tuple(path[:k]) in self.files:
                return self.files[tuple(path[:k])]
        return self.file

    def locate(self, path: PathKey) -> Location:
        """The position of ``path``, or of its nearest recorded ancestor."""
        path = tuple(path)
        while path and path not in self.positions:
            path = path[:-1]
        line, col = self.positions.get(path, (1, 1))
        return Location(self.file_of(path), line, col)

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
            return Issue(Location(self.file_of(path), line, col), dotted(path), message)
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


# Limits on what one spec may make the loader do. A spec is a page or two of YAML:
# these are far above any real one and far below what exhausts the machine.
MAX_BYTES = 1 << 20  # 1 MiB of text
MAX_DEPTH = 64  # nested mappings and lists
MAX_VALUES = 100_000  # values after expanding aliases (a few hundred in a real spec)


_YAML_TAG = "tag:yaml.org,2002:"
_SCALARS = ("str", "int", "float", "bool", "null")


def _mark(node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _at(file: str, node, message: str, path: PathKey = ()) -> SpecError:
    line, col = _mark(node)
    return SpecError(Issue(Location(file, line, col), dotted(path), message))


class _Builder:
    """Plain data from a composed YAML graph, each value's position recorded.

    Aliases are expanded here (PyYAML's composer shares the aliased node), so
    this is where a spec's size is bounded: ``MAX_VALUES`` values in all, no
    alias inside itself.
    """

    def __init__(self, smap: SourceMap):
        self.smap = smap
        self.constructor = yaml.SafeLoader("")  # scalar resolution only
        self.count = 0
        self.active: set[int] = set()  # ids of the collections being built (recursive aliases)

    def build(self, node: yaml.Node, path: PathKey) -> Any:
        self.count += 1
        if self.count > MAX_VALUES:
            raise _at(self.smap.file, node, f"the spec expands to more than {MAX_VALUES} values "
                      "(aliases that repeat aliases?); treespec reads specs up to that size", path)
        if id(node) in self.active:
            raise _at(self.smap.file, node, "a YAML alias refers to a collection that contains "
                      "it (a recursive alias)", path)
        self.smap.positions[path] = _mark(node)
        if isinstance(node, yaml.MappingNode | yaml.SequenceNode):
            self.active.add(id(node))
            try:
                if isinstance(node, yaml.MappingNode):
                    return self._mapping(node, path)
                return [self.build(v, (*path, i)) for i, v in enumerate(node.value)]
            finally:
                self.active.discard(id(node))
        return self._scalar(node, path)

    def _scalar(self, node: yaml.Node, path: PathKey) -> Any:
        """A scalar as str, int, float, bool or None: what JSON holds and the schema reads.
        A date is kept as the text it was written as; other types are refused."""
        tag = node.tag.rsplit(":", 1)[-1] if node.tag.startswith(_YAML_TAG) else node.tag
        if tag == "timestamp":
            return str(node.value)
        if tag not in _SCALARS:
            raise _at(self.smap.file, node, f"the YAML type {printable(node.tag)[:60]!r} is "
                      "not used in a spec; values are strings, numbers, booleans and null",
                      path)
        try:
            return self.constructor.construct_object(node)
        except (ValueError, TypeError, OverflowError, yaml.YAMLError):
            raise _at(self.smap.file, node, f"{printable(node.value)[:60]!r} is not a valid "
                      f"!!{tag}", path) from None

    def _mapping(self, node: yaml.MappingNode, path: PathKey) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for knode, vnode in node.value:
            key = self._key(knode, path)
            if key in out:
                raise _at(self.smap.file, knode, "duplicate key", (*path, key))
            self.smap.key_positions[path + (key,)] = _mark(knode)
            out[key] = self.build(vnode, (*path, key))
        return out

    def _key(self, knode: yaml.Node, path: PathKey) -> str:
        file = self.smap.file
        if knode.tag == "tag:yaml.org,2002:merge":
            raise _at(file, knode, "YAML merge keys ('<<') are not supported; write the fields "
                      "out (an alias of a whole value, '*name', works)", path)
        if not isinstance(knode, yaml.ScalarNode):
            raise _at(file, knode, "mapping keys must be plain names, not lists or mappings", path)
        key = self._scalar(knode, path)
        if isinstance(key, bool):
            raise _at(file, knode, f"the key '{knode.value}' reads as the boolean {key} in YAML; "
                      f"quote it ('{knode.value}': ...) to use it as a name", path)
        if not isinstance(key, str | int | float):
            raise _at(file, knode, "mapping keys must be plain names", path)
        return str(key)


# libyaml's parser when PyYAML was built with it (about 15x faster; the same events, nodes
# and marks), else PyYAML's own
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _check_events(text: str, file: str) -> None:
    """Refuse nesting deeper than ``MAX_DEPTH`` before composing (PyYAML's composer recurses)."""
    depth = 0
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise _at(file, event, f"the spec nests deeper than {MAX_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def load_yaml(text: str, file: str) -> tuple[Any, SourceMap]:
    """Parse YAML ``text`` (safe tags only) and record each value's position."""
    smap = SourceMap(file)
    if len(text) > MAX_BYTES:
        raise SpecError(Issue(Location(file, 1, 1), "", f"the spec is {len(text)} characters "
                              f"long; treespec reads specs up to {MAX_BYTES}"))
    try:
        text.encode("utf-8")  # libyaml reads UTF-8: a lone surrogate cannot be given to it
    except UnicodeEncodeError as exc:
        line = text.count("\n", 0, exc.start) + 1
        col = exc.start - text.rfind("\n", 0, exc.start)
        raise SpecError(Issue(Location(file, line, col), "", "a character that is not text "
                              f"(the lone surrogate {ascii(text[exc.start])})")) from None
    try:
        _check_events(text, file)
        node = yaml.compose(text, Loader=_LOADER)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        msg = f"YAML syntax error: {exc.problem or exc.context}"
        if "maximum nesting depth" in str(exc.problem):  # libyaml's own bound, above ours
            msg = f"the spec nests deeper than {MAX_DEPTH} levels"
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


def decode_text(raw: bytes, file: str) -> str:
    """UTF-8 text of a spec; any other encoding is an error at the first bad byte."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")) or (len(raw) > 1 and b"\x00" in raw[:2]):
        raise SpecError(Issue(Location(file, 1, 1), "", "the file looks like UTF-16; treespec "
                              "reads UTF-8 specs (re-save it as UTF-8)"))
    if len(raw) > MAX_BYTES:
        raise SpecError(Issue(Location(file, 1, 1), "", f"the spec is {len(raw)} bytes long; "
                              f"treespec reads specs up to {MAX_BYTES}"))
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        before = raw[:exc.start]
        line = before.count(b"\n") + 1
        col = len(before[before.rfind(b"\n") + 1:].decode("utf-8", "replace")) + 1
        raise SpecError(Issue(Location(file, line, col), "", f"byte 0x{raw[exc.start]:02x} is "
                              "not UTF-8; treespec reads UTF-8 specs")) from None


def read_text(path: str | Path) -> str:
    """A spec file's text, decoded as UTF-8 (located error otherwise); a regular file of
    at most MAX_BYTES (:mod:`treespec.files`)."""
    try:
        raw = read_regular(path, MAX_BYTES, "spec", TreespecError)
    except TreespecError as exc:
        raise SpecError(Issue(Location(printable(path)), "", str(exc).split(": ", 1)[-1])) \
            from None
    return decode_text(raw, str(path))


def read_yaml(path: str | Path) -> tuple[Any, SourceMap]:
    return load_yaml(read_text(path), str(Path(path)))


INCLUDABLE = ("bodies", "scene")
MAX_INCLUDES = 16


def _include_path(base_dir: Path, name: str, smap: SourceMap, i: int) -> Path:
    """An included file's path: inside the spec's folder (after symbolic links), and there."""
    try:
        base = base_dir.resolve()
        path = (base / name).resolve()
        inside = path.is_relative_to(base) and path != base
        exists = path.exists()
    except (OSError, ValueError):  # a NUL or a surrogate in the name, a loop of links
        inside = exists = False
    if not inside:
        raise SpecError(smap.issue(("include", i), f"'{printable(name)}' is outside the "
                                   "spec's folder; included files lie beside the spec or "
                                   "below it"))
    if not exists:
        raise SpecError(smap.issue(("include", i), f"included file not found: "
                                   f"{printable(base_dir / name)}"))
    return path


def merge_includes(data: Any, smap: SourceMap, base_dir: Path) -> bool:
    """Merge the files a spec's ``include:`` names (``bodies`` and ``scene`` sections, e.g.
    from ``treespec spheres``) into ``data``, keeping each value's file and position.
    Returns whether anything was included. Included files may not include others."""
    if not isinstance(data, dict) or "include" not in data:
        return False
    names = data.pop("include")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names) or \
            len(names) > MAX_INCLUDES:
        raise SpecError(smap.issue(("include",), f"a list of at most {MAX_INCLUDES} "
                                   "file names, relative to the spec"))
    for i, name in enumerate(names):
        path = _include_path(base_dir, name, smap, i)
        sub, ssmap = load_yaml(read_text(path), str(path))
        if not isinstance(sub, dict) or set(sub) - set(INCLUDABLE):
            extra = sorted(set(sub) - set(INCLUDABLE)) if isinstance(sub, dict) else sub
            raise SpecError(ssmap.issue((), "an included file holds only "
                                        f"{' and '.join(INCLUDABLE)} sections; found "
                                        f"{extra!r:.60}"))
        for section, entries in sub.items():
            if not isinstance(entries, dict):
                raise SpecError(ssmap.issue((section,), f"'{section}' must be a mapping of names"))
            if section not in data:  # the section comes from the included file alone
                smap.positions[(section,)] = ssmap.positions[(section,)]
                smap.files[(section,)] = str(path)
            target = data.setdefault(section, {})
            if not isinstance(target, dict):
                raise SpecError(smap.issue((section,), f"'{section}' must be a mapping of names"))
            for key, value in entries.items():
                if key in target:
                    raise SpecError(ssmap.issue((section, key), f"'{key}' is already in the "
                                                f"spec's {section}", at_key=True))
                target[key] = value
                smap.files[(section, key)] = str(path)
                for p, pos in ssmap.positions.items():
                    if p[:2] == (section, key):
                        smap.positions[p] = pos
                for p, pos in ssmap.key_positions.items():
                    if p[:2] == (section, key):
                        smap.key_positions[p] = pos
    return True
