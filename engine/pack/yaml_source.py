"""Safe YAML loading that remembers where every value came from.

The loader builds plain Python data straight from PyYAML's event stream, so it
never constructs arbitrary objects, and it records the line and column of every
key and value under its JSON path.  It refuses, quickly and with a located
message, the inputs that hurt parsers: oversized files, deep nesting, alias
bombs, duplicate keys and non-data tags.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from engine.errors import InvalidInputError, Problem
from engine.suggest import NAME_MAX_LENGTH

JsonPath = tuple[str | int, ...]

_PLAIN_TAGS = {
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:str",
}
_STR = "tag:yaml.org,2002:str"
_TIMESTAMP = "tag:yaml.org,2002:timestamp"
_MERGE = "tag:yaml.org,2002:merge"
_SEQ = "tag:yaml.org,2002:seq"
_MAP = "tag:yaml.org,2002:map"

# YAML 1.1 wants a dot in a float; JSON (and Python's json, which writes 1e-05) does not.
_EXPONENT_NUMBER = re.compile(r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+")
# What YAML accepts as text (its "printable" set); anything else is refused before parsing.
_NOT_PRINTABLE = re.compile("[^\t\n\r\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
_MAX_CHARACTER_PROBLEMS = 10
# A plain or quoted key longer than the 1,024 characters YAML reads as a simple key.
_LONG_KEY = re.compile(r"""("[^"\n]{1023,}"|'[^'\n]{1023,}'"""  # a quoted key
                       r"""|[^\s:,{}\[\]'"#?-][^\n:,{}\[\]]{1024,}?)"""  # or a plain one
                       r"""[ \t]*:(?=[ \t]|$)""")
_YAML_KEY_LIMIT = 1024

try:  # libyaml is much faster and reports the same marks
    _Loader: Any = yaml.CSafeLoader
except AttributeError:  # pragma: no cover - depends on the PyYAML build
    _Loader = yaml.SafeLoader


@dataclass(frozen=True, slots=True)
class Limits:
    """What a single input file may cost to read."""

    max_bytes: int = 1_000_000
    max_depth: int = 64
    max_values: int = 200_000


PACK_LIMITS = Limits()
SCENE_LIMITS = Limits(max_bytes=64_000_000, max_values=20_000_000)


