"""How good a schedule is: makespan, busy and idle time, a lower bound, the single-arm baseline."""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import networkx as nx

from engine.cell import Cell
from engine.part_graph import Edge
from engine.roles import Role
from engine.timeline import Interval

Node = str | tuple[str, float]  # a part id, or a reorientation: (its name, its start)


@dataclass(frozen=True)
class ScheduleQuality:
    makespan: float
    busy: Mapping[str, float]
    idle: Mapping[str, float]
    critical_path: float
    max_arm_load: float
    lower_bound: float
    serial: float  # the same work done one action at a time

    @property
    def ratio(self) -> float:
        """Makespan over the lower bound (1.0 means provably optimal)."""
        return self.makespan / self.lower_bound if self.lower_bound else 1.0

    @property
    def speedup(self) -> float:
        return self.serial / self.makespan if self.makespan else 1.0

    def rows(self) -> list[tuple[str, str]]:
        rows = [("makespan", f"{self.makespan:.1f} s")]
        for arm in self.busy:
            share = self.busy[arm] / self.makespan if self.makespan else 0.0
            rows.append((f"{arm} busy / idle", f"{self.busy[arm]:.1f} s / {self.idle[arm]:.1f} s ({share:.0%} busy)"))
        rows += [("critical path", f"{self.critical_path:.1f} s"),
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


def measure_quality(intervals: Iterable[Interval], edges: Iterable[Edge], cell: Cell) -> ScheduleQuality:
    """Quality of a finished run; the bound holds for the run's own action durations.

    Each part (and each flip) is a node weighted by its own work; the graph's edges and the
    flips order the nodes. The bound is the larger of the critical path and, for each arm,
    the earliest its work can start + its load + the least work that must follow it.
    """
    intervals = list(intervals)
    makespan = max((i.end for i in intervals), default=0.0)
    busy = {arm: sum(i.duration for i in intervals if i.arm == arm) for arm in cell.arms}
    idle = {arm: makespan - busy[arm] for arm in cell.arms}
    work = [i for i in intervals if _counts(i)]

    def node(i: Interval) -> Node:
        return (i.action, i.start) if i.role is Role.REORIENT or i.part is None else i.part

    weight: dict[Node, float] = {}
    arms_of: dict[Node, set[str]] = {}
    for i in work:
        weight[node(i)] = weight.get(node(i), 0.0) + i.duration
        arms_of.setdefault(node(i), set()).add(i.arm)
    dag = nx.DiGraph()
    dag.add_nodes_from(weight)
    dag.add_edges_from((e.source, e.target) for e in edges if e.source in weight and e.target in weight)
    first_start: dict[Node, float] = {}
    for i in work:
        first_start[node(i)] = min(first_start.get(node(i), i.start), i.start)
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
            load = sum(i.duration for i in work if i.arm == arm)
            arm_bound = max(arm_bound, min(head[n] for n in mine) + load + min(tail[n] for n in mine))
    total = sum(i.duration for i in work)
    arm_bound = max(arm_bound, total / max(len(cell.arms), 1))
    serial = sum(i.duration for i in intervals if not _is_wait(i))
    return ScheduleQuality(makespan, busy, idle, critical, arm_bound, max(critical, arm_bound), serial)
