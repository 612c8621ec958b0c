"""The records of a run: every interval an arm spent on an action (saved as timeline.json), what a
run left (``RunResult``) and where a perceived run picks up again (``Resumed``)."""
from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from enum import Enum
from pathlib import Path
from typing import Any

from engine.actions.factory import Action
from engine.actions.roles import Role, piece_name
from engine.atomic_file import write_text_atomic
from engine.geometry import Vec3
from engine.graph.edge import Edge
from engine.scene.model import PartInstance


class FailureReason(str, Enum):
    """Why an action did not succeed; the values are the names retry policies use."""

    FAILED_ENGAGEMENT = "failed_engagement"
    SLIP = "slip"
    RESISTANCE_STOP = "resistance_stop"
    LOST_SUCTION = "lost_suction"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    UNREACHABLE = "unreachable"  # the arm's joints cannot give the target pose (reach, joint limits, a 5-DoF wrist)
    STOPPED = "stopped"  # the cell was stopped (stop_all) while the action ran

@dataclass(frozen=True, slots=True)
class Outcome:
    """What happened when an arm ran an action."""

    action: str
    arm: str
    success: bool
    duration: float                      # seconds the arm was busy with it
    end_pose: Vec3 | None                # where the tool ended up
    reason: FailureReason | None = None  # set exactly when success is False
    detail: str = ""
    observations: tuple[PartInstance, ...] = ()  # parts seen for the first time during the action
    started_at: float = 0.0              # executor clock (s) when the action started
    steps: tuple[tuple[str, float], ...] = ()  # (primitive, seconds) of each step run, in order (() unknown)
    frames: int = 0                      # camera frames its fine alignment took (0: none, or not known)

    def __post_init__(self) -> None:
        if self.success == (self.reason is not None):
            raise ValueError("an Outcome has a reason exactly when it is a failure")


    @property
    def finished_at(self) -> float:
        return self.started_at + self.duration


def action_category(action: Action) -> str:
    """unscrew, remove, drop, reorient, hold or tool_change, read off the role and the primitives (never the names)."""
    primitives = {s.primitive for s in action.steps}
    if action.role.is_hold:
        return "hold"
    if action.role is Role.TOOL_CHANGE:
        return "tool_change"
    if action.role is Role.REORIENT or "flip" in primitives:
        return "reorient"
    if "rotate" in primitives:
        return "unscrew"
    if primitives & {"pick", "lift", "pry", "grasp", "pull"}:
        return "remove"
    if any(s.primitive == "place" and s.bin for s in action.steps):
        return "drop"
    return "other"


