"""How good a schedule is: makespan, busy and idle time, a lower bound, the single-arm baseline.

The lower bound holds for every valid order of the run's actions, not just the run's own: each
action's time is split into its arrival (the move onto its first pose, ``engine.actions.travel``) and the
rest, and the arrival is replaced by the cheapest one any order could give it (from the arm's
home or from where another of the arm's actions ends), except where the order is fixed (an
action that continues its part's job on the same arm always follows the one before it).
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.actions.travel import arrival_time, end_pose
from engine.cell.model import Cell
from engine.geometry import Vec3
from engine.graph.edge import Edge
from engine.records import Interval

ASSIGNMENT_LIMIT = 300  # jobs on one arm above which the arm's load is bounded without the assignment
REFINED_NODES = 1000  # parts (and flips) above which heads and tails are the longest chains alone
THRESHOLD_NODES = 300  # nodes of one arm above which its work is bounded from its earliest head only
REASSIGNED = 3  # the best sets of an arm's work whose load is taken again with the arrival assignment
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
    parallel: float = 0.0  # seconds in which two arms or more work at once (holding while the other works aside)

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
        rows += [("arms working together", f"{self.parallel:.1f} s ({self.parallel_share:.0%} of the makespan)"),
                 ("critical path", f"{self.critical_path:.1f} s"),
                 ("arm-load bound", f"{self.max_arm_load:.1f} s"),
                 ("lower bound", f"{self.lower_bound:.1f} s"),
                 ("makespan / bound", f"{self.ratio:.3f}"),
                 ("single-arm baseline", f"{self.serial:.1f} s"),
                 ("speed-up", f"{self.speedup:.2f}x")]
        return rows


def _is_wait(interval: Interval) -> bool:
    """Time that does no work of its own: holding while the other arm works, going out of its way."""
    return interval.role in (Role.HOLDING, Role.RETREAT)



def _counts(interval: Interval) -> bool:
    """Work that delays what comes after in any order: not waiting while holding, not letting go,
    not an idle arm's move home (another order may need none)."""
    return interval.role not in (Role.HOLDING, Role.LET_GO, Role.RETREAT)


@dataclass(frozen=True)
class _Floor:
    """The least time an interval can take in any order: ``any`` (from anywhere it may start);
    ``own`` its time less its arrival, ``home`` its arrival from the arm's home and ``after`` its
    arrival from where each of the arm's other actions ends (by that action's index); ``fixed``
    where its predecessor is fixed (then ``any`` is its own duration)."""

    any: float
    fixed: bool
    own: float = 0.0
    home: float = 0.0
    after: Mapping[int, float] | None = None


