"""How good a schedule is: makespan, busy and idle time, a lower bound, the single-arm baseline."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import networkx as nx

from engine.cell import Cell
from engine.part_graph import Edge
from engine.timeline import Interval

DEVICE = "device"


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
                 ("largest arm load", f"{self.max_arm_load:.1f} s"),
                 ("lower bound", f"{self.lower_bound:.1f} s"),
                 ("makespan / bound", f"{self.ratio:.3f}"),
                 ("single-arm baseline", f"{self.serial:.1f} s"),
                 ("speed-up", f"{self.speedup:.2f}x")]
        return rows


def _is_wait(interval: Interval) -> bool:
    return interval.action.endswith("/holding")


def measure_quality(intervals: Iterable[Interval], edges: Iterable[Edge], cell: Cell) -> ScheduleQuality:
    """Quality of a finished run; the bound holds for the run's own action durations."""
    intervals = list(intervals)
    makespan = max((i.end for i in intervals), default=0.0)
    busy = {arm: sum(i.duration for i in intervals if i.arm == arm) for arm in cell.arms}
    idle = {arm: makespan - busy[arm] for arm in cell.arms}
    work = [i for i in intervals if not _is_wait(i)]

    # critical path: each part's own work on its operating arm, in the graph's order, sides in turn
    weight: dict[str, float] = {}
    for i in work:
        if i.category != "hold" or i.template == "hold":  # the grip delays the operation; the release does not
            key = i.part if i.part is not None else f"{DEVICE}@{i.start}"
            weight[key] = weight.get(key, 0.0) + i.duration
    dag = nx.DiGraph()
    dag.add_nodes_from(weight)
    dag.add_edges_from((e.source, e.target) for e in edges if e.source in weight and e.target in weight)
    flips = sorted((k for k in weight if k.startswith(f"{DEVICE}@")), key=lambda k: float(k.split("@")[1]))
    for flip in flips:
        at = float(flip.split("@")[1])
        for part in weight:
            if part in flips:
                continue
            first = min(i.start for i in work if i.part == part)
            if first < at:
                dag.add_edge(part, flip)
            else:
                dag.add_edge(flip, part)
    critical = _longest(dag, weight)

    holders = {}
    for i in work:
        holders.setdefault(i.capability, set()).update(a.name for a in cell.arms_with(i.capability))
    single = {arm: sum(i.duration for i in work if holders[i.capability] == {arm}) for arm in cell.arms}
    total = sum(i.duration for i in work)
    max_load = max(max(single.values(), default=0.0), total / max(len(cell.arms), 1))
    return ScheduleQuality(makespan, busy, idle, critical, max_load, max(critical, max_load), total)


def _longest(dag: nx.DiGraph, weight: Mapping[str, float]) -> float:
    best: dict[str, float] = {}
    for node in nx.topological_sort(dag):
        best[node] = weight[node] + max((best[p] for p in dag.predecessors(node)), default=0.0)
    return max(best.values(), default=0.0)
