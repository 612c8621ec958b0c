"""The run journal: every action's intent before it starts and its outcome after, one JSON object
per line, each line handed to the OS whole before the call returns (and, where the device outlives
the process, fsync'd: see ``Journal``), so a run killed at any point leaves a record of everything
that happened up to the last whole line.

The journal is the one file of a run folder that is appended to rather than written whole: a line
is the unit that is whole, ended by its newline. Reading it back (``read_journal``) checks every
record (``journal_schema``) and forgives a torn tail (the bytes after the last newline: the write the
crash interrupted) and nothing else; a resume cuts the tail off before it appends
(``cut_torn_tail``) and records the cut. ``JournalState`` is what a resume needs: which parts'
removals completed, which side is up, the intervals so far, every part seen, and the actions whose
intent was written with no outcome (in flight when the run died; a re-scan decides what they left).
"""
from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.loop.journal_schema import wrong_record
from engine.protocols.scanner import RunListener
from engine.records import Interval, Outcome, Resumed, Tries
from engine.scene.model import PartInstance

JOURNAL_NAME = "journal.jsonl"
REPICKED = "is picked again where it is seen now"  # what a re-scan recovery by re-picking says (the loop's how)
JOURNAL_VERSION = 1


class JournalError(EgrapError):
    """A journal that cannot be read back: not one, or damaged before its last line."""


class JournalWriteError(EgrapError):
    """A journal line that could not be written (the disk full, the file grown past a limit): the
    run stops; every line before it is whole on disk, so the run resumes once the cause is gone."""


class RecordKill(BaseException):
    """Test-only: the run's death right after a journal line is on disk (``kill_after``). A
    BaseException that no part of the run catches, so nothing after that line is recorded."""


def kill_after(line: int) -> Callable[[int], None]:
    """Test-only hook for ``Journal.after_record``: once journal line ``line`` (counted in the file,
    earlier sessions included) is on disk, raise RecordKill: the run dies there."""
    def hook(written: int) -> None:
        if written == line:
            raise RecordKill(f"killed after journal line {line} (test hook)")
    return hook


def part_record(part: PartInstance) -> dict[str, Any]:
    """A part as the journal keeps it: all a resume needs to put it back in the graph (its number in
    a documented order and its state in place only where it has them)."""
    return {"id": part.id, "label": part.label, "position": list(part.position),
            "polygon": [list(v) for v in part.footprint.vertices], "orientation": list(part.orientation),
            "confidence": part.confidence, **({"sequence": part.sequence} if part.sequence is not None else {}),
            **({"state": part.state} if part.state else {})}


def part_from_record(data: dict[str, Any]) -> PartInstance:
    polygon = data["polygon"]
    part = PartInstance.make(data["id"], data["label"], data["position"],
                             polygon=polygon if len(polygon) > 2 else None,
                             orientation=data["orientation"], confidence=data["confidence"],
                             sequence=data.get("sequence"))
    return replace(part, state=data["state"]) if data.get("state") else part