def _continues_job(previous: Interval | None, interval: Interval, previous_move: Move, move: Move) -> bool:
    """Whether ``interval`` continues the job of the one before it on its arm: the next action of
    the same part, needing no hold, right after a success (or the part's first action, or the
    transit onto it, right after the tool change made for it; or the action a transit moved onto);
    such a pair runs back to back in any schedule the scheduler's rules allow, so its move is the
    same in every order."""
    if previous is None or move is None or previous_move is None:
        return False
    action = move[0]
    if previous.outcome != "success" or previous.part is None or previous.part != interval.part \
            or interval.role not in (Role.OPERATE, Role.TRANSIT) or action.hold is not None:
        return False
    if previous.role is Role.TRANSIT:  # the action it moved onto
        return interval.role is Role.OPERATE and previous_move[0].held == action.id
    if previous.role is Role.TOOL_CHANGE:
        return action.tool is not None and action.tool == previous_move[0].tool
    return previous.role is Role.OPERATE and action.attempt == 0 and previous_move[0].capability == action.capability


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
    floors = [_Floor(i.duration, True) for i in intervals]
    for arm_name, mine in by_arm.items():
        arm = cell.arms[arm_name]
        ends: dict[int, list[Vec3]] = {}  # where each of the arm's actions may leave it
        followed = _followed(intervals, moves, mine)
        for n, k in enumerate(mine):
            action, start = moves[k]  # type: ignore[misc]
            if n in followed:
                continue  # what comes next is fixed: no other action starts where this one ends
            if n + 1 < len(mine):
                ends[k] = [moves[mine[n + 1]][1]]  # type: ignore[index]
            elif intervals[k].outcome == "success":
                ends[k] = [end_pose(action, start)]
            else:  # stopped somewhere on its way
                ends[k] = [start, *(s.pose for s in action.steps if s.pose is not None)]
        last_of: dict[int, int] = {}  # the first action of each job -> the job's last
        for n in range(len(mine) - 1, -1, -1):
            last_of[mine[n]] = last_of[mine[n + 1]] if n in followed else mine[n]
        places = {tuple(p) for spots in ends.values() for p in spots}
        for n, k in enumerate(mine):
            interval, (action, start) = intervals[k], moves[k]  # type: ignore[misc]
            if n - 1 in followed:
                floors[k] = _Floor(interval.duration, True)
                continue
            own = max(interval.duration - arrival_time(cell, arm, action, start), 0.0)
            from_place = {p: arrival_time(cell, arm, action, p) for p in places}  # type: ignore[arg-type]
            home = arrival_time(cell, arm, action, arm.home)
            after = {j: min(from_place[tuple(p)] for p in spots)
                     for j, spots in ends.items() if j != last_of[k]}
            floors[k] = _Floor(own + min([home, *after.values()]), False, own, home, after)
    return floors


def _arm_load(floors: Mapping[int, _Floor]) -> float:
    """The least time an arm needs for these intervals in any order: each job starts from home
    or where another job ends, each such place used once (an assignment, which no order can
    beat)."""
    free = {k: f for k, f in floors.items() if not f.fixed}
    load = sum(f.any for f in floors.values() if f.fixed) + sum(f.own for f in free.values())
    if not free:
        return load
    if len(free) > ASSIGNMENT_LIMIT:  # too many for O(n^3): each its cheapest start, one from home
        cheapest = [min((f.after or {}).values(), default=f.home) for f in free.values()]
        return load + sum(cheapest) + min(0.0, *(f.home - c for f, c in zip(free.values(), cheapest, strict=True)))
    rows = list(free)
    columns: list[int | None] = [None, *sorted({j for f in free.values() for j in (f.after or {})})]
    cost = [[free[k].home if j is None else (free[k].after or {}).get(j, math.inf) for j in columns]
            for k in rows]
    cost += [[0.0] * len(columns) for _ in range(len(columns) - len(rows))]  # ends nobody starts from
    return load + min_assignment(cost) if len(cost) == len(columns) else load + sum(f.any - f.own for f in
                                                                                    free.values())


def _by_side(intervals: Sequence[Interval], work: Sequence[int], floors: Sequence[_Floor],
             node: Callable[[Interval], Node], first_start: Mapping[Node, float], turns: set[Node]) -> float:
    """The flips (``turns``) split the run into sides that cannot overlap in time: the sum over the
    sides of the busiest arm's load there, plus the flips."""
    flips = sorted(first_start[n] for n in turns)
    if not flips:
        return 0.0
    loads: dict[tuple[int, str], dict[int, _Floor]] = {}
    turned = 0.0
    for k in work:
        n = node(intervals[k])
        if n in turns:
            turned += floors[k].any
            continue
        side = bisect.bisect_right(flips, first_start[n])
        loads.setdefault((side, intervals[k].arm), {})[k] = floors[k]
    per_side: dict[int, float] = {}
    for (side, _), mine in loads.items():
        per_side[side] = max(per_side.get(side, 0.0), _arm_load(mine))
    return turned + sum(per_side.values())


