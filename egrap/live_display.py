"""The live terminal display of a teardown (rich): each arm's current action and the layer of its
part, the layer being worked on, the side up, the parts left (seen, not yet removed), the elapsed
sim time and the latest progress lines. A RunListener that only shows: the journal and the log
are written by others, the same with or without it."""
from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from engine.actions.factory import Action
from engine.cell.loader import load_cell
from engine.loop.journal import JournalState
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.records import Outcome
from engine.scene.model import PartInstance
from engine.scene.sides import sides_in_order

RECENT_LINES = 8
REFRESH_PER_S = 4  # redraws a wall second (and the last state on exit)


@dataclass
class _Arm:
    action: str = ""   # running now ("" when idle)
    layer: str = ""    # of the running action's part
    since: float = 0.0  # sim s (with the offset) it started
    last: str = ""     # how the arm's last action ended


class LiveDisplay(RunListener):
    """Redrawn ``REFRESH_PER_S`` times a wall second by rich's refresh thread (the run's events
    and the drawing take turns on a lock); use as a context (``with display:``) around the run,
    and pass ``line`` as the progress lines' echo."""

    def __init__(self, pack: Pack, arms: Iterable[str], title: str, *, offset: float = 0.0, side: str = "",
                 seen_before: Iterable[str] = (), removed_before: Iterable[str] = (), simulated: bool,
                 console: Console | None = None, recent: int = RECENT_LINES):
        self.pack, self.title, self.offset, self.side = pack, title, offset, side
        self.kind = "simulated" if simulated else "measured"
        self.arms = {arm: _Arm() for arm in arms}
        self.removed_ids = set(removed_before)
        self.seen_ids = set(seen_before)
        self.left = self.seen_ids - self.removed_ids  # seen, not yet removed
        self.layer = ""
        self.now = offset
        self.lines: deque[str] = deque(maxlen=recent)
        self.console = console or Console(stderr=True)
        self._lock = threading.Lock()
        self._live = Live(get_renderable=self.render, console=self.console, refresh_per_second=REFRESH_PER_S,
                          redirect_stdout=False, redirect_stderr=True)

    # -- the display -----------------------------------------------------------------------------
    def render(self) -> Group:
        """What the display shows now."""
        with self._lock:
            head = Text(f"{self.title} ({self.kind})", style="bold")
            state = Text(f"layer {self.layer or '-'}   side {self.side or '-'} up   parts left {len(self.left)} "
                         f"of {len(self.seen_ids)} seen   {self.now:.1f} s sim elapsed")
            arms = Table(box=None, pad_edge=False, header_style="bold")
            for column in ("arm", "now", "layer", "since (s sim)", "last"):
                arms.add_column(column)
            for name, arm in self.arms.items():
                arms.add_row(name, arm.action or "idle", arm.layer, f"{arm.since:.1f}" if arm.action else "",
                             arm.last)
            recent = Panel(Text("\n".join(self.lines), no_wrap=True, overflow="ellipsis"), title="recent",
                           title_align="left", border_style="dim")
        return Group(head, state, arms, recent)

    def __enter__(self) -> LiveDisplay:
        self._live.start(refresh=True)
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._live.stop()  # draws the last state

    def _at(self, at: float) -> None:
        self.now = max(self.now, at + self.offset)

    def line(self, text: str) -> None:
        """A progress line, shown among the recent ones."""
        with self._lock:
            self.lines.append(text)

    # -- RunListener -----------------------------------------------------------------------------
    def started(self, arm: str, action: Action, at: float) -> None:
        label = self.pack.labels.get(action.label or "")
        layer = label.layer if label is not None else "turning over" if action.turn is not None else ""
        with self._lock:
            self.layer = layer or self.layer
            self.arms[arm] = _Arm(action.id, layer, at + self.offset, self.arms.get(arm, _Arm()).last)
            self._at(at)

    def finished(self, action: Action, outcome: Outcome) -> None:
        last = f"{action.id} ok" if outcome.success else f"{action.id} FAILED {outcome.reason.value}"  # type: ignore[union-attr]
        with self._lock:
            self.arms[outcome.arm] = _Arm(last=last)
            self._at(outcome.finished_at)

    def removed(self, part_id: str, at: float) -> None:
        with self._lock:
            self.removed_ids.add(part_id)
            self.left.discard(part_id)
            self._at(at)

    def turned(self, side: str, at: float) -> None:
        with self._lock:
            self.side = side
            self._at(at)

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        with self._lock:
            self.seen_ids.update(p.id for p in parts)
            self.left.update(p.id for p in parts if p.id not in self.removed_ids)
            self._at(at)

    def reopened(self, part_id: str, why: str, at: float) -> None:
        with self._lock:
            self.removed_ids.discard(part_id)
            self.left.add(part_id)
            self._at(at)

    def vanished(self, part_id: str, at: float) -> None:
        with self._lock:
            self.seen_ids.discard(part_id)
            self.left.discard(part_id)
            self._at(at)


def display_for(config: dict[str, Any], state: JournalState | None, console: Console | None = None) -> LiveDisplay:
    """The live display of the run ``config`` names (every teardown executor is a simulation), on
    ``console`` (default: stderr), carrying on from a resumed run's ``state``."""
    pack, cell = load_pack(config["pack"]), load_cell(config["cell"])
    title = f"egrap teardown: {pack.name}, {config['device']}, seed {config['seed']}, executor {config['executor']}"
    side = (state.side if state else None) or sides_in_order(pack)[0]
    if state is None:
        return LiveDisplay(pack, list(cell.arms), title, side=side, simulated=True, console=console)
    return LiveDisplay(pack, list(cell.arms), title, offset=state.offset, side=side, seen_before=state.seen,
                       removed_before=state.removed, simulated=True, console=console)