@dataclass(frozen=True, slots=True)
class Interval:
    """One stretch of one arm's time. ``action`` is an id for people; code reads the typed fields."""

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
    role: Role = Role.OPERATE
    from_side: str | None = None  # a reorientation's sides
    to_side: str | None = None
    held: str | None = None       # a hold piece's operation (its action id)
    held_template: str | None = None  # and that operation's template
    tool: str | None = None       # a tool change's tool (the one mounted), or the tool an operation (a hold) needs
    stopped_at: Vec3 | None = None  # a failure's or a transit's tool position, as reported (None: unknown)

    @classmethod
    def of(cls, arm: str, action: Action, start: float, end: float, outcome: str) -> Interval:
        """The interval ``arm`` spent on ``action``, its typed fields copied from the action: from
        ``start`` to ``end`` on the run's clock, ended with ``outcome`` (``success`` or a failure
        reason)."""
        turn = action.turn
        return cls(arm, action.id, action.template, action.capability, action.part, action_category(action),
                   start, end, outcome, action.attempt, action.role,
                   turn.from_side if turn else None, turn.to_side if turn else None, action.held,
                   action.held_template, action.tool)

    @classmethod
    def ran(cls, action: Action, outcome: Outcome, start: float, end: float) -> Interval:
        """The interval of ``outcome`` (from ``start`` to ``end`` on the run's clock), the end of
        ``action``; a failure, and a transit (which may go only part way), keep where the executor
        reported the tool stopped."""
        if outcome.success:
            interval = cls.of(outcome.arm, action, start, end, "success")
            if action.role is not Role.TRANSIT:
                return interval
        else:
            interval = cls.of(outcome.arm, action, start, end, outcome.reason.value)  # type: ignore[union-attr]
        pose = outcome.end_pose
        if pose is None:
            return interval
        return replace(interval, stopped_at=(float(pose[0]), float(pose[1]), float(pose[2])))

    @classmethod
    def holding(cls, arm: str, held: Action, start: float, end: float) -> Interval:
        """The holding arm's wait while ``held`` (an operation with a hold) runs: ``arm`` holds from
        ``start`` to ``end`` on the run's clock."""
        name = piece_name(Role.HOLDING)
        return cls(arm, f"{held.id}/{name}", name, held.hold.capability, held.part,  # type: ignore[union-attr]
                   "hold", start, end, "success", held.attempt, Role.HOLDING, held=held.id,
                   held_template=held.template, tool=held.hold.tool)  # type: ignore[union-attr]

    @classmethod
    def held_until(cls, take: Interval, end: float) -> Interval:
        """The holding arm's wait from the end of its take-hold ``take`` to ``end`` (a hold the
        record never closed: the run stopped while the arm held)."""
        name = piece_name(Role.HOLDING)
        return cls(take.arm, f"{take.held}/{name}", name, take.capability, take.part, "hold", take.end, end,
                   "success", take.attempt, Role.HOLDING, held=take.held, held_template=take.held_template,
                   tool=take.tool)

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class RunResult:
    """What a run did (its intervals, in the order they ended) and left (parts blocked or waiting, and why)."""

    intervals: tuple[Interval, ...]
    removed: tuple[str, ...]
    blocked: Mapping[str, str]
    waiting: Mapping[str, str]
    edges: tuple[Edge, ...]
    decision_seconds: tuple[float, ...]
    simulated: bool
    safety_stop: str | None = None  # the safety rule that stopped the run, and why
    # for each interval, the action it ran and where its arm started it (None for a holding wait)
    moves: tuple[tuple[Action, Vec3] | None, ...] = ()
    # a perceived run (engine.loop.teardown.run_perceived): every part its scans saw, and how it adapted
    seen: tuple[PartInstance, ...] = ()
    scans: int = 0
    reopened: tuple[tuple[str, str], ...] = ()    # (part, why): reported done, still seen
    recoveries: tuple[tuple[str, str], ...] = ()  # (part, how): a failure a re-scan explained
    vanished: tuple[str, ...] = ()                # parts that left the view with nothing done to them
    started: tuple[tuple[str, str], ...] = ()     # (arm, part) of every part's job, in the order started

    @property
    def makespan(self) -> float:
        return max((i.end for i in self.intervals), default=0.0)

    @property
    def complete(self) -> bool:
        return not self.blocked and not self.waiting

    def summary(self) -> str:
        if self.complete:
            return f"all {len(self.removed)} parts removed"
        lines = [f"{len(self.removed)} parts removed; the run stopped with work left:"]
        lines += [f"  blocked  {p}: {why}" for p, why in self.blocked.items()]
        lines += [f"  waiting  {p}: {why}" for p, why in self.waiting.items()]
        return "\n".join(lines)


@dataclass(frozen=True)
class Tries:
    """The retry and recovery budgets a run has spent so far (a resume carries them on): the next
    try of each part's next action, the last failed try of it (its template: a fallback's where one
    took over, and its reason, None where a re-scan explained it), failed take-holds per part, the
    turn's next try, re-opens, failures a re-scan explained and re-picks per part."""

    attempts: Mapping[str, int] = field(default_factory=dict)
    failures: Mapping[str, tuple[str, str | None]] = field(default_factory=dict)
    holds: Mapping[str, int] = field(default_factory=dict)
    turn: int = 0
    reopens: Mapping[str, int] = field(default_factory=dict)
    recovered: Mapping[str, int] = field(default_factory=dict)
    repicked: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Resumed:
    """Where a perceived run picks up (from its journal): the side up, the sides already turned
    up, the parts whose removal completed (in order), the parts part-way through their chain, the
    parts seen and not yet worked on (they stay in the graph until a re-scan explains their
    absence), where each arm stands and what tool it carries, the budgets spent, and every part seen
    (what the pack's expected counts are met by)."""

    side: str | None = None
    visited: frozenset[str] = frozenset()
    removed: tuple[str, ...] = ()
    underway: tuple[tuple[PartInstance, int, str], ...] = ()  # part-way through the chain: actions done, the arm
    present: tuple[PartInstance, ...] = ()  # seen, not removed, not vanished, not underway
    poses: Mapping[str, Vec3] = field(default_factory=dict)  # arm -> where its last outcome left it
    adrift: frozenset[str] = frozenset()  # arms stopped mid-action with no outcome on record: where unknown
    tools: Mapping[str, str] = field(default_factory=dict)   # arm -> the tool its last tool change mounted
    tries: Tries = Tries()
    holds: tuple[tuple[Interval, PartInstance], ...] = ()  # holds taken and never let go: the take-hold, its part
    seen: tuple[PartInstance, ...] = ()  # every part the record saw (removed and vanished ones too)


def save_timeline(path: Path, intervals: Iterable[Interval], meta: dict[str, Any]) -> None:
    """Write ``{"meta": ..., "intervals": [...]}``; meta says what produced it (simulated or not)."""
    data = {"meta": meta, "intervals": [asdict(i) for i in sorted(intervals, key=lambda i: (i.start, i.arm))]}
    write_text_atomic(path, json.dumps(data, indent=2))
