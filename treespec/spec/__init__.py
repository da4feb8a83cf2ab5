"""The spec: YAML text -> validated :class:`Spec` with its :class:`SourceMap`."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import Issue, SpecError, did_you_mean
from .models import SPEC_VERSION, Spec
from .source import SourceMap, dotted, load_yaml, merge_includes, read_text

__all__ = [
    "LoadedSpec", "SourceMap", "Spec", "dotted", "load_spec", "load_spec_text", "parse_spec",
    "schema_json", "without_learned",
]


@dataclass(frozen=True)
class LoadedSpec:
    """A validated spec, where it came from, and a hash of its content."""

    spec: Spec
    source: SourceMap
    base_dir: Path
    sha256: str
    text: str = ""  # the spec's text (a saved policy keeps it)


def _members(t: Any) -> list[tuple[Any, str | None]]:
    """The members of a union type with their tags (a ``type`` literal or a Tag)."""
    import types
    import typing

    from pydantic import BaseModel, Tag

    out = []
    for arg in typing.get_args(t):
        tag = None
        if typing.get_origin(arg) is typing.Annotated:
            tag = next((m.tag for m in arg.__metadata__ if isinstance(m, Tag)), None)
            arg = typing.get_args(arg)[0]
        if isinstance(arg, type) and issubclass(arg, BaseModel) and "type" in arg.model_fields:
            literal = typing.get_args(arg.model_fields["type"].annotation)
            tag = tag or (str(literal[0]) if literal else None)
        if arg is not type(None) and not isinstance(arg, types.NoneType):
            out.append((arg, tag))
    return out


def _step(t: Any, part: Any) -> Any:
    """The type found at ``part`` (a field, a key, an index or a union's tag) of ``t``."""
    import types
    import typing

    from pydantic import BaseModel

    origin = typing.get_origin(t)
    if origin is typing.Annotated:
        return _step(typing.get_args(t)[0], part)
    if isinstance(t, type) and issubclass(t, BaseModel):
        field = t.model_fields.get(part) if isinstance(part, str) else None
        return None if field is None else field.annotation
    if origin is dict:
        return typing.get_args(t)[1]
    if origin in (list, tuple):
        return typing.get_args(t)[0]
    if origin in (typing.Union, types.UnionType):
        members = _members(t)
        tagged = [m for m, tag in members if tag is not None and tag == part]
        if tagged:
            return tagged[0]
        for member, _ in members:
            found = _step(member, part)
            if found is not None:
                return found
    return None


def known_fields(loc: tuple) -> list[str]:
    """The field names a spec allows where ``loc`` (pydantic's location of an unknown
    field) ends; [] where that is not one model."""
    from pydantic import BaseModel

    t: Any = Spec
    for part in loc[:-1]:
        t = _step(t, part)
        if t is None:
            return []
    while True:  # a union member or an Annotated wrapper around the model itself
        import typing

        if typing.get_origin(t) is typing.Annotated:
            t = typing.get_args(t)[0]
            continue
        break
    if isinstance(t, type) and issubclass(t, BaseModel):
        return list(t.model_fields)
    return []


def _pydantic_issues(exc: ValidationError, smap: SourceMap) -> list[Issue]:
    issues = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        if len(loc) > 2 and loc[0] == "robot" and loc[1] in ("urdf", "point"):
            loc = (loc[0], *loc[2:])  # the robot union's tag, not a key ('urdf' is one too)
        err["loc"] = loc
        path = smap.resolve(loc)
        msg, at_key = err["msg"], err["type"] == "extra_forbidden"
        if err["type"] == "extra_forbidden":
            name, fields = str(err["loc"][-1]), known_fields(tuple(err["loc"]))
            msg = f"unknown field '{name}'" + (did_you_mean(name, fields) if fields else "")
            path = (*path, err["loc"][-1]) if err["loc"][-1] not in path[-1:] else path
        elif err["type"] == "missing":
            msg = f"missing required field '{err['loc'][-1]}'"
        elif err["type"] == "union_tag_invalid":
            ctx = err["ctx"]
            tags = [t.strip(" '") for t in str(ctx["expected_tags"]).split(",")]
            path = (*path, ctx["discriminator"].strip("'"))
            msg = f"unknown type '{ctx['tag']}'" + did_you_mean(str(ctx["tag"]), tags)
        elif err["type"] == "union_tag_not_found":
            msg = "missing required field 'type'"
        elif "input" in err and not isinstance(err["input"], dict | list):
            msg = f"{msg}, found {_short(err['input'])}"
        issues.append(smap.issue(path, msg, at_key))
    # a value that may be a number, a "$name" or a pose goal fails every way; where the number
    # branch names a deeper place (the list item that is NaN), its message is the one to show
    deeper = [i.path for i in issues]
    other_branch = ("Input should be a valid string", "Input should be a valid dictionary",
                    "Input should be a valid number")
    issues = [i for i in issues if not (i.message.startswith(other_branch)
                                        and any(p.startswith(i.path) and p != i.path
                                                for p in deeper))]
    # one issue per location and message, in file order
    unique = {(i.location.line, i.location.column, i.path, i.message): i for i in issues}
    return [unique[k] for k in sorted(unique)]


def _short(value: Any, limit: int = 80) -> str:
    """A value as it reads in a message, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def parse_spec(data: Any, smap: SourceMap, base_dir: Path, text: str = "") -> LoadedSpec:
    """Validate YAML data against the models; raise :class:`SpecError` with locations."""
    if not isinstance(data, dict):
        raise SpecError(smap.issue((), "a spec is a mapping with 'treespec', 'name', 'robot', ..."))
    version = data.get("treespec")
    if version is None:
        raise SpecError(smap.issue((), "missing 'treespec: 1' (the format version)"))
    if version != SPEC_VERSION or isinstance(version, bool):
        raise SpecError(smap.issue(("treespec",), f"unknown format version {version!r}; "
                                   f"this treespec reads version {SPEC_VERSION}"))
    if merge_includes(data, smap, base_dir):  # a saved spec must not depend on other files
        # (in the order of the file: the parameters' and leaves' order is their layout)
        text = json.dumps(data, indent=1)
    try:
        spec = Spec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_pydantic_issues(exc, smap)) from None
    text = text or json.dumps(data, indent=1)  # JSON is YAML too
    digest = hashlib.sha256(text.encode()).hexdigest()
    return LoadedSpec(spec, smap, base_dir, digest, text)


def without_learned(loaded: LoadedSpec) -> LoadedSpec:
    """The spec without its learned leaves and its training settings (the hand-designed
    default); its text is the edited spec as JSON."""
    data, smap = load_yaml(loaded.text, loaded.source.file)
    merge_includes(data, smap, loaded.base_dir)
    leaves = data.get("leaves") or {}
    data["leaves"] = {n: v for n, v in leaves.items()
                      if not (isinstance(v, dict) and v.get("type") == "learned")}
    if not data["leaves"]:
        raise SpecError(smap.issue(("leaves",), "every leaf is learned; there is no "
                                   "hand-designed default"))
    data.pop("train", None)
    return parse_spec(data, smap, loaded.base_dir, json.dumps(data, indent=1))


def load_spec(path: str | Path) -> LoadedSpec:
    """Read and validate one spec file."""
    path = Path(path)
    text = read_text(path)
    data, smap = load_yaml(text, str(path))
    return parse_spec(data, smap, path.resolve().parent, text)


def load_spec_text(text: str, file: str = "<string>", base_dir: str | Path = ".") -> LoadedSpec:
    data, smap = load_yaml(text, file)
    return parse_spec(data, smap, Path(base_dir).resolve(), text)


def schema_json() -> str:
    """The JSON schema of the format, as written to schemas/treespec.schema.json."""
    schema = Spec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = "https://treespec.dev/schemas/treespec.schema.json"
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"
