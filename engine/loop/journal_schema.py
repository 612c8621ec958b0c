"""What each journal record holds, checked as it is read: every field a record kind needs, of its
type, every number finite. A check names the first field that is not (``outcome.interval.end: is
'x', must be a finite number``), so a damaged record is a located refusal, never a traceback later.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from engine.actions.roles import Role

Check = Callable[[str, Any], "str | None"]  # (where, value) -> None, or what is wrong there


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _value(right: str, ok: Callable[[Any], bool]) -> Check:
    def check(where: str, value: Any) -> str | None:
        return None if ok(value) else f"{where}: is {_shown(value)}, must be {right}"
    return check


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


_NUMBER = _value("a finite number", _is_number)
_INTEGER = _value("an integer", lambda v: isinstance(v, int) and not isinstance(v, bool))
_TEXT = _value("a string", lambda v: isinstance(v, str))
_FLAG = _value("true or false", lambda v: isinstance(v, bool))
_OBJECT = _value("an object", lambda v: isinstance(v, dict))
_ROLE = _value(f"one of {', '.join(r.value for r in Role)}", lambda v: v in {r.value for r in Role})


def _optional(check: Check) -> Check:
    def optional(where: str, value: Any) -> str | None:
        return None if value is None else check(where, value)
    return optional


def _list_of(item: Check, length: int | None = None) -> Check:
    def list_of(where: str, value: Any) -> str | None:
        if not isinstance(value, list) or (length is not None and len(value) != length):
            return f"{where}: is {_shown(value)}, must be a list{'' if length is None else f' of {length}'}"
        return next((wrong for i, v in enumerate(value) if (wrong := item(f"{where}[{i}]", v))), None)
    return list_of


def _fields(fields: Mapping[str, Check]) -> Check:
    def record(where: str, value: Any) -> str | None:
        if not isinstance(value, dict):
            return f"{where}: is {_shown(value)}, must be an object"
        for name, check in fields.items():
            if name not in value and check(name, None) is not None:
                return f"{where}.{name}: missing"
            wrong = check(f"{where}.{name}", value.get(name))
            if wrong:
                return wrong
        return None
    return record


_TEXT_OR_NULL = _optional(_TEXT)
_POINT = _list_of(_NUMBER, 3)
_PART = _fields({"id": _TEXT, "label": _TEXT, "position": _POINT, "polygon": _list_of(_list_of(_NUMBER, 2)),
                 "orientation": _list_of(_NUMBER), "confidence": _NUMBER, "sequence": _optional(_INTEGER),
                 "state": _TEXT_OR_NULL})
_INTERVAL = _fields({"arm": _TEXT, "action": _TEXT, "template": _TEXT, "capability": _TEXT, "part": _TEXT_OR_NULL,
                     "category": _TEXT, "start": _NUMBER, "end": _NUMBER, "outcome": _TEXT, "attempt": _INTEGER,
                     "role": _ROLE, "from_side": _TEXT_OR_NULL, "to_side": _TEXT_OR_NULL, "held": _TEXT_OR_NULL,
                     "held_template": _TEXT_OR_NULL, "tool": _TEXT_OR_NULL, "stopped_at": _optional(_POINT)})
_AT = {"t": _NUMBER}
_KEPT = _fields({"file": _value("a file name in frames/", lambda v: isinstance(v, str) and v.endswith(".jpg")
                                and "/" not in v and "\\" not in v and not v.startswith(".")),
                 "kind": _value("one of rgb, depth, micro", lambda v: v in ("rgb", "depth", "micro")),
                 "view": _INTEGER})


def _step(where: str, value: Any) -> str | None:
    """A step's time: ``[primitive, seconds]``."""
    if not isinstance(value, list) or len(value) != 2:
        return f"{where}: is {_shown(value)}, must be a list of 2 (primitive, seconds)"
    return _TEXT(f"{where}[0]", value[0]) or _NUMBER(f"{where}[1]", value[1])


RECORDS: Mapping[str, Check] = {
    "run": _fields({"version": _INTEGER, "config": _OBJECT, "side": _TEXT_OR_NULL}),
    "session": _fields({"offset": _NUMBER, "resumed": _FLAG, "interrupted": _list_of(_TEXT)}),
    "intent": _fields({"arm": _TEXT, "action": _TEXT, "part": _TEXT_OR_NULL, "template": _TEXT, **_AT}),
    "outcome": _fields({"arm": _TEXT, "action": _TEXT, "part": _TEXT_OR_NULL, "success": _FLAG,
                        "reason": _TEXT_OR_NULL, "detail": _TEXT_OR_NULL, "bin": _TEXT_OR_NULL,
                        "interval": _INTERVAL, "at": _optional(_POINT),
                        "steps": _optional(_list_of(_step)), "frames": _optional(_INTEGER), **_AT}),
    "holding": _fields({"interval": _INTERVAL, **_AT}),
    "removed": _fields({"part": _TEXT, **_AT}),
    "scan": _fields({"start": _NUMBER, "end": _NUMBER, **_AT}),
    "frames": _fields({"scan": _optional(_INTEGER), "action": _TEXT_OR_NULL, "files": _list_of(_KEPT),
                       "skipped": _INTEGER, "simulated": _FLAG, **_AT}),
    "turned": _fields({"side": _TEXT, **_AT}),
    "seen": _fields({"parts": _list_of(_PART), **_AT}),
    "reopened": _fields({"part": _TEXT, "why": _TEXT, **_AT}),
    "vanished": _fields({"part": _TEXT, **_AT}),
    "recovered": _fields({"part": _TEXT, "how": _TEXT, **_AT}),
    "cut": _fields({"line": _INTEGER, "bytes": _INTEGER}),
    "end": _fields({"result": _OBJECT}),
}
_CONFIG = _fields({"pack": _TEXT, "cell": _TEXT, "device": _TEXT, "seed": _INTEGER, "executor": _TEXT,
                   "faults": _list_of(_TEXT), "gui": _FLAG, "scanner": _TEXT})


def wrong_record(record: Mapping[str, Any]) -> str | None:
    """What is wrong with one journal record (its kind unknown, a field missing or of a wrong type
    or not finite), or None for a right one."""
    kind = record.get("kind")
    if not isinstance(kind, str) or kind not in RECORDS:
        return f"kind: is {_shown(kind)}, must be one of {', '.join(RECORDS)}"
    return RECORDS[kind](kind, record)


def wrong_config(config: Mapping[str, Any]) -> str | None:
    """The first field of a run's config that a resume needs and that is missing or wrong, or None."""
    return _CONFIG("config", config)
