"""The timeline of a run: every interval an arm spent on an action, saved as timeline.json."""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

from engine.actions import HOLD_TEMPLATE, RELEASE_TEMPLATE, Action
from engine.atomic_file import write_text_atomic


def action_category(action: Action) -> str:
    """unscrew, remove, drop, reorient or hold, read off the primitives (never the names)."""
    primitives = {s.primitive for s in action.steps}
    if action.template in (HOLD_TEMPLATE, RELEASE_TEMPLATE):
        return "hold"
    if "flip" in primitives:
        return "reorient"
    if "rotate" in primitives:
        return "unscrew"
    if "pick" in primitives or "lift" in primitives:
        return "remove"
    if any(s.primitive == "place" and s.bin for s in action.steps):
        return "drop"
    return "other"


@dataclass(frozen=True, slots=True)
class Interval:
    arm: str
    action: str
    template: str
    capability: str
    part: str | None
    category: str
    start: float
    end: float
    outcome: str  # "success" or a failure reason
    attempt: int = 0

    @property
    def duration(self) -> float:
        return self.end - self.start


def save_timeline(path: Path, intervals: Iterable[Interval], meta: dict[str, Any]) -> None:
    """Write ``{"meta": ..., "intervals": [...]}``; meta says what produced it (simulated or not)."""
    data = {"meta": meta, "intervals": [asdict(i) for i in sorted(intervals, key=lambda i: (i.start, i.arm))]}
    write_text_atomic(path, json.dumps(data, indent=2))