def format_path(path: JsonPath) -> str:
    """``("rules", 2, "relation")`` -> ``rules[2].relation``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.isidentifier():
            out += f".{part}" if out else part
        else:
            out += f'["{part}"]'
    return out


@dataclass(frozen=True)
class Document:
    """Plain data read from one file, with the location of every key and value."""

    file: str
    data: Any
    value_marks: dict[JsonPath, tuple[int, int]] = field(repr=False)
    key_marks: dict[JsonPath, tuple[int, int]] = field(repr=False)

    def locate(self, path: JsonPath, *, key: bool = False) -> tuple[int, int]:
        """Line and column (1-based) of ``path``, or of its nearest located ancestor."""
        marks = self.key_marks if key else self.value_marks
        probe = tuple(path)
        while probe:
            if probe in marks:
                return marks[probe]
            if not key and probe in self.key_marks:
                return self.key_marks[probe]
            probe = probe[:-1]
        return self.value_marks.get((), (1, 1))

    def problem(self, path: JsonPath, message: str, *, key: bool = False,
                severity: str = "error") -> Problem:
        """A problem saying ``message`` at ``path``, located at the value there (at its key with
        ``key=True``); ``severity``: ``error`` or ``warning``."""
        line, col = self.locate(path, key=key)
        return Problem(self.file, line, col, format_path(path), message, severity)  # type: ignore[arg-type]


class _Builder:
    """Turns a YAML event stream into plain data plus marks."""

    def __init__(self, file: str, limits: Limits):
        self.file = file
        self.limits = limits
        self.value_marks: dict[JsonPath, tuple[int, int]] = {}
        self.key_marks: dict[JsonPath, tuple[int, int]] = {}
        self.problems: list[Problem] = []
        self.anchors: dict[str, tuple[Any, int]] = {}
        self.values = 0
        self.resolver = Resolver()
        self.constructor = SafeConstructor()

    def fail(self, mark: Any, message: str, path: JsonPath = ()) -> None:
        self.problems.append(Problem(self.file, mark.line + 1, mark.column + 1,
                                     format_path(path), message))

    def count(self, n: int, mark: Any) -> None:
        self.values += n
        if self.values > self.limits.max_values:
            raise _Abort(mark, f"the document expands to more than {self.limits.max_values:,} "
                               "values (an alias bomb?); refusing to read it")

    def build(self, events: Iterator[Any]) -> Any:
        data: Any = None
        for event in events:
            if isinstance(event, (yaml.StreamStartEvent, yaml.StreamEndEvent,
                                  yaml.DocumentEndEvent)):
                continue
            if isinstance(event, yaml.DocumentStartEvent):
                if self.value_marks:
                    raise _Abort(event.start_mark, "only one YAML document per file is allowed")
                data, _ = self.node(next(events), events, (), 1)
                continue
        return data

    def node(self, event: Any, events: Iterator[Any], path: JsonPath, depth: int) -> tuple[Any, int]:
        """Build the value that starts with ``event``, reading the rest of it from ``events``; return
        it and its size in values. ``path``: where the value is in the document (its marks are kept
        by it); ``depth``: how deeply it is nested, refused past the limits' ``max_depth``."""
        if depth > self.limits.max_depth:
            raise _Abort(event.start_mark, f"nesting deeper than {self.limits.max_depth} levels; "
                                           "refusing to read further")
        mark = event.start_mark
        self.value_marks.setdefault(path, (mark.line + 1, mark.column + 1))
        if isinstance(event, yaml.AliasEvent):
            if event.anchor not in self.anchors:
                raise _Abort(mark, f"unknown alias '*{event.anchor}'")
            value, size = self.anchors[event.anchor]
            self.count(size, mark)
            return value, size
        if isinstance(event, yaml.ScalarEvent):
            value, size = self.scalar(event, path), 1
        elif isinstance(event, yaml.SequenceStartEvent):
            self.check_collection_tag(event, _SEQ, path)
            value, size = self.sequence(events, path, depth)
        elif isinstance(event, yaml.MappingStartEvent):
            self.check_collection_tag(event, _MAP, path)
            value, size = self.mapping(events, path, depth)
        else:  # pragma: no cover - the parser guarantees node events here
            raise _Abort(mark, f"unexpected YAML event {type(event).__name__}")
        self.count(1, mark)
        if event.anchor:
            self.anchors[event.anchor] = (value, size)
        return value, size

    def check_collection_tag(self, event: Any, expected: str, path: JsonPath) -> None:
        if event.tag not in (None, "!", expected):
            self.reject_tag(event, path)

    def reject_tag(self, event: Any, path: JsonPath) -> None:
        shown = event.tag.replace("tag:yaml.org,2002:", "!!")
        self.fail(event.start_mark, f"tag '{shown}' is not allowed; files hold plain data only", path)

    def scalar(self, event: Any, path: JsonPath) -> Any:
        tag = event.tag
        if tag in (None, "!"):
            tag = self.resolver.resolve(yaml.ScalarNode, event.value, event.implicit)
            if tag == _STR and not event.style and _EXPONENT_NUMBER.fullmatch(event.value):
                tag = "tag:yaml.org,2002:float"
        if tag == _TIMESTAMP:
            return event.value
        if tag not in _PLAIN_TAGS and tag != _MERGE:
            self.reject_tag(event, path)
            return event.value
        if tag == _MERGE:
            return _MergeKey()
        node = yaml.ScalarNode(tag, event.value, event.start_mark, event.end_mark, event.style)
        try:
            value = self.constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            self.fail(event.start_mark, f"cannot read scalar {event.value!r}: {exc}", path)
            return event.value
        if isinstance(value, float) and not math.isfinite(value):
            self.fail(event.start_mark, f"{event.value!r} is not a finite number", path)
        return value

    def sequence(self, events: Iterator[Any], path: JsonPath, depth: int) -> tuple[list[Any], int]:
        items: list[Any] = []
        size = 1
        for event in events:
            if isinstance(event, yaml.SequenceEndEvent):
                return items, size
            value, n = self.node(event, events, (*path, len(items)), depth + 1)
            items.append(value)
            size += n
        raise _Abort(None, "unterminated sequence")  # pragma: no cover

    def mapping(self, events: Iterator[Any], path: JsonPath, depth: int) -> tuple[dict[str, Any], int]:
        result: dict[str, Any] = {}
        explicit: dict[str, int] = {}
        merged: list[dict[str, Any]] = []
        size = 1
        for event in events:
            if isinstance(event, yaml.MappingEndEvent):
                for source in merged:
                    for k, v in source.items():
                        result.setdefault(k, v)
                return result, size
            key = self.key(event, path)
            value_event = next(events)
            if isinstance(key, _MergeKey):
                value, n = self.node(value_event, events, path, depth + 1)
                merged.extend(self.merge_sources(value, event.start_mark, path))
                size += n
                continue
            if key in explicit:
                self.fail(event.start_mark, f"duplicate key '{key}' (first defined at line "
                                            f"{explicit[key]})", (*path, key))
            else:
                explicit[key] = event.start_mark.line + 1
                self.key_marks[(*path, key)] = (event.start_mark.line + 1, event.start_mark.column + 1)
            value, n = self.node(value_event, events, (*path, key), depth + 1)
            result[key] = value
            size += n
        raise _Abort(None, "unterminated mapping")  # pragma: no cover

    def key(self, event: Any, path: JsonPath) -> Any:
        if not isinstance(event, yaml.ScalarEvent):
            raise _Abort(event.start_mark, "mapping keys must be plain scalars", path)
        if event.tag is None and event.implicit[0] and event.value == "<<":
            return _MergeKey()
        return event.value

    def merge_sources(self, value: Any, mark: Any, path: JsonPath) -> list[dict[str, Any]]:
        sources = value if isinstance(value, list) else [value]
        if not all(isinstance(s, dict) for s in sources):
            self.fail(mark, "a merge key '<<' needs a mapping or a list of mappings", path)
            return []
        return sources


