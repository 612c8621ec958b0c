"""One exception root and the located problem record that validation collects."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

Severity = Literal["error", "warning"]


@dataclass(frozen=True, slots=True)
class Problem:
    """One thing wrong with an input file, located as precisely as we can."""

    file: str
    line: int
    col: int
    path: str
    message: str
    severity: Severity = "error"

    def format(self) -> str:
        """Render as ``file:line:col: json.path: message``."""
        where = f"{self.file}:{self.line}:{self.col}"
        prefix = "" if self.severity == "error" else "warning: "
        return f"{where}: {self.path or '$'}: {prefix}{self.message}"

    def as_dict(self) -> dict[str, object]:
        return {
            "file": self.file,
            "line": self.line,
            "col": self.col,
            "path": self.path or "$",
            "message": self.message,
            "severity": self.severity,
        }


class EgrapError(Exception):
    """Root of every error eGRAP raises on purpose."""


class UsageError(EgrapError):
    """The user asked for something that does not exist (a path, a pack name)."""


class InvalidInputError(EgrapError):
    """A file failed validation; carries every problem found, not only the first."""

    def __init__(self, problems: Iterable[Problem]):
        self.problems: tuple[Problem, ...] = tuple(problems)
        super().__init__("\n".join(p.format() for p in self.problems))


class InvalidPartError(EgrapError):
    """A part handed to the engine (by perception or a caller) lacks what the engine needs, such
    as the footprint a rule tests or a rotation; the message names the part."""


class PreconditionError(EgrapError):
    """An action was requested for a part whose predecessors are still present."""


class SafetyViolation(EgrapError):
    """The safety audit found a run that broke a rule; lists every violation, one a line."""

    SHOWN = 20

    def __init__(self, violations: Iterable[str], summary: str = ""):
        self.violations: tuple[str, ...] = tuple(violations)
        lines = list(self.violations[:self.SHOWN])
        if len(self.violations) > self.SHOWN:
            lines.append(f"... and {len(self.violations) - self.SHOWN} more")
        super().__init__(f"the safety audit failed{f' ({summary})' if summary else ''}:\n  " + "\n  ".join(lines))
