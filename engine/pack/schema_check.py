"""Shape validation: a Document against one of the JSON Schemas in device_packs/schema.

jsonschema's messages are rewritten into the project's located form
(``file:line:col: json.path: message``) with a suggestion for near-miss keys.
"""
from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from functools import cache
from importlib import resources
from typing import Any

import jsonschema
from jsonschema.exceptions import ValidationError, best_match
from referencing import Registry, Resource

from engine.errors import Problem
from engine.pack.yaml_source import Document, JsonPath
from engine.suggest import NAME_MAX_LENGTH, NAME_PATTERN, did_you_mean, valid_spelling

_JSON_TYPES = {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean",
               int: "an integer", float: "a number", type(None): "null"}
_EXPECTED = {"object": "a mapping", "array": "a list", "string": "a string", "number": "a number",
             "integer": "an integer", "boolean": "true or false", "null": "null"}


@cache
def load_schema(name: str) -> dict[str, Any]:
    """A bundled schema by file name, e.g. ``pack.schema.json``."""
    text = resources.files("device_packs").joinpath("schema", name).read_text(encoding="utf-8")
    return json.loads(text)


SCHEMAS = ("pack.schema.json", "scene.schema.json", "pack-test.schema.json", "cell.schema.json",
           "calibration.schema.json")


@cache
def _registry() -> Registry:
    """Every bundled schema under its $id, so schemas can refer to one another."""
    return Registry().with_resources(
        (load_schema(n)["$id"], Resource.from_contents(load_schema(n))) for n in SCHEMAS)


@cache
def _validator(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(load_schema(name), registry=_registry())


def check_shape(document: Document, schema_name: str) -> list[Problem]:
    """Every shape problem of ``document`` against the named schema, in file order."""
    problems: list[Problem] = []
    for error in _validator(schema_name).iter_errors(document.data):
        problems.extend(_describe(document, error))
    return sorted(set(problems), key=lambda p: (p.line, p.col, p.message))


def describe_value(value: Any) -> str:
    """``a string 'high'``, ``a list``: what a value is, for messages."""
    kind = _JSON_TYPES.get(type(value), type(value).__name__)
    shown = repr(value) if not isinstance(value, (dict, list, type(None))) else ""
    return f"{kind} {shown}".strip()


def _schema_of(error: ValidationError) -> Mapping[str, Any]:
    """The (sub)schema an error was raised by; jsonschema types it loosely (a bool or unset)."""
    return error.schema if isinstance(error.schema, Mapping) else {}


def _describe(document: Document, error: ValidationError) -> Iterator[Problem]:
    path: JsonPath = tuple(error.absolute_path)
    instance: Any = error.instance
    value: Any = error.validator_value
    validator = str(error.validator)
    schema = _schema_of(error)

    if validator == "additionalProperties":
        allowed = sorted(schema.get("properties", {}))
        for key in instance:
            if key not in schema.get("properties", {}):
                hint = did_you_mean(key, allowed) or f"; allowed keys: {', '.join(allowed)}"
                yield document.problem((*path, key), f"unknown key '{key}'{hint}", key=True)
        return
    if validator == "required":
        for key in value:
            if isinstance(instance, dict) and key not in instance:
                yield document.problem(path, f"missing required key '{key}'")
        return
    if "propertyNames" in error.schema_path:
        yield document.problem((*path, instance), _message(validator, value, instance, error), key=True)
        return
    if validator in ("oneOf", "anyOf"):
        yield from _describe_alternatives(document, error, path)
        return
    yield document.problem(path, _message(validator, value, instance, error))


def _describe_alternatives(document: Document, error: ValidationError, path: JsonPath) -> Iterator[Problem]:
    branches: Any = error.validator_value
    instance: Any = error.instance
    if all(set(b) == {"required"} for b in branches):
        options = [b["required"][0] for b in branches]
        present = [o for o in options if o in instance]
        quoted = " or ".join(f"'{o}'" for o in options)
        if present:
            yield document.problem(path, f"give only one of {quoted}, not {' and '.join(present)}")
        else:
            yield document.problem(path, f"needs {quoted}")
        return
    if all(b.get("type") == "array" or "$ref" in b or b.get("type") == "string" for b in branches) \
            and not isinstance(instance, (str, list)):
        yield document.problem(path, f"expected a name or a list of names, got {describe_value(instance)}")
        return
    inner = best_match(error.context)
    if inner is None:
        yield document.problem(path, error.message)
    else:
        yield from _describe(document, inner)


def _shown(text: str, limit: int = 40) -> str:
    """A string for a message, cut short when long."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."


def _message(validator: str, value: Any, instance: Any, error: ValidationError) -> str:
    if validator == "type":
        expected: list[str] = value if isinstance(value, list) else [value]
        return f"expected {' or '.join(_EXPECTED.get(t, t) for t in expected)}, got {describe_value(instance)}"
    if validator == "enum":
        options = ", ".join(repr(v) for v in value)
        hint = did_you_mean(instance, [str(v) for v in value]) if isinstance(instance, str) else ""
        return f"must be one of {options}; got {instance!r}{hint}"
    if validator == "const":
        return f"must be {value!r}; got {instance!r}"
    bounds = {"minimum": "at least", "maximum": "at most",
              "exclusiveMinimum": "greater than", "exclusiveMaximum": "less than"}
    if validator in bounds:
        return f"must be {bounds[validator]} {value}; got {instance!r}"
    if validator == "minItems":
        return f"needs at least {value} item{'s' if value != 1 else ''}; has {len(instance)}"
    if validator == "maxItems":
        return f"takes at most {value} item{'s' if value != 1 else ''}; has {len(instance)}"
    if validator == "minProperties":
        allowed = sorted(_schema_of(error).get("properties", {}))
        if allowed:
            return f"needs at least one of: {', '.join(allowed)}"
        return "must not be empty"
    if validator == "uniqueItems":
        return "has duplicate items"
    if validator == "pattern":
        if value == NAME_PATTERN:
            spelt = valid_spelling(instance)
            return (f"{_shown(instance)} is not a valid name: use lower-case letters, digits and '_', "
                    f"starting with a letter" + (f"; did you mean '{spelt}'?" if spelt else ""))
        return f"{_shown(instance)} does not match the pattern {value}"
    if validator == "maxLength":
        what = "a name" if value == NAME_MAX_LENGTH else "this text"
        return f"{_shown(instance)} is too long: {len(instance):,} characters; {what} may have at most {value}"
    return error.message
