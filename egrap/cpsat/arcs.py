"""Each arm's circuit over its units, in the solver's ticks: its nodes, the arcs some schedule may
take, and what each arc's move and each retreat cost."""
from __future__ import annotations

from egrap.cpsat.problem import Problem, Unit
from engine.actions.roles import Role
from engine.geometry import Vec3

SCALE = 1000  # CP-SAT time unit: 1 ms


def ticks(seconds: float) -> int:
    """Seconds in the solver's ticks, rounded."""
    return round(seconds * SCALE)


def as_run(start: float, duration: float) -> int:
    """A length as run, in ticks between its rounded ends (so the run's own times fit the model)."""
    return ticks(start + duration) - ticks(start)


# a circuit's node: a unit; ("home after", unit): the retreat after it; None: the arm's home at the start and end
Node = str | tuple[str, str] | None


def home_after(unit: str) -> Node:
    """The circuit's node of the retreat after ``unit``: the arm at home."""
    return ("home after", unit)


def run_arcs(problem: Problem, arm: str) -> set[tuple[Node, Node]]:
    """The arcs of ``arm``'s circuit that the scheduler's own schedule takes (for the solver's hint)."""
    arcs: set[tuple[Node, Node]] = set()
    here: Node = None
    for unit in sorted((u for u in problem.units.values() if u.arm == arm), key=lambda u: u.start):
        arcs.add((here, unit.name))
        here = unit.name
        if unit.name in problem.retreats:
            arcs.add((here, home_after(unit.name)))
            here = home_after(unit.name)
    arcs.add((here, None))
    return arcs


def node_place(problem: Problem, node: Node, arm: str) -> Vec3:
    """Where an arm stands at a node of its circuit."""
    return problem.units[node].end if isinstance(node, str) else problem.home(arm)


def must_start_before(problem: Problem, v: str, u: str) -> bool:
    """Whether a piece of unit ``u`` waits for a piece of unit ``v`` to end (so ``u`` cannot run
    wholly before ``v``: every piece lasts a while). A unit's first piece comes before its others,
    so what follows any of them follows the first."""
    after_v = problem.reach[problem.units[v].pieces[0].name]
    return any(p.name in after_v for p in problem.units[u].pieces)


def travel_ticks(problem: Problem) -> dict[tuple[Node, str], int]:
    """(where the arm comes from, unit) -> the unit's arrival in ticks, for every arc into it that
    some schedule may take: not from a unit (or the retreat after it) that must wait for it, and not
    from the start where another unit of its arm must go first."""
    travel: dict[tuple[Node, str], int] = {}
    for arm in problem.cell.arms:
        mine = [n for n, u in problem.units.items() if u.arm == arm]
        sources: list[Node] = [None, *mine, *(home_after(u) for u in mine if problem.may_retreat(problem.units[u]))]
        for v in mine:
            for u in sources:
                before = u[1] if isinstance(u, tuple) else u
                if before == v:
                    continue
                if before is None and any(must_start_before(problem, w, v) for w in mine if w != v):
                    continue
                if before is not None and must_start_before(problem, v, before):
                    continue
                travel[(u, v)] = ticks(problem.travel(problem.units[v], node_place(problem, u, arm)))
    return travel


def retreat_ticks(problem: Problem) -> dict[str, int]:
    """unit -> the length of the retreat after it, in ticks (the run's own, as run, so its schedule fits)."""
    units = problem.units
    lengths = {u: ticks(problem.retreat_time(units[u])) for u in units if problem.may_retreat(units[u])}
    return lengths | {u: as_run(r.start, r.duration) for u, r in problem.retreats.items()}


def may_end(problem: Problem, u: str) -> bool:
    """Whether unit ``u`` may be its arm's last: no other unit of its arm waits for it."""
    arm = problem.units[u].arm
    return not any(must_start_before(problem, u, w) for w, unit in problem.units.items() if unit.arm == arm and w != u)


def hold_of(problem: Problem, unit: Unit) -> tuple[str, str]:
    """The holder's wait in ``unit`` and the operation it holds for."""
    operation = next(p.name for p in problem.pieces.values()
                     if p.role is Role.OPERATE and p.name.split("@")[0] == unit.held_operation)
    return next(p.name for p in unit.pieces if p.role is Role.HOLDING), operation


def circuit_arcs(problem: Problem, mine: list[str], travel: dict[tuple[Node, str], int],
                 retreats: dict[str, int]) -> list[tuple[Node, Node]]:
    """The arcs of one arm's circuit (``mine``: its units) that some schedule may take: from its home
    to a unit, between units, to a retreat after a unit (``retreats``: those it may make) and on
    from it, and back home where a unit may be the arm's last (see ``travel_ticks``, ``may_end``)."""
    arcs: list[tuple[Node, Node]] = []
    for v in mine:
        arcs += [(None, v)] if (None, v) in travel else []
        arcs += [(v, None)] if may_end(problem, v) else []
        arcs += [(u, v) for u in mine if (u, v) in travel]
    for u in (u for u in mine if u in retreats):
        arcs.append((u, home_after(u)))
        arcs += [(home_after(u), None)] if may_end(problem, u) else []
        arcs += [(home_after(u), v) for v in mine if (home_after(u), v) in travel]
    return arcs
