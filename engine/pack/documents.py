"""One way to read a versioned data file: read it within limits, check its version key, then its shape.

Packs, scenes, cells and pack tests all start with a version key (``egrap_pack: 1``, ...) and
have a JSON Schema under ``device_packs/schema``. The schema belongs to a version, so the shape
is only checked once the version is one this eGRAP reads.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from engine.errors import InvalidInputError, Problem
from engine.pack.schema_check import check_shape, describe_value
from engine.pack.yaml_source import PACK_LIMITS, SCENE_LIMITS, Document, Limits, load_document, parse_document


@dataclass(frozen=True, slots=True)
class DocumentKind:
    """What one kind of file starts with, which versions are read, its schema and its size limits."""

    version_key: str
    schema: str
    supported: tuple[int, ...] = (1,)
    limits: Limits = PACK_LIMITS


PACK = DocumentKind("egrap_pack", "pack.schema.json", supported=(1, 2, 3))
"""Version 1 reads as version 2 and 2 as 3 unchanged: each adds features, never changes a meaning."""
SCENE = DocumentKind("egrap_scene", "scene.schema.json", limits=SCENE_LIMITS)
CELL = DocumentKind("egrap_cell", "cell.schema.json")
PACK_TEST = DocumentKind("egrap_pack_test", "pack-test.schema.json")
DEVICE_MODEL = DocumentKind("egrap_device_model", "device-model.schema.json")
CALIBRATION = DocumentKind("egrap_calibration", "calibration.schema.json")
ARM_MODELS = DocumentKind("egrap_arm_models", "arm-models.schema.json")


def _is_version(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def has_supported_version(document: Document, kind: DocumentKind) -> bool:
    """Whether the rest of the file can be read as a version this eGRAP knows."""
    data = document.data
    return isinstance(data, dict) and _is_version(data.get(kind.version_key)) \
        and data[kind.version_key] in kind.supported


def check_version(document: Document, kind: DocumentKind) -> list[Problem]:
    """The version key must come first and be a supported version (a plain integer)."""
    data, key = document.data, kind.version_key
    wanted = ", ".join(str(v) for v in kind.supported)
    if not isinstance(data, dict):
        return [document.problem((), f"expected a mapping starting with '{key}: {kind.supported[-1]}'")]
    if key not in data:
        return [document.problem((), f"missing version key '{key}' (supported: {wanted})")]
    problems = []
    if next(iter(data)) != key:
        problems.append(document.problem((key,), f"the version key '{key}' must be the first key", key=True))
    value = data[key]
    if not _is_version(value):
        problems.append(document.problem((key,), f"the version must be a whole number such as "
                                                 f"{kind.supported[0]}; got {describe_value(value)}"))
    elif value not in kind.supported:
        versions = (f"versions {', '.join(str(v) for v in kind.supported[:-1])} and {kind.supported[-1]}"
                    if len(kind.supported) > 1 else f"version {wanted}")
        problems.append(document.problem((key,), f"unsupported version {value}; this eGRAP reads {versions}"))
    return problems


def check_document(document: Document, kind: DocumentKind) -> list[Problem]:
    """Version problems, then (for a readable version) every shape problem."""
    problems = check_version(document, kind)
    if has_supported_version(document, kind):
        problems += check_shape(document, kind.schema)
    return problems


def read_document(path: Path | str, kind: DocumentKind, *,
                  display_name: str | None = None) -> tuple[Document, list[Problem]]:
    """The file's data and its version and shape problems; InvalidInputError if it cannot be read."""
    document = load_document(path, kind.limits, display_name=display_name)
    return document, check_document(document, kind)


def load_checked(path: Path | str, kind: DocumentKind, *, display_name: str | None = None) -> Document:
    """A file whose version and shape are right, or InvalidInputError with every problem."""
    document, problems = read_document(path, kind, display_name=display_name)
    if problems:
        raise InvalidInputError(problems)
    return document


def parse_checked(text: str, name: str, kind: DocumentKind) -> Document:
    """Like :func:`load_checked`, for text already in memory."""
    document = parse_document(text, name, kind.limits)
    problems = check_document(document, kind)
    if problems:
        raise InvalidInputError(problems)
    return document