class Journal(RunListener):
    """Appends a run's events to ``path``; every line reaches the disk before the call returns
    (``durable=False``: every line is handed to the OS, which keeps it through the process being
    killed, and the file is synced once, at close: for a device that is rebuilt from the journal,
    whose world dies with the process, so what a power loss leaves on disk and the rebuilt world
    agree; and for a scratch folder). Times are the executor's clock plus ``offset`` (a resumed run goes on
    from where it stopped). ``after_record`` (test-only: ``kill_after``) is called with the line's
    number in the file after each line is on disk."""

    def __init__(self, path: Path, offset: float = 0.0, durable: bool = True,
                 after_record: Callable[[int], None] | None = None):
        self.path, self.offset, self.durable = Path(path), offset, durable
        self.after_record = after_record
        self.lines = 0  # whole lines in the file
        self._file: BinaryIO | None = None

    def open(self) -> Journal:
        if self.after_record is not None and self.path.is_file():
            self.lines = self.path.read_bytes().count(b"\n")
        # unbuffered: a line is handed to the OS whole in write(), nothing is left to fail at close
        self._file = open(self.path, "ab", buffering=0)  # noqa: SIM115 - kept open for the run
        return self

    def close(self) -> None:
        """Sync what is not synced yet (``durable=False``) and close the file."""
        if self._file is not None:
            try:
                if not self.durable:
                    os.fsync(self._file.fileno())
            finally:
                self._drop()

    def _drop(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def write(self, kind: str, **fields: Any) -> None:
        if self._file is None:
            raise EgrapError(f"journal {self.path} is not open")
        line = memoryview((json.dumps({"kind": kind, **fields}, sort_keys=True) + "\n").encode("utf-8"))
        try:
            while line:  # a write may take part of the line (the disk filling up): the rest, or its error
                line = line[self._file.write(line) or 0:]
            if self.durable:
                os.fsync(self._file.fileno())
        except OSError as exc:
            self._drop()  # no later line may follow a torn one: a resume cuts it back first
            raise JournalWriteError(f"journal {self.path}: its '{kind}' record could not be written "
                                    f"({exc.strerror or exc}); the run stops here, every arm sent its stop. "
                                    f"Every record before it is kept: free the space, then egrap teardown "
                                    f"--resume {self.path.parent}") from exc
        self.lines += 1
        if self.after_record is not None:
            self.after_record(self.lines)

    def _t(self, at: float) -> float:
        return round(at + self.offset, 6)

    def frames(self, scan: int | None, action: str | None, files: list[dict[str, Any]], skipped: int,
               simulated: bool, at: float) -> None:
        """The camera frames kept in the run folder's ``frames/`` by scan ``scan`` (numbered over every
        session) or by the fine alignment of ``action``: ``files``, each ``{file, kind, view}`` (kind:
        rgb, depth or micro); ``skipped``, how many were not kept (the folder's bound reached);
        ``simulated``: rendered; ``at``: when, on the executor's clock."""
        self.write("frames", scan=scan, action=action, files=files, skipped=skipped, simulated=simulated,
                   t=self._t(at))

    # -- RunListener -----------------------------------------------------------------------------
    def started(self, arm: str, action: Action, at: float) -> None:
        self.write("intent", arm=arm, action=action.id, part=action.part, template=action.template, t=self._t(at))

    def finished(self, action: Action, outcome: Outcome) -> None:
        interval = Interval.ran(action, outcome, self._t(outcome.started_at), self._t(outcome.finished_at))
        pose = outcome.end_pose
        self.write("outcome", arm=outcome.arm, action=action.id, part=action.part, success=outcome.success,
                   reason=None if outcome.reason is None else outcome.reason.value, detail=outcome.detail,
                   bin=_bin_of(action), interval=_interval_record(interval), t=interval.end,
                   at=None if pose is None else [float(v) for v in pose],
                   steps=[[primitive, round(seconds, 6)] for primitive, seconds in outcome.steps],
                   **({"frames": outcome.frames} if outcome.frames else {}))

    def held(self, interval: Interval) -> None:
        shifted = Interval(**{**asdict(interval), "start": self._t(interval.start), "end": self._t(interval.end)})
        self.write("holding", interval=_interval_record(shifted), t=shifted.end)

    def removed(self, part_id: str, at: float) -> None:
        self.write("removed", part=part_id, t=self._t(at))

    def scanned(self, side: str, start: float, end: float) -> None:
        self.write("scan", start=self._t(start), end=self._t(end), t=self._t(end))

    def turned(self, side: str, at: float) -> None:
        self.write("turned", side=side, t=self._t(at))

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        self.write("seen", parts=[part_record(p) for p in parts], t=self._t(at))

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self.write("reopened", part=part_id, why=why, t=self._t(at))

    def vanished(self, part_id: str, at: float) -> None:
        self.write("vanished", part=part_id, t=self._t(at))

    def recovered(self, part_id: str, how: str, at: float) -> None:
        self.write("recovered", part=part_id, how=how, t=self._t(at))


def _bin_of(action: Action) -> str | None:
    return next((s.bin for s in action.steps if s.primitive == "place" and s.bin), None)


def _interval_record(interval: Interval) -> dict[str, Any]:
    data = asdict(interval)
    data["role"] = interval.role.value
    return data


StepsKey = tuple[str, str, float]  # (arm, action, start rounded to the microsecond) of an interval


def steps_key(interval: Interval) -> StepsKey:
    """The key the journal's step times are kept under for ``interval``."""
    return interval.arm, interval.action, round(interval.start, 6)


def _interval_from(data: dict[str, Any]) -> Interval:
    stop = data.get("stopped_at")
    return Interval(**{**data, "role": Role(data["role"]), "stopped_at": None if stop is None else tuple(stop)})


@dataclass
class JournalState:
    """What a journal says happened."""

    config: dict[str, Any] = field(default_factory=dict)
    side: str | None = None
    visited: set[str] = field(default_factory=set)
    removed: list[str] = field(default_factory=list)
    bins: dict[str, str | None] = field(default_factory=dict)  # part -> the bin its removal ended in
    intervals: list[Interval] = field(default_factory=list)
    seen: dict[str, PartInstance] = field(default_factory=dict)
    in_flight: dict[str, str] = field(default_factory=dict)   # arm -> action whose intent has no outcome
    reopened: list[tuple[str, str]] = field(default_factory=list)
    recoveries: list[tuple[str, str]] = field(default_factory=list)
    sessions: int = 0
    done_actions: dict[str, tuple[int, str]] = field(default_factory=dict)  # part -> (actions done, arm)
    ended: dict[str, Any] | None = None  # the last session's end record (None: killed, or running still)
    vanished: list[str] = field(default_factory=list)
    torn_line: int = 0   # the number of the torn last line (0: none), and its bytes
    torn_bytes: int = 0
    open_holds: dict[str, Interval] = field(default_factory=dict)  # held action -> its take-hold, not yet held
    unreleased: dict[str, Interval] = field(default_factory=dict)  # held action -> its take-hold, no let-go yet
    unseen: set[str] = field(default_factory=set)  # parts that vanished and were not seen again
    poses: dict[str, Vec3] = field(default_factory=dict)  # arm -> where its last outcome left it
    adrift: set[str] = field(default_factory=set)  # arms whose last action has no outcome in any session: where unknown
    tools: dict[str, str] = field(default_factory=dict)  # arm -> the tool its last tool change mounted
    attempts: dict[str, int] = field(default_factory=dict)  # part -> the next try of its next action
    failed_at: dict[str, int] = field(default_factory=dict)  # part -> the try its last failure was
    # part -> the template of its last failed try and its reason (None: a re-scan explained it)
    failures: dict[str, tuple[str, str | None]] = field(default_factory=dict)
    hold_failures: Counter[str] = field(default_factory=Counter)
    turn_attempt: int = 0
    reopens: Counter[str] = field(default_factory=Counter)
    recovered: Counter[str] = field(default_factory=Counter)
    repicked: Counter[str] = field(default_factory=Counter)
    scans: list[tuple[float, float]] = field(default_factory=list)  # (start, end) of every scan on record
    frames: list[dict[str, Any]] = field(default_factory=list)  # the ``frames`` records: camera frames kept
    steps: dict[StepsKey, tuple[tuple[str, float], ...]] = field(default_factory=dict)  # each outcome's step times
    align_frames: dict[StepsKey, int] = field(default_factory=dict)  # each outcome's fine-alignment frames, where any

    def close_open_holds(self) -> None:
        """Holds taken and never recorded as held: the process stopped while the arm held, so it
        held until the last interval on record ended (the record has no let-go: none was sent)."""
        end = self.offset  # the take-holds are on record: it ends no earlier than any of them
        self.intervals += [Interval.held_until(take, end) for take in self.open_holds.values()]
        self.open_holds.clear()

    @property
    def offset(self) -> float:
        """Where the journal's clock stands: the end of the last interval on record."""
        return max((i.end for i in self.intervals), default=0.0)

    def resumed(self) -> Resumed:
        """Where the run picks up: every part seen and not removed is there (part-way through its
        chain, or untouched and in the graph until a re-scan explains its absence), each arm where
        its last outcome left it (or adrift: moving when the record stopped), the budgets as spent."""
        underway = tuple((self.seen[p], n, arm) for p, (n, arm) in self.done_actions.items()
                         if p not in self.removed and p in self.seen and n > 0)
        busy = {part.id for part, _, _ in underway} | set(self.removed) | self.unseen
        present = tuple(part for part_id, part in self.seen.items() if part_id not in busy)
        tries = Tries(dict(self.attempts), dict(self.failures), dict(self.hold_failures), self.turn_attempt,
                      dict(self.reopens), dict(self.recovered), dict(self.repicked))
        holds = tuple((take, self.seen[take.part]) for take in self.unreleased.values() if take.part in self.seen)
        return Resumed(self.side, frozenset(self.visited), tuple(self.removed), underway, present,
                       dict(self.poses), frozenset(self.adrift), dict(self.tools), tries, holds,
                       tuple(self.seen.values()))

    def underway_on(self) -> dict[str, str]:
        """Parts part-way through their chain and the arm whose last action left them where they are."""
        return {p: arm for p, (n, arm) in self.done_actions.items() if p not in self.removed and n > 0}


class NeverStarted(JournalError):
    """A journal with no whole record: the run was killed before its first one was on disk."""


class _NotFinite(ValueError):
    """NaN or an infinity in a JSON line (JSON has no such numbers; Python's reader takes them)."""


def _not_finite(name: str) -> float:
    raise _NotFinite(name)


def _record(path: Path, number: int, row: bytes) -> dict[str, Any]:
    """Line ``number`` of the journal as a JSON object; a located JournalError if it is not one."""
    where = f"{path}:{number}"
    try:
        record = json.loads(row.decode("utf-8"), parse_constant=_not_finite)
    except UnicodeDecodeError as exc:
        raise JournalError(f"{where}:{exc.start + 1}: not a JSON line: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise JournalError(f"{where}:{exc.colno}: not a JSON line: {exc.msg}") from None
    except _NotFinite as exc:
        raise JournalError(f"{where}:1: {exc} is not a number a journal holds; each value must be finite") from None
    if not isinstance(record, dict):
        raise JournalError(f"{where}:1: not a record: a journal line is a JSON object, not {row[:40]!r}")
    return record


def read_journal(path: Path) -> JournalState:
    """The state a journal records; JournalError for a file that is not a journal or is damaged
    (NeverStarted for one with no whole record). A line is whole when its newline is on disk: the
    bytes after the last newline are a torn tail, counted in ``torn_bytes`` and otherwise left out."""
    path = Path(path)
    if not path.is_file():
        raise JournalError(f"{path}: no journal here (a run folder holds {JOURNAL_NAME})")
    data = path.read_bytes()
    whole, newline, tail = data.rpartition(b"\n")
    rows = whole.split(b"\n") if newline else []
    if not any(row.strip() for row in rows):
        raise NeverStarted(f"{path}: the run never started: its journal holds no whole record "
                           f"({len(data)} bytes); start the run afresh into this folder (egrap teardown --run-dir "
                           f"{path.parent} ...)")
    state = JournalState(torn_line=len(rows) + 1 if tail else 0, torn_bytes=len(tail))
    for number, row in enumerate(rows, start=1):
        if not row.strip():
            continue
        record = _record(path, number, row)
        kind = record.get("kind")
        if number == 1 and (kind != "run" or record.get("version") != JOURNAL_VERSION):
            raise JournalError(f"{path}:1:1: kind: a journal starts with a 'run' record of version "
                               f"{JOURNAL_VERSION}, not {record!r:.80}")
        if number > 1 and kind == "run":
            raise JournalError(f"{path}:{number}:1: kind: a second 'run' record (two runs wrote this journal); "
                               f"a journal holds one, on line 1")
        wrong = wrong_record(record)
        if wrong:
            raise JournalError(f"{path}:{number}:1: {wrong}")
        try:
            _apply(state, kind, record)
        except (KeyError, TypeError, ValueError, EgrapError) as exc:
            raise JournalError(f"{path}:{number}:1: {kind}: malformed record ({exc})") from None
    state.close_open_holds()
    return state


def cut_torn_tail(path: Path, state: JournalState) -> None:
    """Cut the torn tail ``state`` found off the journal at ``path`` (before anything is appended
    to it, so every line stays whole); the caller records the cut."""
    with open(path, "r+b") as file:
        file.truncate(path.stat().st_size - state.torn_bytes)
        file.flush()
        os.fsync(file.fileno())


def _apply(state: JournalState, kind: str | None, r: dict[str, Any]) -> None:
    if kind == "run":
        state.config = dict(r["config"])
        state.side = state.side or r.get("side")
        if state.side:
            state.visited.add(state.side)
    elif kind == "session":
        state.close_open_holds()
        state.sessions += 1
        state.in_flight.clear()  # a new process: nothing of the old one is in flight any more
        state.ended = None  # nor has it ended: an earlier session's end is not this one's
    elif kind == "intent":
        state.in_flight[r["arm"]] = r["action"]
        state.adrift.add(r["arm"])
    elif kind == "outcome":
        state.in_flight.pop(r["arm"], None)
        state.adrift.discard(r["arm"])
        interval = _interval_from(r["interval"])
        state.intervals.append(interval)
        if r.get("at") is not None:
            state.poses[interval.arm] = (float(r["at"][0]), float(r["at"][1]), float(r["at"][2]))
        if r.get("steps"):
            state.steps[steps_key(interval)] = tuple((str(p), float(s)) for p, s in r["steps"])
        if r.get("frames"):
            state.align_frames[steps_key(interval)] = int(r["frames"])
        if r.get("part") and r.get("bin") and r["success"]:
            state.bins[r["part"]] = r["bin"]
        _apply_outcome(state, interval, bool(r["success"]))
    elif kind == "holding":
        interval = _interval_from(r["interval"])
        state.intervals.append(interval)
        state.open_holds.pop(interval.held or "", None)
    elif kind == "removed":
        if r["part"] not in state.removed:
            state.removed.append(r["part"])
    elif kind == "reopened":
        if r["part"] in state.removed:
            state.removed.remove(r["part"])
        state.done_actions.pop(r["part"], None)
        state.attempts.pop(r["part"], None)
        state.failures.pop(r["part"], None)
        state.reopened.append((r["part"], r["why"]))
        state.reopens[r["part"]] += 1
    elif kind == "turned":
        state.side = r["side"]
        state.visited.add(r["side"])
    elif kind == "seen":
        for data in r["parts"]:
            part = part_from_record(data)
            state.seen[part.id] = part
            state.unseen.discard(part.id)
    elif kind == "scan":
        state.scans.append((float(r["start"]), float(r["end"])))
    elif kind == "frames":
        state.frames.append({k: r.get(k) for k in ("scan", "action", "files", "skipped", "simulated", "t")})
    elif kind == "recovered":
        part = r["part"]
        state.recoveries.append((part, r["how"]))
        state.recovered[part] += 1
        state.repicked[part] += REPICKED in r["how"]
        if part in state.failed_at:  # a failure a re-scan explained is not a try
            state.attempts[part] = state.failed_at[part]
        if part in state.failures:  # it is tried again as it was
            state.failures[part] = (state.failures[part][0], None)
    elif kind == "vanished":
        state.vanished.append(r["part"])
        state.unseen.add(r["part"])
    elif kind == "end":
        state.ended = dict(r["result"])


def _apply_outcome(state: JournalState, interval: Interval, success: bool) -> None:
    """What an outcome leaves that a resume needs, derived from the outcome itself (never from a
    later record, so a death between the two loses nothing): the side up after a turn, the tool an
    arm carries, the hold taken (until a let-go, in whichever session), the part's actions done and
    the budgets its failures spent."""
    part, role = interval.part, interval.role
    if interval.outcome == "stopped":  # the cell was stopped: no try of the action, nothing done
        return
    if interval.to_side is not None:  # a turn of the device
        state.turn_attempt = 0 if success else interval.attempt + 1
        if success and interval.to_side:
            state.side = interval.to_side
            state.visited.add(interval.to_side)
    elif role is Role.TOOL_CHANGE and success and interval.tool:
        state.tools[interval.arm] = interval.tool
    elif role is Role.TAKE_HOLD and part:
        if success and interval.held:
            state.open_holds[interval.held] = interval
            state.unreleased[interval.held] = interval
        elif not success:
            state.hold_failures[part] += 1
    elif role is Role.LET_GO and success and interval.held:
        state.unreleased.pop(interval.held, None)
    elif role is Role.OPERATE and part:
        if success:
            done, _ = state.done_actions.get(part, (0, ""))
            state.done_actions[part] = (done + 1, interval.arm)
            state.attempts.pop(part, None)
            state.failures.pop(part, None)
        else:
            state.failed_at[part] = interval.attempt
            state.attempts[part] = interval.attempt + 1
            state.failures[part] = (interval.template, interval.outcome)
