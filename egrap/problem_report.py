"""Printing validation results for people (text) and machines (JSON)."""
from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Literal

from engine.errors import Problem

OutputFormat = Literal["text", "json"]


def summary(file: str, problems: Sequence[Problem], what: str) -> str:
    errors = sum(p.severity == "error" for p in problems)
    warnings = len(problems) - errors
    if errors:
        return f"{file}: invalid ({errors} error{'s' * (errors != 1)}, {warnings} warning{'s' * (warnings != 1)})"
    tail = f", {warnings} warning{'s' * (warnings != 1)}" if warnings else ""
    return f"{file}: valid ({what}{tail})"


def render(results: Sequence[tuple[str, Sequence[Problem], str]], fmt: OutputFormat) -> str:
    """One block per file: its problems, then a one-line verdict (text), or a JSON document."""
    if fmt == "json":
        return json.dumps([{"file": file, "valid": not any(p.severity == "error" for p in problems),
                            "problems": [p.as_dict() for p in problems]}
                           for file, problems, _ in results], indent=2)
    lines: list[str] = []
    for file, problems, what in results:
        lines.extend(p.format() for p in problems)
        lines.append(summary(file, problems, what))
    return "\n".join(lines)
