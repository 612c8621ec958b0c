"""The live terminal display of a teardown (rich): each arm's current action (or its hold) and the
layer of its part, the layer being worked on, the side up, the parts left (seen, not yet removed),
what the run does between actions (a scan, the figures written at the end, with their progress),
the elapsed sim and wall time, an estimate of the time left from the pack's nominal times
(``egrap.time_left``) and the latest progress lines. A RunListener that only shows: the journal and
the log are written by others, the same with or without it."""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from egrap.time_left import NominalTimes
from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.cell.loader import load_cell
from engine.loop.journal import JournalState
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.records import Interval, Outcome
from engine.scene.model import PartInstance
from engine.scene.sides import sides_in_order
from sim.model import load_device_model

RECENT_LINES = 8
REFRESH_PER_S = 4  # redraws a wall second (and the last state on exit)


def clock_time(seconds: float) -> str:
    """``seconds`` as people read a duration: ``42 s``, ``3:07`` (minutes), ``1:02:07`` (hours)."""
    whole = round(seconds)
    if whole < 60:
        return f"{whole} s"
    hours, rest = divmod(whole, 3600)
    return f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours else f"{rest // 60}:{rest % 60:02d}"


@dataclass
class _Arm:
    action: str = ""   # running now, or "holding <part>" ("" when idle)
    layer: str = ""    # of the running action's part
    since: float = 0.0  # sim s (with the offset) it started
    last: str = ""     # how the arm's last action ended


class LiveDisplay(RunListener):
    """Redrawn ``REFRESH_PER_S`` times a wall second by rich's refresh thread (the run's events
    and the drawing take turns on a lock); use as a context (``with display:``) around the run,
    and pass ``line`` as the progress lines' echo."""

    def __init__(self, pack: Pack, arms: Iterable[str], title: str, *, offset: float = 0.0, side: str = "",
                 seen_before: Mapping[str, str] | None = None, removed_before: Iterable[str] = (), simulated: bool,
                 nominal: NominalTimes | None = None, console: Console | None = None, recent: int = RECENT_LINES,
                 wall: Callable[[], float] = time.monotonic):
        """``seen_before`` maps the parts a resumed run saw to their labels; ``nominal`` gives the
        estimate of the time left (none without); ``wall`` is the clock of the wall time elapsed."""
        self.pack, self.title, self.offset, self.side = pack, title, offset, side
        self.kind = "simulated" if simulated else "measured"
        self.arms = {arm: _Arm() for arm in arms}
        self.removed_ids = set(removed_before)
        self.seen_labels = dict(seen_before or {})  # part id -> label
        self.left = set(self.seen_labels) - self.removed_ids  # seen, not yet removed
        self.layer = ""
        self.now = offset
        self.doing = "starting"  # what the run does between actions: a scan, the figures at the end
        self.in_scan = False
        self.nominal, self.wall = nominal, wall
        self.wall_start = wall()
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
                         f"of {len(self.seen_labels)} seen   {self.now:.1f} s sim elapsed")
            times = Text(self._times())
            doing = Text(f"now: {self.doing}" if self.doing else "now: working", style="bold" if self.doing else "")
            arms = Table(box=None, pad_edge=False, header_style="bold")
            for column in ("arm", "now", "layer", "since (s sim)", "last"):
                arms.add_column(column)
            for name, arm in self.arms.items():
                arms.add_row(name, arm.action or ("idle (scanning)" if self.in_scan else "idle"), arm.layer,
                             f"{arm.since:.1f}" if arm.action else "", arm.last)
            recent = Panel(Text("\n".join(self.lines), no_wrap=True, overflow="ellipsis"), title="recent",
                           title_align="left", border_style="dim")
        return Group(head, state, times, doing, arms, recent)

    def _times(self) -> str:
        """The wall time elapsed and the estimate of the time left (sim, and wall at this pace)."""
        wall = self.wall() - self.wall_start
        text = f"wall {clock_time(wall)} elapsed"
        if self.nominal is None:
            return text
        left = self.nominal.estimate(self.now, self.seen_labels, self.removed_ids, self.side)
        sim_session = self.now - self.offset
        wall_left = f", wall ~{clock_time(left * wall / sim_session)}" if sim_session > 0 and wall > 0 else ""
        return f"{text}   time left (estimate from the pack's nominal times): sim ~{clock_time(left)}{wall_left}"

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
            if action.role is Role.TAKE_HOLD and outcome.success:  # it holds until it lets go
                was = self.arms[outcome.arm]
                self.arms[outcome.arm] = _Arm(f"holding {action.part}", was.layer, outcome.finished_at + self.offset,
                                              last)
            else:
                self.arms[outcome.arm] = _Arm(last=last)
            self._at(outcome.finished_at)

    def held(self, interval: Interval) -> None:
        with self._lock:  # the hold ended: the let-go comes next (or nothing, on a stopped run)
            self.arms[interval.arm] = _Arm(last=f"held {interval.part} {interval.end - interval.start:.1f} s")
            self._at(interval.end)

    def scanning(self, side: str, at: float) -> None:
        with self._lock:
            self.doing, self.in_scan = f"scanning side {side}", True
            self._at(at)

    def scanned(self, side: str, start: float, end: float) -> None:
        with self._lock:
            self.doing, self.in_scan = "", False
            self._at(end)

    def writing(self, done: int, total: int, name: str) -> None:
        """The figures at the run's end: ``done`` of ``total`` written, ``name`` the one now."""
        with self._lock:
            self.doing = f"writing figures {done + 1} of {total}: {name}" if done < total else \
                f"done: {total} figures written"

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
            self.seen_labels.update((p.id, p.label) for p in parts)
            self.left.update(p.id for p in parts if p.id not in self.removed_ids)
            self._at(at)

    def reopened(self, part_id: str, why: str, at: float) -> None:
        with self._lock:
            self.removed_ids.discard(part_id)
            self.left.add(part_id)
            self._at(at)

    def vanished(self, part_id: str, at: float) -> None:
        with self._lock:
            self.seen_labels.pop(part_id, None)
            self.left.discard(part_id)
            self._at(at)


def display_for(config: dict[str, Any], state: JournalState | None, console: Console | None = None) -> LiveDisplay:
    """The live display of the run ``config`` names (every teardown executor is a simulation), on
    ``console`` (default: stderr), carrying on from a resumed run's ``state``."""
    pack, cell = load_pack(config["pack"]), load_cell(config["cell"])
    title = f"egrap teardown: {pack.name}, {config['device']}, seed {config['seed']}, executor {config['executor']}"
    side = (state.side if state else None) or sides_in_order(pack)[0]
    device = [part.label for part in load_device_model(config["device"], pack).parts.values()]
    nominal = NominalTimes.of(pack, cell, device)
    if state is None:
        return LiveDisplay(pack, list(cell.arms), title, side=side, simulated=True, nominal=nominal, console=console)
    return LiveDisplay(pack, list(cell.arms), title, offset=state.offset, side=side,
                       seen_before={part.id: part.label for part in state.seen.values()},
                       removed_before=state.removed, simulated=True, nominal=nominal, console=console)