class _MergeKey:
    """Marker for YAML's ``<<`` merge key."""


class _Abort(Exception):
    def __init__(self, mark: Any, message: str, path: JsonPath = ()):
        super().__init__(message)
        self.mark = mark
        self.message = message
        self.path = path


def display_path(path: Path) -> str:
    """A path as the user would like to read it: relative to the working folder when inside it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def load_document(path: Path | str, limits: Limits = PACK_LIMITS, *,
                  display_name: str | None = None) -> Document:
    """Read one YAML (or JSON) file safely; raise InvalidInputError listing every problem."""
    path = Path(path)
    name = display_name or str(path)
    size = path.stat().st_size
    if size > limits.max_bytes:
        raise InvalidInputError([Problem(name, 1, 1, "", f"file is {size / 1e6:.1f} MB; the limit "
                                         f"for this kind of file is {limits.max_bytes / 1e6:g} MB")])
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        problem = Problem(name, 1, 1, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})")
        raise InvalidInputError([problem]) from None
    return parse_document(text, name, limits)


def parse_document(text: str, name: str, limits: Limits = PACK_LIMITS) -> Document:
    """Parse YAML text; see :func:`load_document`."""
    characters = _character_problems(text, name)
    if characters:
        raise InvalidInputError(characters)
    builder = _Builder(name, limits)
    try:
        data = builder.build(iter(yaml.parse(text, Loader=_Loader)))
    except _Abort as exc:
        mark = exc.mark
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        builder.problems.append(Problem(name, line, col, format_path(exc.path), exc.message))
        raise InvalidInputError(builder.problems) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        detail = exc.problem or str(exc)
        if exc.context:
            detail = f"{exc.context}, {detail}"
        problem = _long_key_problem(text, name, exc) or Problem(name, line, col, "", f"YAML syntax error: {detail}")
        builder.problems.append(problem)
        raise InvalidInputError(builder.problems) from None
    if builder.problems:
        raise InvalidInputError(builder.problems)
    return Document(name, data, builder.value_marks, builder.key_marks)


def _character_problems(text: str, name: str) -> list[Problem]:
    """A located problem for each character YAML does not allow (control characters, ...)."""
    problems: list[Problem] = []
    for match in _NOT_PRINTABLE.finditer(text):
        if len(problems) == _MAX_CHARACTER_PROBLEMS:
            break
        start = match.start()
        line = text.count("\n", 0, start) + 1
        col = start - text.rfind("\n", 0, start)
        code = ord(match.group())
        problems.append(Problem(name, line, col, "", f"character U+{code:04X} is not allowed in a "
                                f"YAML file; remove it (in a double-quoted string write it as "
                                f"\"\\x{code:02x}\")" if code < 0x100 else
                                f"character U+{code:04X} is not allowed in a YAML file; remove it"))
    return problems


def _long_key_problem(text: str, name: str, exc: yaml.MarkedYAMLError) -> Problem | None:
    """'This key is too long' for a syntax error that is really a key over YAML's 1,024 characters."""
    lines = text.splitlines()
    for mark in (exc.context_mark, exc.problem_mark):
        if mark is None or mark.line >= len(lines):
            continue
        match = _LONG_KEY.search(lines[mark.line])
        if match:
            length = len(match.group(1).strip("\"'"))
            return Problem(name, mark.line + 1, match.start(1) + 1, "",
                           f"this key is too long: {length:,} characters (YAML reads at most "
                           f"{_YAML_KEY_LIMIT:,} as a key, and a name may have at most "
                           f"{NAME_MAX_LENGTH}); use a shorter name")
    return None
