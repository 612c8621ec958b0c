"""What ``egrap view`` shows of a run folder, read from its journal (so a run still going, killed or
resumed is shown as far as it got) and its report where its last session ended (``egrap show``'s
reader)."""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from egrap.run_lock import lock_holder
from egrap.run_show import REPORT_NAME, show_run
from egrap.view.frames import FrameSet, frame_sets
from engine.errors import EgrapError
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.pack.loader import load_pack
from engine.records import Interval

# a part's state on the page: removed, being worked on now, seen and waiting, or blocked
REMOVED, WORKING, WAITING, BLOCKED = "removed", "working", "waiting", "blocked"


@dataclass(frozen=True)
class Part:
    """One part the run saw, with its layer and its state now."""

    id: str
    label: str
    layer: str
    state: str


@dataclass(frozen=True)
class Event:
    """A turn of the run worth a line: a re-open, a recovery, a part vanished, a fault that struck."""

    kind: str
    text: str


@dataclass(frozen=True)
class RunView:
    """One run folder as the page shows it."""

    name: str
    folder: Path
    state: str                      # complete, incomplete, audit failed, interrupted, not ended
    running: str | None             # who holds the folder's lock now
    read_from: str                  # report.json, or journal.jsonl where its last session wrote no report
    report: dict[str, Any]          # report.json, or the same figures from the journal
    arms: tuple[str, ...]
    intervals: tuple[Interval, ...]
    in_flight: dict[str, str]       # arm -> the action it is doing now (an intent with no outcome yet)
    parts: tuple[Part, ...]
    events: tuple[Event, ...]
    records: int                    # whole lines in the journal: what the page has shown so far
    updated: str                    # when the journal last changed, local time
    frames: tuple[FrameSet, ...]    # the camera frames each scan and fine alignment kept, in order

    @property
    def config(self) -> dict[str, Any]:
        return dict(self.report["config"])

    @property
    def figures(self) -> list[Path]:
        """The drawings the run's end wrote (Gantt chart, layer graphs), in name order."""
        return sorted(self.folder.glob("*.png"))


def read_run(folder: Path) -> RunView:
    """The run in ``folder`` as the page shows it now: read again only where its journal, report or
    lock changed since the last look."""
    journal, report = folder / JOURNAL_NAME, folder / REPORT_NAME
    key = (str(folder.resolve()), _stamp(journal), _stamp(report), lock_holder(folder))
    if _LAST.get(key[0], (None, None))[0] != key:
        _LAST[key[0]] = (key, _read_run(folder))
    return _LAST[key[0]][1]


_LAST: dict[str, tuple[tuple[object, ...], RunView]] = {}  # folder -> what its files were, its view then


def _stamp(path: Path) -> tuple[int, int] | None:
    """A file's size and modification time (None: no such file): what says it changed."""
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_size, stat.st_mtime_ns


def _read_run(folder: Path) -> RunView:
    journal = folder / JOURNAL_NAME
    state = read_journal(journal)
    shown = show_run(folder, state)
    pack = load_pack(state.config["pack"])
    working = {_part_of(action) for action in state.in_flight.values()}
    blocked = set(shown.report.get("blocked") or {})
    parts = tuple(Part(p.id, p.label, pack.labels[p.label].layer if p.label in pack.labels else "?",
                       REMOVED if p.id in state.removed else WORKING if p.id in working
                       else BLOCKED if p.id in blocked else WAITING)
                  for p in sorted(state.seen.values(), key=lambda p: p.id))
    events = (*(Event("re-opened", f"{part}: {why}") for part, why in state.reopened),
              *(Event("recovered", f"{part}: {how}") for part, how in state.recoveries),
              *(Event("vanished", f"{part}: no longer seen") for part in state.vanished),
              *(Event("fault", f"{f['fault']} at {f['where']}") for f in shown.report.get("faults_struck") or []))
    arms = tuple(dict.fromkeys(i.arm for i in state.intervals)) or tuple(state.in_flight)
    return RunView(folder.name, folder, shown.state, shown.running, shown.read_from, shown.report, arms,
                   tuple(state.intervals),
                   dict(state.in_flight), parts, events, journal.read_bytes().count(b"\n"),
                   time.strftime("%Y-%m-%d %H:%M", time.localtime(journal.stat().st_mtime)), frame_sets(state.frames))


class NoSuchRuns(EgrapError):
    """Names asked for that are no run folder of the folder looked at."""

    def __init__(self, names: Sequence[str], runs_dir: Path):
        which = ", ".join(f"'{name}'" for name in names)
        super().__init__(f"no run folder {which} in {runs_dir} (a run folder holds {JOURNAL_NAME}; "
                         "the list of runs names those there are)")


def run_folders(runs_dir: Path, names: Sequence[str]) -> list[Path]:
    """The run folders directly under ``runs_dir`` that ``names`` name, in their order; NoSuchRuns
    naming every one that is none (a path, no folder, a folder without a journal)."""
    unknown = [name for name in names if "/" in name or "\\" in name or name in ("", ".", "..")
               or not (runs_dir / name / JOURNAL_NAME).is_file()]
    if unknown:
        raise NoSuchRuns(unknown, runs_dir)
    return [runs_dir / name for name in names]


def list_runs(runs_dir: Path) -> tuple[list[RunView], list[str]]:
    """Every run folder directly under ``runs_dir``, newest first, and a line for each folder that
    could not be read (damaged, never started: said, not hidden)."""
    runs, unread = [], []
    for folder in sorted((p for p in runs_dir.iterdir() if (p / JOURNAL_NAME).is_file()),
                         key=lambda p: (p / JOURNAL_NAME).stat().st_mtime, reverse=True):
        try:
            runs.append(read_run(folder))
        except EgrapError as exc:
            unread.append(f"{folder.name}: {exc}")
    return runs, unread


def _part_of(action: str) -> str:
    """The part an action id names (``lid_screw_1/unscrew`` -> ``lid_screw_1``)."""
    return action.split("/", 1)[0]