def _heads_and_tails(dag: nx.DiGraph, order: Sequence[Node], weight: Mapping[Node, float],
                     load_of: Mapping[str, Mapping[Node, float]]) -> tuple[dict[Node, float], dict[Node, float]]:
    """The least time before each node can start (its head) and after it ends (its tail).

    A head is at least the longest chain of work before the node; and, for every arm, the earliest
    head among the node's ancestors the arm works on plus the arm's work on all of them, one job at
    a time (they all end before the node starts). Tails likewise, with descendants: the arm's work
    on them after the node ends, then the least tail among them. So a stretch an arm cannot fill
    (its screws wait while the other arm opens the cover) counts, as no chain alone counts it.
    """
    head = {n: 0.0 for n in order}
    tail = {n: 0.0 for n in order}
    refine = len(order) <= REFINED_NODES
    position = {n: i for i, n in enumerate(order)}  # sums taken in this order, never a set's (hash seeds)
    for ahead, after, edges in ((head, order, dag.predecessors), (tail, list(reversed(order)), dag.successors)):
        seen: dict[Node, set[Node]] = {}
        for n in after:
            near = list(edges(n))
            for m in near:
                ahead[n] = max(ahead[n], ahead[m] + weight[m])
            if not refine:
                continue
            reach = seen[n] = set(near).union(*(seen[m] for m in near))
            for mine in load_of.values():
                worked = sorted((m for m in reach if m in mine), key=position.__getitem__)
                if worked:
                    ahead[n] = max(ahead[n], min(ahead[m] for m in worked) + sum(mine[m] for m in worked))
    return head, tail


def _head_body_tail(mine: Mapping[Node, float], head: Mapping[Node, float], tail: Mapping[Node, float],
                    floors: Mapping[int, _Floor], node_of: Callable[[int], Node]) -> float:
    """The least time one arm's work needs: for a set of the nodes it works on, the earliest head
    among them, the arm's work on them one job at a time, and the least tail among them; the best
    over the sets {head >= h, tail >= t}, the best few (and the whole) with the load taken again as
    an assignment of arrivals (``_arm_load``)."""
    nodes = list(mine)
    heads = sorted({head[n] for n in nodes}) if len(nodes) <= THRESHOLD_NODES else [min(head[n] for n in nodes)]
    candidates: list[tuple[float, float, float]] = []
    for h in heads:
        chosen = sorted((n for n in nodes if head[n] >= h), key=lambda n: -tail[n])
        total = 0.0
        for i, n in enumerate(chosen):
            total += mine[n]
            if i + 1 == len(chosen) or tail[chosen[i + 1]] < tail[n]:
                candidates.append((h + total + tail[n], h, tail[n]))
    candidates.sort(reverse=True)
    whole = (0.0, heads[0], min(tail[n] for n in nodes))
    best = candidates[0][0]
    for _, h, t in (whole, *candidates[:REASSIGNED]):
        chosen_floors = {k: f for k, f in floors.items() if head[node_of(k)] >= h and tail[node_of(k)] >= t}
        best = max(best, h + _arm_load(chosen_floors) + t)
    return best


