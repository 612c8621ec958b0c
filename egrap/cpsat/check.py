"""The scheduler's own schedule against the model: every rule and bound the model keeps, checked on
the run as it ran (``solve`` then starts from that schedule)."""
from __future__ import annotations

import itertools

from egrap.cpsat.arcs import SCALE, hold_of, ticks
from egrap.cpsat.bounds import implied_bounds
from egrap.cpsat.problem import Problem, Unit
from egrap.cpsat.sweeps import Sweep, clash, standing_clash, trapping, waiting_sweep, waits

TOLERANCE = 1e-6  # s, when checking the scheduler's own schedule against the model


def schedule_violations(problem: Problem) -> list[str]:
    """Where the scheduler's own schedule breaks the model (empty: the model admits it)."""
    found = []
    pieces = problem.pieces
    for unit in problem.units.values():
        if unit.may_wait:
            continue  # its arm may wait between two pieces: each wait is a standing stretch, below
        for one, two in itertools.pairwise(unit.pieces):
            if abs(two.start - (one.start + one.duration)) > TOLERANCE:
                found.append(f"{two.name} does not follow {one.name} at once")
    # each arm's standing stretches as run: (start, end, sweep, before, after, what the arm does)
    spans: list[tuple[float, float, Sweep, Unit | None, Unit | None, str]] = []
    moving: list[tuple[float, float, Sweep]] = []
    for piece in pieces.values():
        if piece.boxes:
            moving.append((piece.start, piece.start + piece.duration, Sweep("piece", piece.arm, piece.boxes,
                                                                            piece=piece)))
    end_of_run = problem.scheduler_makespan
    for arm in problem.cell.arms:
        mine = sorted((u for u in problem.units.values() if u.arm == arm), key=lambda u: u.start)
        here, free_since, before = problem.home(arm), 0.0, None
        for nxt in [*mine, None]:  # the next unit, None after the last
            until = nxt.start if nxt is not None else end_of_run
            if until < free_since - TOLERANCE:
                found.append(f"{nxt.name if nxt else arm} starts before its arm is free")
            spans.append((free_since, until, Sweep("standing", arm, problem.standing(arm, here)), before, nxt,
                          "stands idle"))
            if nxt is None:
                break
            first = nxt.pieces[0]
            if abs(first.own + problem.travel(nxt, here) - first.duration) > TOLERANCE:
                found.append(f"{first.name}: its arrival from where its arm stood is not the one it had")
            transit = problem.transit(nxt, here)
            if transit:
                moving.append((first.start, first.start + first.duration,
                               Sweep("transit", arm, transit, unit=nxt, start=here)))
            last = nxt.pieces[-1]
            here, free_since, before = nxt.end, last.start + last.duration, nxt
            retreat = problem.retreats.get(nxt.name)
            if retreat is not None:
                if abs(retreat.duration - problem.retreat_time(nxt)) > TOLERANCE:
                    found.append(f"the retreat after {nxt.name} takes {retreat.duration:.3f} s, not the "
                                 f"model's {problem.retreat_time(nxt):.3f} s")
                spans.append((free_since, retreat.start, Sweep("standing", arm, problem.standing(arm, here)),
                              nxt, None, "stands idle"))
                moving.append((retreat.start, retreat.start + retreat.duration,
                               Sweep("retreat", arm, problem.retreat_boxes(nxt), unit=nxt)))
                here, free_since, before = problem.home(arm), retreat.start + retreat.duration, None
        for unit, one, two in waits(problem, arm):
            spans.append((one.start + one.duration, two.start, waiting_sweep(problem, one), unit, unit,
                          f"waits after {one.name}"))
    bounds = implied_bounds(problem)
    for name, piece in pieces.items():  # the redundant bounds hold for it too
        if ticks(piece.start) < bounds.head[name]:
            found.append(f"{name} starts at {piece.start:.3f} s, before its implied earliest start "
                         f"{bounds.head[name] / SCALE:.3f} s")
        if ticks(piece.start + piece.duration) + bounds.tail[name] > ticks(end_of_run):
            found.append(f"{name} ends {end_of_run - piece.start - piece.duration:.3f} s before the run does, "
                         f"less than its implied tail {bounds.tail[name] / SCALE:.3f} s")
    if bounds.makespan > ticks(end_of_run):
        found.append(f"the run lasts {end_of_run:.3f} s, less than the implied bound {bounds.makespan / SCALE:.3f} s")
    for a, b in problem.after:
        gap = pieces[b].start - (pieces[a].start + pieces[a].duration)
        if gap < -TOLERANCE:
            found.append(f"{b} starts {gap:+.3f} s after {a} ends")
    for unit in problem.units.values():
        if unit.holds:
            wait, operation = (pieces[n] for n in hold_of(problem, unit))
            if wait.start > operation.start + TOLERANCE or \
                    wait.start + wait.duration < operation.start + operation.duration - TOLERANCE:
                found.append(f"{wait.name} does not cover {operation.name}")
    for first, later, trap in trapping(problem):
        if _overlap(trap.start, trap.start + trap.duration, first.start, later.start):
            found.append(f"{trap.name} runs after {first.name} starts and before {later.name} does, though a "
                         f"failure of it could leave its arm where neither arm can go on")
    for a, b in problem.conflicts:
        x, y = pieces[a], pieces[b]
        if _overlap(x.start, x.start + x.duration, y.start, y.start + y.duration):
            found.append(f"{a} and {b} share workspace and overlap in time")
    for (s1, e1, m1), (s2, e2, m2) in itertools.combinations(moving, 2):
        if m1.kind == m2.kind == "piece":
            continue  # the fixed conflicts, above
        if _overlap(s1, e1, s2, e2) and clash(problem, m1, m2):
            found.append(f"{_label(m1)} and {_label(m2)} share workspace and overlap in time")
    for s1, e1, stand, before, after, what in spans:
        for s2, e2, mover in moving:
            if _overlap(s1, e1, s2, e2) and standing_clash(stand, before, after, mover):
                found.append(f"{_label(mover)} sweeps where arm '{stand.arm}' {what} ({s1:.3f}-{e1:.3f} s)")
    return found


def _overlap(s1: float, e1: float, s2: float, e2: float) -> bool:
    return s1 < e2 - TOLERANCE and s2 < e1 - TOLERANCE


def _label(sweep: Sweep) -> str:
    if sweep.piece is not None:
        return sweep.piece.name
    assert sweep.unit is not None
    return f"the {sweep.kind} of {sweep.unit.name}"
