"""The model's variables, each hinted with the run's own value: every piece's start, length, end and
interval, every unit's arrival, every arc of each arm's circuits, every optional retreat, the makespan."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from egrap.cpsat.arcs import Node, as_run, circuit_arcs, home_after, retreat_ticks, run_arcs, ticks, travel_ticks
from egrap.cpsat.problem import Problem
from engine.actions.roles import Role

if TYPE_CHECKING:
    from ortools.sat.python.cp_model import CpModel


@dataclass
class Variables:
    """The variables of one problem's model, by piece, unit and arc (OR-Tools' variables are typed
    ``Any``: it is imported only when a model is built)."""

    model: CpModel
    problem: Problem
    travel: dict[tuple[Node, str], int]   # (where the arm comes from, unit) -> its arrival, in ticks
    retreat_ticks: dict[str, int]         # unit -> the length of the retreat after it
    horizon: int
    makespan: Any
    by_arm: dict[str, list[str]] = field(default_factory=dict)  # arm -> its units
    start: dict[str, Any] = field(default_factory=dict)    # by piece
    end: dict[str, Any] = field(default_factory=dict)
    size: dict[str, Any] = field(default_factory=dict)
    interval: dict[str, Any] = field(default_factory=dict)
    arrival: dict[str, Any] = field(default_factory=dict)  # by unit
    lit: dict[tuple[Node, Node], Any] = field(default_factory=dict)  # a circuit's arc: taken or not
    stays: dict[str, Any] = field(default_factory=dict)    # unit -> no retreat after it (the circuit's self-loop)
    retreat: dict[str, Any] = field(default_factory=dict)  # unit -> the retreat's interval (present when made)
    r_start: dict[str, Any] = field(default_factory=dict)
    r_end: dict[str, Any] = field(default_factory=dict)

    def first(self, unit: str) -> str:
        """The name of ``unit``'s first piece (the one that arrives)."""
        return self.problem.units[unit].pieces[0].name

    def last(self, unit: str) -> str:
        """The name of ``unit``'s last piece."""
        return self.problem.units[unit].pieces[-1].name

    def makes_retreat(self, unit: str) -> Any:
        """The literal of the retreat after ``unit`` being made."""
        return self.lit[(unit, home_after(unit))]


def make_variables(model: CpModel, problem: Problem) -> Variables:
    """Every variable of ``problem``'s model, on ``model``; its horizon fits every piece, retreat and
    longest arrival one after another, and the run's own schedule (waits and all)."""
    travel = travel_ticks(problem)
    retreats = retreat_ticks(problem)  # the run's own lengths, as run: its schedule fits the model
    longest_arrivals = sum(max(t for (_, w), t in travel.items() if w == v) for v in problem.units)
    horizon = max(sum(ticks(p.duration) for p in problem.pieces.values()) + sum(retreats.values())
                  + longest_arrivals + 1, ticks(problem.scheduler_makespan) + 1)
    variables = Variables(model, problem, travel, retreats, horizon, model.new_int_var(0, horizon, "makespan"),
                          by_arm={arm: [] for arm in problem.cell.arms})
    for name, unit in problem.units.items():
        variables.by_arm[unit.arm].append(name)
    _pieces(variables)
    for arm, mine in variables.by_arm.items():
        _circuit(variables, arm, mine)
    return variables


def _pieces(v: Variables) -> None:
    """Each unit's arrival and each piece's interval: a unit's first piece lasts its arrival plus its
    own time (``constraints`` ties them), the holder's wait as long as it must, any other its length as run."""
    model, problem = v.model, v.problem
    for name, unit in problem.units.items():
        options = [t for (_, w), t in v.travel.items() if w == name]
        v.arrival[name] = model.new_int_var(min(options), max(options), f"arrival {name}")
        for n, piece in enumerate(unit.pieces):
            s = model.new_int_var(0, v.horizon, f"s {piece.name}")
            d: Any = as_run(piece.start, piece.duration)
            if n == 0 or piece.role is Role.HOLDING:
                d = model.new_int_var(0, v.horizon, f"d {piece.name}")
            e = model.new_int_var(0, v.horizon, f"e {piece.name}")
            v.start[piece.name], v.end[piece.name], v.size[piece.name] = s, e, d
            v.interval[piece.name] = model.new_interval_var(s, d, e, f"i {piece.name}")
            model.add_hint(s, ticks(piece.start))


def _circuit(v: Variables, arm: str, mine: list[str]) -> None:
    """The literal of each arc of the arm's circuit that some schedule may take, and each retreat it
    may make, present when its arc is taken."""
    model, problem = v.model, v.problem
    hinted = run_arcs(problem, arm)
    for a, b in circuit_arcs(problem, mine, v.travel, v.retreat_ticks):
        literal = v.lit[(a, b)] = model.new_bool_var(f"{a}->{b}")
        model.add_hint(literal, (a, b) in hinted)
    for u in (u for u in mine if u in v.retreat_ticks):
        r_start = v.r_start[u] = model.new_int_var(0, v.horizon, f"s retreat {u}")
        v.r_end[u] = model.new_int_var(0, v.horizon, f"e retreat {u}")
        v.retreat[u] = model.new_optional_interval_var(r_start, v.retreat_ticks[u], v.r_end[u], v.makes_retreat(u),
                                                       f"retreat {u}")
        if u in problem.retreats:
            model.add_hint(r_start, ticks(problem.retreats[u].start))
        v.stays[u] = model.new_bool_var(f"no retreat after {u}")
        model.add_hint(v.stays[u], u not in problem.retreats)
