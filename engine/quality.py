"""How good a schedule is: makespan, busy and idle time, a lower bound, the single-arm baseline.

The lower bound holds for every valid order of the run's actions, not just the run's own: each
action's time is split into its arrival (the move onto its first pose, ``engine.travel``) and the
rest, and the arrival is replaced by the cheapest one any order could give it (from the arm's
home or from where another of the arm's actions ends), except where the order is fixed (an
action that continues its part's job on the same arm always follows the one before it).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from engine.actions import Action
from engine.cell import Cell
from engine.geometry import Vec3
from engine.part_graph import Edge
from engine.roles import Role
from engine.timeline import Interval
from engine.travel import arrival_time, end_pose

Node = str | tuple[str, float]  # a part id, or a reorientation: (its name, its start)
Move = tuple[Action, Vec3] | None  # an interval's action and its arm's pose when it began


@dataclass(frozen=True)
class ScheduleQuality:
    makespan: float
    busy: Mapping[str, float]
    idle: Mapping[str, float]
    critical_path: float
    max_arm_load: float
    lower_bound: float
    serial: float  # the same work done one action at a time
    parallel: float = 0.0  # seconds in which two arms or more are busy at once

    @property
    def ratio(self) -> float:
        """Makespan over the lower bound (1.0 means provably optimal)."""
        return self.makespan / self.lower_bound if self.lower_bound else 1.0

    @property
    def speedup(self) -> float:
        return self.serial / self.makespan if self.makespan else 1.0

    @property
    def parallel_share(self) -> float:
        return self.parallel / self.makespan if self.makespan else 0.0

    def rows(self) -> list[tuple[str, str]]:
        rows = [("makespan", f"{self.makespan:.1f} s")]
        for arm in self.busy:
            share = self.busy[arm] / self.makespan if self.makespan else 0.0
            rows.append((f"{arm} busy / idle", f"{self.busy[arm]:.1f} s / {self.idle[arm]:.1f} s ({share:.0%} busy)"))
        rows += [("arms busy together", f"{self.parallel:.1f} s ({self.parallel_share:.0%} of the makespan)"),
                 ("critical path", f"{self.critical_path:.1f} s"),
                 ("arm-load bound", f"{self.max_arm_load:.1f} s"),
                 ("lower bound", f"{self.lower_bound:.1f} s"),
                 ("makespan / bound", f"{self.ratio:.3f}"),
                 ("single-arm baseline", f"{self.serial:.1f} s"),
                 ("speed-up", f"{self.speedup:.2f}x")]
        return rows


def _is_wait(interval: Interval) -> bool:
    return interval.role is Role.HOLDING


def _counts(interval: Interval) -> bool:
    """Work that delays what comes after: not waiting while holding, not letting go."""
    return interval.role not in (Role.HOLDING, Role.LET_GO)


@dataclass(frozen=True)
class _Floor:
    """The least time an interval can take in any order: ``any`` (it may start from the arm's
    home) and ``after_work`` (it starts where another of the arm's actions ends), with ``home``
    what it takes from the home pose; all equal where its predecessor is fixed."""

    any: float
    after_work: float
    home: float
    fixed: bool


def _continues_job(previous: Interval | None, interval: Interval, previous_move: Move, move: Move) -> bool:
    """Whether ``interval`` continues the job of the one before it on its arm: the next action of
    the same part, needing no hold, right after a success; such a pair runs back to back in any
    schedule the scheduler's rules allow, so its move is the same in every order."""
    if previous is None or move is None or previous_move is None:
        return False
    action = move[0]
    return (previous.outcome == "success" and previous.part is not None and previous.part == interval.part
            and previous.role is Role.OPERATE and interval.role is Role.OPERATE and action.attempt == 0
            and action.hold is None and previous_move[0].capability == action.capability)


def _followed(intervals: Sequence[Interval], moves: Sequence[Move], mine: Sequence[int]) -> set[int]:
    """Positions in ``mine`` (one arm's intervals in time order) whose successor is fixed in any
    order: the next action of the part's job, or the let-go after a take-hold."""
    fixed = set()
    for n in range(len(mine) - 1):
        a, b = intervals[mine[n]], intervals[mine[n + 1]]
        if (a.role is Role.TAKE_HOLD and b.role is Role.LET_GO and a.held == b.held) or _continues_job(
                a, b, moves[mine[n]], moves[mine[n + 1]]):
            fixed.add(n)
    return fixed


def _floors(intervals: Sequence[Interval], moves: Sequence[Move], cell: Cell) -> list[_Floor]:
    """Each interval's floor: its duration with the arrival it had replaced by the cheapest any
    order could give it."""
    by_arm: dict[str, list[int]] = {}
    for k in sorted(range(len(intervals)), key=lambda k: intervals[k].start):
        if moves[k] is not None:
            by_arm.setdefault(intervals[k].arm, []).append(k)
    floors = [_Floor(i.duration, i.duration, i.duration, True) for i in intervals]
    for arm_name, mine in by_arm.items():
        arm = cell.arms[arm_name]
        ends: dict[Vec3, list[int]] = {}  # where the arm's actions leave it, and which end there
        followed = _followed(intervals, moves, mine)
        for n, k in enumerate(mine):
            action, start = moves[k]  # type: ignore[misc]
            if n in followed:
                continue  # what comes next is fixed: no other action starts where this one ends
            if n + 1 < len(mine):
                places = [moves[mine[n + 1]][1]]  # type: ignore[index]
            elif intervals[k].outcome == "success":
                places = [end_pose(action, start)]
            else:  # stopped somewhere on its way
                places = [start, *(s.pose for s in action.steps if s.pose is not None)]
            for place in places:
                ends.setdefault(tuple(place), []).append(k)  # type: ignore[arg-type]
        for n, k in enumerate(mine):
            interval, (action, start) = intervals[k], moves[k]  # type: ignore[misc]
            arrived = arrival_time(cell, arm, action, start)
            own = max(interval.duration - arrived, 0.0)
            if n - 1 in followed:
                floors[k] = _Floor(own + arrived, own + arrived, own + arrived, True)
                continue
            home = own + arrival_time(cell, arm, action, arm.home)
            after = min((own + arrival_time(cell, arm, action, place) for place, who in ends.items()
                         if who != [k]), default=math.inf)
            floors[k] = _Floor(min(home, after), after, home, False)
    return floors


def _arm_load(floors: Sequence[_Floor]) -> float:
    """The least time an arm needs for these intervals in any order: each starts where another
    ends, except one, which may start from home."""
    free = [f for f in floors if not f.fixed]
    load = sum(f.any for f in floors if f.fixed)
    if len(free) == 1:
        return load + free[0].any
    return load + sum(f.after_work for f in free) + min((min(f.home - f.after_work, 0.0) for f in free),
                                                         default=0.0)


def _together(intervals: Sequence[Interval]) -> float:
    """Seconds in which two arms or more have an interval."""
    events: list[tuple[float, int]] = []
    by_arm: dict[str, list[tuple[float, float]]] = {}
    for i in intervals:
        by_arm.setdefault(i.arm, []).append((i.start, i.end))
    for spans in by_arm.values():  # merge each arm's own spans first
        spans.sort()
        merged: list[list[float]] = []
        for a, b in spans:
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        events += [(a, 1) for a, _ in merged] + [(b, -1) for _, b in merged]
    events.sort()
    total, active, since = 0.0, 0, 0.0
    for t, change in events:
        if active >= 2:
            total += t - since
        active += change
        since = t
    return total


def measure_quality(intervals: Iterable[Interval], edges: Iterable[Edge], cell: Cell,
                    moves: Sequence[Move] | None = None) -> ScheduleQuality:
    """Quality of a finished run.

    Each part (and each flip) is a node weighted by its own work; the graph's edges and the
    flips order the nodes. The bound is the larger of the critical path and, for each arm,
    the earliest its work can start + its load + the least work that must follow it. With the
    run's ``moves`` (``RunResult.moves``) every arrival is the cheapest any order allows, so the
    bound holds for every valid order of the same actions on the same arms; without them it
    holds for the run's own durations only.
    """
    intervals = list(intervals)
    makespan = max((i.end for i in intervals), default=0.0)
    busy = {arm: sum(i.duration for i in intervals if i.arm == arm) for arm in cell.arms}
    idle = {arm: makespan - busy[arm] for arm in cell.arms}
    if moves is not None and len(moves) != len(intervals):
        raise ValueError(f"{len(moves)} moves for {len(intervals)} intervals")
    floors = (_floors(intervals, moves, cell) if moves is not None
              else [_Floor(i.duration, i.duration, i.duration, True) for i in intervals])
    work = [k for k, i in enumerate(intervals) if _counts(i)]

    def node(i: Interval) -> Node:
        return (i.action, i.start) if i.role is Role.REORIENT or i.part is None else i.part

    weight: dict[Node, float] = {}
    arms_of: dict[Node, set[str]] = {}
    first_start: dict[Node, float] = {}
    for k in work:
        i = intervals[k]
        weight[node(i)] = weight.get(node(i), 0.0) + floors[k].any
        arms_of.setdefault(node(i), set()).add(i.arm)
        first_start[node(i)] = min(first_start.get(node(i), i.start), i.start)
    dag = nx.DiGraph()
    dag.add_nodes_from(weight)
    dag.add_edges_from((e.source, e.target) for e in edges if e.source in weight and e.target in weight)
    for flip in (n for n in weight if isinstance(n, tuple)):
        for other in weight:
            if other != flip:
                dag.add_edge(*((other, flip) if first_start[other] < first_start[flip] else (flip, other)))
    order = list(nx.topological_sort(dag))
    head = {n: 0.0 for n in order}
    for n in order:
        for s in dag.successors(n):
            head[s] = max(head[s], head[n] + weight[n])
    tail = {n: 0.0 for n in order}
    for n in reversed(order):
        for s in dag.successors(n):
            tail[n] = max(tail[n], weight[s] + tail[s])
    critical = max((head[n] + weight[n] + tail[n] for n in order), default=0.0)

    arm_bound = 0.0
    for arm in cell.arms:
        mine = [n for n in order if arm in arms_of[n]]
        if mine:
            load = _arm_load([floors[k] for k in work if intervals[k].arm == arm])
            arm_bound = max(arm_bound, min(head[n] for n in mine) + load + min(tail[n] for n in mine))
    total = sum(floors[k].any for k in work)
    arm_bound = max(arm_bound, total / max(len(cell.arms), 1))
    serial = sum(i.duration for i in intervals if not _is_wait(i))
    return ScheduleQuality(makespan, busy, idle, critical, arm_bound, max(critical, arm_bound), serial,
                           _together(intervals))
