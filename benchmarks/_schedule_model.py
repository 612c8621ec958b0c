"""An exact CP-SAT model of a dual-arm run, with travel, read off the run's own data.

Not a benchmark itself: ``bench_schedule_optimality.py`` and ``tests/test_lower_bound.py`` share it.
Importable as ``_schedule_model`` (from a benchmark) and as ``benchmarks._schedule_model`` (tests).

What it keeps of the scheduler's rules (``docs/benchmarks.md`` lists where it is looser):

* every action on the arm that ran it; each action's time is its *arrival* (the move from where
  the arm was, ``engine.travel``: the kinematic executor's own motion model) plus the rest, which
  no order changes;
* a *unit* is what an arm does without a choice in between: a job (a part's next actions on one
  arm, back to back: unscrew, then drop the screw held on the bit) or the holding arm's take /
  hold / let-go round a held operation, or the flip. Per arm, the units form one sequence (a
  CP-SAT circuit from the arm's home); a unit's arrival is the travel from the end of the unit
  before it (from home for the first);
* a part's actions run in order; part edges (``RunResult.edges``): the target's first activity
  (for a held action, the take) starts after the source's last action ends;
* hold-operate: the take ends before the operation starts, the holder lets go when it ends;
* workspaces: two actions of different arms whose own boxes (``engine.workspace``; the fixed move
  inside a job included) overlap do not overlap in time, except a held part's actions and its hold;
* the flip: after everything of the first side, before everything of the second.
"""
from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from graphlib import TopologicalSorter
from typing import Any

from engine.actions import Action
from engine.cell import Cell
from engine.geometry import Vec3
from engine.pack_model import Pack
from engine.roles import Role
from engine.scene import Scene
from engine.scheduler import RunResult
from engine.timeline import Interval
from engine.travel import arrival_time, end_pose
from engine.workspace import Box, action_boxes, action_space, any_overlap

SCALE = 1000  # CP-SAT time unit: 1 ms
TOLERANCE = 1e-6  # s, when checking the scheduler's own schedule against the model


@dataclass
class Piece:
    """One interval of the run: an action (or the holder's wait), its place in its unit."""

    name: str
    arm: str
    part: str | None
    side: str | None
    role: Role
    duration: float   # as run (simulated)
    start: float      # as run
    boxes: tuple[Box, ...]
    own: float = 0.0  # the duration less the arrival, for the first action of a unit


@dataclass
class Unit:
    """What one arm does with no choice in between; ``pieces`` in order, the first one arrives."""

    name: str
    arm: str
    pieces: list[Piece]
    first: Action | None       # the action whose move onto it depends on the order
    end: Vec3                  # where the arm is when the unit ends
    held_operation: str | None = None  # for a holder's unit: the operation it holds for

    @property
    def start(self) -> float:
        return self.pieces[0].start


@dataclass
class Problem:
    name: str
    cell: Cell
    units: dict[str, Unit]
    pieces: dict[str, Piece]
    after: list[tuple[str, str]]        # (a, b): piece b starts after piece a ends
    conflicts: list[tuple[str, str]]    # pieces that must not overlap in time
    actions: int                        # part actions (flips and holds not counted)
    flips: int
    scheduler_makespan: float
    unit_of: dict[str, str] = field(default_factory=dict)  # piece -> its unit

    def travel(self, unit: Unit, start: Vec3) -> float:
        """The arrival of ``unit`` when its arm comes from ``start``."""
        if unit.first is None:
            return 0.0
        return arrival_time(self.cell, self.cell.arms[unit.arm], unit.first, start)


def _continues(previous: Interval, interval: Interval, action: Action, previous_action: Action) -> bool:
    """The scheduler's job rule, read on its own: the same part's next action, same capability, no
    hold, right after a success."""
    return (previous.outcome == "success" and previous.part is not None and previous.part == interval.part
            and previous.role is Role.OPERATE and interval.role is Role.OPERATE and action.hold is None
            and action.capability == previous_action.capability)


