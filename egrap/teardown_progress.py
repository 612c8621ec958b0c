"""The progress lines of a teardown: one per finished action (and per scan, re-open, recovery,
turn), on stderr as the run goes and kept for the run folder's log."""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from engine.actions.factory import Action
from engine.protocols.scanner import RunListener
from engine.records import Outcome


class Progress(RunListener):
    """A line per finished action (and per re-open, recovery, turn) on stderr, kept for the log."""

    def __init__(self, offset: float = 0.0, echo: Callable[[str], None] | None = None):
        self.offset = offset
        self.lines: list[str] = []
        self.echo = echo or (lambda line: print(line, file=sys.stderr, flush=True))
        self.done = 0

    def _say(self, at: float, text: str) -> None:
        line = f"[{at + self.offset:8.1f} s sim] {text}"
        self.lines.append(line)
        self.echo(line)

    def finished(self, action: Action, outcome: Outcome) -> None:
        if outcome.success:
            result = "ok"
        else:  # a detail that starts with the reason ("stopped: ...") does not say it twice
            reason = outcome.reason.value  # type: ignore[union-attr]
            result = f"FAILED {reason}: {outcome.detail.removeprefix(reason + ': ')}"
        self._say(outcome.finished_at, f"{outcome.arm:<13} {action.id:<40} {result}")

    def removed(self, part_id: str, at: float) -> None:
        self.done += 1

    def turned(self, side: str, at: float) -> None:
        self._say(at, f"device turned over: side '{side}' up")

    def seen(self, parts: Any, at: float) -> None:
        self._say(at, f"scan: {len(parts)} new part{'s' * (len(parts) != 1)}: {', '.join(p.id for p in parts)}")

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self._say(at, f"re-opened {part_id}: {why}")

    def recovered(self, part_id: str, how: str, at: float) -> None:
        self._say(at, f"recovery: {how}")

    def vanished(self, part_id: str, at: float) -> None:
        self._say(at, f"{part_id} is no longer seen: out of the graph")