def min_assignment(cost: Sequence[Sequence[float]]) -> float:
    """The least total cost of giving each row of a square matrix its own column (Hungarian
    method, O(n^3)); ``math.inf`` marks a pair that cannot be."""
    n = len(cost)
    big = 1.0 + sum(max((c for c in row if c < math.inf), default=0.0) for row in cost)
    a = [[c if c < math.inf else big for c in row] for row in cost]
    u, v = [0.0] * (n + 1), [0.0] * (n + 1)
    owner, way = [0] * (n + 1), [0] * (n + 1)
    for i in range(1, n + 1):
        owner[0], j0 = i, 0
        least, used = [math.inf] * (n + 1), [False] * (n + 1)
        while True:
            used[j0] = True
            i0, delta, j1 = owner[j0], math.inf, 0
            for j in range(1, n + 1):
                if not used[j]:
                    reduced = a[i0 - 1][j - 1] - u[i0] - v[j]
                    if reduced < least[j]:
                        least[j], way[j] = reduced, j0
                    if least[j] < delta:
                        delta, j1 = least[j], j
            for j in range(n + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    least[j] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    return sum(a[owner[j] - 1][j - 1] for j in range(1, n + 1))


def _together(intervals: Sequence[Interval]) -> float:
    """Seconds in which two arms or more work (an arm holding a part while the other works it, or
    going home out of its way, does not count, as the single-arm baseline has it)."""
    events: list[tuple[float, int]] = []
    by_arm: dict[str, list[tuple[float, float]]] = {}
    for i in intervals:
        if _is_wait(i):
            continue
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


def critical_tool_changes(intervals: Iterable[Interval], tolerance: float = 1e-6) -> float:
    """Seconds of tool changes on the run's own critical path: the chain of intervals back to back
    that ends the run, walked back from the last to end, each to the interval that ended as it
    started (on its own arm first: its arm's work before; else another arm's: what it waited for),
    to the start of the run. A change made while its arm would otherwise idle is not on it."""
    intervals = sorted(intervals, key=lambda i: (i.end, i.start))
    ends = [i.end for i in intervals]
    current = intervals[-1] if intervals else None
    total = 0.0
    while current is not None:
        if current.role is Role.TOOL_CHANGE:
            total += current.duration
        arm, at = current.arm, current.start
        lo, hi = bisect.bisect_left(ends, at - tolerance), bisect.bisect_right(ends, at + tolerance)
        before = [i for i in intervals[lo:hi] if i is not current and i.start < at]
        current = min(before, key=lambda i: i.arm != arm, default=None)
    return total


def measure_quality(intervals: Iterable[Interval], edges: Iterable[Edge], cell: Cell,
                    moves: Sequence[Move] | None = None) -> ScheduleQuality:
    """Quality of a finished run: its ``intervals`` (the timeline), the part graph's ``edges`` that
    ordered its parts, and the ``cell`` whose arms ran it.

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
              else [_Floor(i.duration, True) for i in intervals])
    work = [k for k, i in enumerate(intervals) if _counts(i)]

    def node(i: Interval) -> Node:
        return (i.action, i.start) if i.role is Role.REORIENT or i.part is None else i.part

    weight: dict[Node, float] = {}
    first_start: dict[Node, float] = {}
    for k in work:
        i = intervals[k]
        weight[node(i)] = weight.get(node(i), 0.0) + floors[k].any
        first_start[node(i)] = min(first_start.get(node(i), i.start), i.start)
    dag = nx.DiGraph()
    dag.add_nodes_from(weight)
    dag.add_edges_from((e.source, e.target) for e in edges if e.source in weight and e.target in weight)
    turns = {node(intervals[k]) for k in work if intervals[k].role is Role.REORIENT}
    for flip in turns:
        for other in weight:
            if other != flip:
                dag.add_edge(*((other, flip) if first_start[other] < first_start[flip] else (flip, other)))
    order = list(nx.topological_sort(dag))
    load_of: dict[str, dict[Node, float]] = {arm: {} for arm in cell.arms}  # each arm's own work per node
    for k in work:
        mine = load_of[intervals[k].arm]
        mine[node(intervals[k])] = mine.get(node(intervals[k]), 0.0) + floors[k].any
    head, tail = _heads_and_tails(dag, order, weight, load_of)
    critical = max((head[n] + weight[n] + tail[n] for n in order), default=0.0)

    arm_bound = 0.0
    for arm in cell.arms:
        if load_of[arm]:
            arm_floors = {k: floors[k] for k in work if intervals[k].arm == arm}
            arm_bound = max(arm_bound, _head_body_tail(load_of[arm], head, tail, arm_floors,
                                                       lambda k: node(intervals[k])))
    total = sum(floors[k].any for k in work)
    sides = _by_side(intervals, work, floors, node, first_start, turns)
    arm_bound = max(arm_bound, total / max(len(cell.arms), 1), sides)
    serial = sum(i.duration for i in intervals if i.role is not Role.HOLDING)
    return ScheduleQuality(makespan, busy, idle, critical, arm_bound, max(critical, arm_bound), serial,
                           _together(intervals))