def build_problem(name: str, pack: Pack, cell: Cell, scene: Scene, run: RunResult) -> Problem:
    """The model's data, read off the run (durations, arms, edges, poses) and the scene (sides)."""
    if any(i.outcome != "success" for i in run.intervals):
        raise RuntimeError("the run has failed tries: not modelled")
    if len(run.moves) != len(run.intervals):
        raise RuntimeError("the run carries no moves")
    parts = {p.id: p for p in scene.instances}
    order = sorted(range(len(run.intervals)), key=lambda k: (run.intervals[k].start, run.intervals[k].arm))
    pieces: dict[str, Piece] = {}
    units: dict[str, Unit] = {}
    unit_of: dict[str, str] = {}
    last: dict[str, tuple[Interval, Action, Unit]] = {}  # arm -> its last action, and its unit
    holds_open: dict[str, Unit] = {}  # held operation -> the holder's unit
    for k in order:
        iv, move = run.intervals[k], run.moves[k]
        side = pack.side_of(parts[iv.part].label) if iv.part is not None else None
        name_k = f"{iv.action}@{iv.start:.6f}"
        if move is None:  # the holder's wait
            unit = holds_open[iv.held]  # type: ignore[index]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start, unit.pieces[0].boxes)
            unit.pieces.append(piece)
            pieces[name_k], unit_of[name_k] = piece, unit.name
            continue
        action, start_pose = move
        tool = cell.arms[iv.arm].tool
        arm = cell.arms[iv.arm]
        previous = last.get(iv.arm)
        if iv.role is Role.LET_GO:
            unit = holds_open.pop(iv.held)  # type: ignore[arg-type]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_space(action, start_pose, tool, cell.margin))
            unit.end = end_pose(action, start_pose)
        elif previous is not None and _continues(previous[0], iv, action, previous[1]):
            unit = previous[2]
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_space(action, start_pose, tool, cell.margin))
            unit.end = end_pose(action, start_pose)
        else:
            own = iv.duration - arrival_time(cell, arm, action, start_pose)
            piece = Piece(name_k, iv.arm, iv.part, side, iv.role, iv.duration, iv.start,
                          action_boxes((action,), tool, cell.margin), own)
            unit = Unit(name_k, iv.arm, [], action, end_pose(action, start_pose))
            units[unit.name] = unit
            if iv.role is Role.TAKE_HOLD:
                unit.held_operation = iv.held
                holds_open[iv.held] = unit  # type: ignore[index]
        unit.pieces.append(piece)
        pieces[name_k], unit_of[name_k] = piece, unit.name
        last[iv.arm] = (iv, action, unit)

    by_action = {p.name.split("@")[0]: p.name for p in pieces.values() if p.role is Role.OPERATE}
    chains: dict[str, list[Piece]] = {}
    for piece in pieces.values():
        if piece.part is not None and piece.role is not Role.HOLDING:
            chains.setdefault(piece.part, []).append(piece)
    after: list[tuple[str, str]] = []
    for unit in units.values():
        for a, b in itertools.pairwise(unit.pieces):
            after.append((a.name, b.name))
        if unit.held_operation is not None:
            take, op = unit.pieces[0].name, by_action[unit.held_operation]
            after.append((take, op))
    for chain in chains.values():
        chain.sort(key=lambda p: p.start)
        operations = [p for p in chain if p.role is Role.OPERATE]
        for a, b in itertools.pairwise(operations):
            after.append((a.name, b.name))
    for edge in run.edges:
        source = [p for p in chains[edge.source] if p.role is Role.OPERATE][-1]
        for target in chains[edge.target]:
            after.append((source.name, target.name))
    flips = [p for p in pieces.values() if p.role is Role.REORIENT]
    if len(flips) > 1:
        raise RuntimeError("more than one reorientation: not modelled")
    first_side = scene.side or pack.layers[0].side
    for flip in flips:
        for piece in pieces.values():
            if piece.side is not None:
                after.append((piece.name, flip.name) if piece.side == first_side else (flip.name, piece.name))

    reach = _closure(pieces, after)

    def together(a: Piece, b: Piece) -> bool:
        """The holder and the operating arm work one part together (hold-operate): its hold's
        pieces and that part's actions share space by design."""
        return a.part is not None and a.part == b.part and (a.role.is_hold or b.role.is_hold)

    names = sorted(n for n in pieces if pieces[n].boxes)
    conflicts = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
                 if pieces[a].arm != pieces[b].arm and b not in reach[a] and a not in reach[b]
                 and not together(pieces[a], pieces[b]) and any_overlap(pieces[a].boxes, pieces[b].boxes)]
    actions = sum(1 for p in pieces.values() if p.role is Role.OPERATE)
    return Problem(name, cell, units, pieces, after, conflicts, actions, len(flips), run.makespan, unit_of)


def _closure(pieces: dict[str, Piece], after: Sequence[tuple[str, str]]) -> dict[str, set[str]]:
    """For each piece, every piece the precedences keep from starting before it ends."""
    successors: dict[str, set[str]] = {name: set() for name in pieces}
    for a, b in after:
        successors[a].add(b)
    reach: dict[str, set[str]] = {}
    for name in TopologicalSorter(successors).static_order():  # successors come first
        reach[name] = set().union(*({nxt} | reach[nxt] for nxt in successors[name]))
    return reach


# -- the scheduler's own schedule against the model ---------------------------------------------
def schedule_violations(problem: Problem) -> list[str]:
    """Where the scheduler's own schedule breaks the model (empty: the model admits it)."""
    found = []
    pieces = problem.pieces
    for unit in problem.units.values():
        for a, b in itertools.pairwise(unit.pieces):
            if abs(b.start - (a.start + a.duration)) > TOLERANCE:
                found.append(f"{b.name} does not follow {a.name} at once")
    by_arm: dict[str, list[Unit]] = {}
    for unit in problem.units.values():
        by_arm.setdefault(unit.arm, []).append(unit)
    for arm, mine in by_arm.items():
        mine.sort(key=lambda u: u.start)
        here = problem.cell.arms[arm].home
        for unit in mine:
            first = unit.pieces[0]
            if abs(first.own + problem.travel(unit, here) - first.duration) > TOLERANCE:
                found.append(f"{first.name}: its arrival from the unit before is not the one it had")
            here = unit.end
    for a, b in problem.after:
        gap = pieces[b].start - (pieces[a].start + pieces[a].duration)
        if gap < -TOLERANCE:
            found.append(f"{b} starts {gap:+.3f} s after {a} ends")
    for a, b in problem.conflicts:
        x, y = pieces[a], pieces[b]
        if x.start < y.start + y.duration - TOLERANCE and y.start < x.start + x.duration - TOLERANCE:
            found.append(f"{a} and {b} share workspace and overlap in time")
    return found


# -- the exact model ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Solution:
    status: str
    best: float | None   # s: the best makespan found
    bound: float         # s: the best proven lower bound
    seconds: float       # solver wall time

    @property
    def optimal(self) -> bool:
        return self.status == "OPTIMAL"


def _ticks(seconds: float) -> int:
    return round(seconds * SCALE)


def solve(problem: Problem, time_limit: float, workers: int, seed: int) -> Solution:
    """Minimise the makespan of ``problem`` with CP-SAT (times rounded to 1 ms)."""
    from ortools.sat.python import cp_model

    model = cp_model.CpModel()
    pieces, units = problem.pieces, problem.units
    travel: dict[tuple[str | None, str], int] = {}  # (unit before or None for home, unit) -> ticks
    by_arm: dict[str, list[str]] = {}
    for name, unit in units.items():
        by_arm.setdefault(unit.arm, []).append(name)
    for arm, mine in by_arm.items():
        home = problem.cell.arms[arm].home
        for v in mine:
            travel[(None, v)] = _ticks(problem.travel(units[v], home))
            for u in mine:
                if u != v:
                    travel[(u, v)] = _ticks(problem.travel(units[v], units[u].end))
    horizon = sum(_ticks(p.duration) for p in pieces.values()) + sum(
        max(t for (u, w), t in travel.items() if w == v) for v in units) + 1
    start: dict[str, Any] = {}
    end: dict[str, Any] = {}
    interval: dict[str, Any] = {}
    arrival: dict[str, Any] = {}
    for name, unit in units.items():
        options = [t for (u, w), t in travel.items() if w == name]
        arrival[name] = model.new_int_var(min(options), max(options), f"arrival {name}")
        previous_end = None
        for n, piece in enumerate(unit.pieces):
            s = model.new_int_var(0, horizon, f"s {piece.name}")
            if n == 0:
                size: Any = model.new_int_var(0, horizon, f"d {piece.name}")
                model.add(size == arrival[name] + _ticks(piece.own))
            elif piece.role is Role.HOLDING:
                size = model.new_int_var(0, horizon, f"d {piece.name}")
            else:
                size = _ticks(piece.duration)
            e = model.new_int_var(0, horizon, f"e {piece.name}")
            if previous_end is not None:
                model.add(s == previous_end)
            start[piece.name], end[piece.name] = s, e
            interval[piece.name] = model.new_interval_var(s, size, e, f"i {piece.name}")
            model.add_hint(s, _ticks(piece.start))
            previous_end = e
    for unit in units.values():
        if unit.held_operation is not None:  # the wait ends, and the let-go starts, with the operation
            operation = next(p.name for p in pieces.values()
                             if p.role is Role.OPERATE and p.name.split("@")[0] == unit.held_operation)
            wait = next(p.name for p in unit.pieces if p.role is Role.HOLDING)
            model.add(end[wait] == end[operation])
            model.add(start[wait] <= start[operation])
    for mine in by_arm.values():
        index = {u: k + 1 for k, u in enumerate(mine)}
        arcs = []
        for v in mine:
            first = units[v].pieces[0].name
            lit = model.new_bool_var(f"home->{v}")
            arcs.append((0, index[v], lit))
            model.add(arrival[v] == travel[(None, v)]).only_enforce_if(lit)
            lit = model.new_bool_var(f"{v}->home")
            arcs.append((index[v], 0, lit))
            for u in mine:
                if u == v:
                    continue
                lit = model.new_bool_var(f"{u}->{v}")
                arcs.append((index[u], index[v], lit))
                model.add(start[first] >= end[units[u].pieces[-1].name]).only_enforce_if(lit)
                model.add(arrival[v] == travel[(u, v)]).only_enforce_if(lit)
        model.add_circuit(arcs)
        spans = []
        for u in mine:
            first, last = start[units[u].pieces[0].name], end[units[u].pieces[-1].name]
            span = model.new_int_var(0, horizon, f"span {u}")
            spans.append(model.new_interval_var(first, span, last, f"span {u}"))
        model.add_no_overlap(spans)
    for a, b in problem.after:
        model.add(start[b] >= end[a])
    for a, b in problem.conflicts:
        model.add_no_overlap([interval[a], interval[b]])
    makespan = model.new_int_var(0, horizon, "makespan")
    for name in pieces:
        model.add(makespan >= end[name])
    model.minimize(makespan)

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = seed
    status = solver.solve(model)
    found = status in (cp_model.OPTIMAL, cp_model.FEASIBLE)
    return Solution(solver.status_name(status), solver.objective_value / SCALE if found else None,
                    solver.best_objective_bound / SCALE, solver.wall_time)
