"""The model's rules, one method per family: timing, holds, part order, each arm's circuit and the
tools it carries, the workspaces of moving arms, arms standing idle, arms waiting inside a job, and the guard against a
failure trapping an arm. ``implied`` adds the redundant constraints for the bound."""
from __future__ import annotations

import itertools
from typing import Any

from egrap.cpsat.arcs import Node, as_run, hold_of, home_after, node_place, run_arcs, ticks
from egrap.cpsat.problem import same_place
from egrap.cpsat.sweeps import (
    Sweep,
    clash,
    covered,
    in_the_way,
    moving_sweeps,
    standing_clash,
    trapping,
    waiting_sweep,
    waits,
)
from egrap.cpsat.variables import Variables
from engine.actions.roles import Role
from engine.geometry import Vec3


class Constraints:
    """Adds the rules to the model of ``variables``."""

    def __init__(self, variables: Variables):
        self.v = variables
        self.model = variables.model
        self.problem = variables.problem

    def add_all(self) -> None:
        """Every family, in turn."""
        self.timing()
        self.holds()
        self.part_order()
        for arm, mine in self.v.by_arm.items():
            if mine:
                self.circuit(arm, mine)
                self.tools(arm, mine)
        moving = self.moving()
        self.workspaces(moving)
        for arm, mine in self.v.by_arm.items():
            others = [(sweep, iv) for sweep, iv in moving if sweep.arm != arm]
            self.idle(arm, mine, others)
            self.waiting(arm, others)
        self.guarded()

    def timing(self) -> None:
        """A unit's first piece lasts its arrival plus its own time; its pieces run back to back, or,
        where it ``may_wait``, one after another (by ``part_order``); every piece ends in the run."""
        v, model, problem = self.v, self.model, self.problem
        came_from = {b: a for arm in v.by_arm for a, b in run_arcs(problem, arm) if isinstance(b, str)}
        for name, unit in problem.units.items():
            first = unit.pieces[0]
            own = as_run(first.start, first.duration) - v.travel[(came_from[name], name)]
            model.add(v.size[first.name] == v.arrival[name] + own)
            for one, two in itertools.pairwise(unit.pieces):
                if not unit.may_wait:
                    model.add(v.start[two.name] == v.end[one.name])
            for piece in unit.pieces:
                model.add(v.makespan >= v.end[piece.name])

    def holds(self) -> None:
        """The holder holds from before the operation starts to its end, or later."""
        v = self.v
        for unit in self.problem.units.values():
            if unit.held_operation is not None:
                wait, operation = hold_of(self.problem, unit)
                self.model.add(v.end[wait] >= v.end[operation])
                self.model.add(v.start[wait] <= v.start[operation])

    def part_order(self) -> None:
        """Each precedence of ``Problem.after``: the later piece starts after the earlier one ends."""
        for a, b in self.problem.after:
            self.model.add(self.v.start[b] >= self.v.end[a])

    def circuit(self, arm: str, mine: list[str]) -> None:
        """The arm's units form one circuit from its home, each maybe followed by its retreat: an arc
        taken orders its two ends and sets the arrival of the unit it enters; the arm's units and
        retreats never overlap."""
        v, model = self.v, self.model
        index: dict[Node, int] = {None: 0}
        for k, u in enumerate(mine):
            index[u] = k + 1
            if u in v.retreat_ticks:
                index[home_after(u)] = len(mine) + 1 + k
        arcs = [(index[a], index[b], literal) for (a, b), literal in v.lit.items() if a in index and b in index]
        arcs += [(index[home_after(u)], index[home_after(u)], v.stays[u]) for u in mine if u in v.stays]
        for (a, b), literal in v.lit.items():
            if not isinstance(b, str) or b not in mine:
                continue
            model.add(v.arrival[b] == v.travel[(a, b)]).only_enforce_if(literal)
            if isinstance(a, str):
                model.add(v.start[v.first(b)] >= v.end[v.last(a)]).only_enforce_if(literal)
            elif a is not None:
                model.add(v.start[v.first(b)] >= v.r_end[a[1]]).only_enforce_if(literal)
        for u in (u for u in mine if u in v.retreat):
            model.add(v.r_start[u] >= v.end[v.last(u)]).only_enforce_if(v.makes_retreat(u))
            model.add(v.makespan >= v.r_end[u]).only_enforce_if(v.makes_retreat(u))
        model.add_circuit(arcs)
        spans = []
        for u in mine:
            span = model.new_int_var(0, v.horizon, f"span {u}")
            spans.append(model.new_interval_var(v.start[v.first(u)], span, v.end[v.last(u)], f"span {u}"))
        model.add_no_overlap([*spans, *(v.retreat[u] for u in mine if u in v.retreat)])

    def tools(self, arm: str, mine: list[str]) -> None:
        """Tool possession, as ``engine.audit.checks`` has it: an arm carries into a unit the tool it
        carried out of the unit before (through a retreat after it), or its ``mounted_tool`` into its
        first; a tool change (a unit of its own) mounts its tool, every other unit keeps the one it
        came with, and each of its pieces that needs a rack tool (its template's, a hold's) runs with
        that tool on. So the model may move a change, but not run work before it that needs its tool."""
        problem, model, v = self.problem, self.model, self.v
        cell = problem.cell
        rack = sorted(tool for tool in cell.tool_slots() if cell.can_mount(arm, tool))
        if not rack:
            return
        code = {tool: k for k, tool in enumerate([None, *rack])}
        carried_in = {u: model.new_int_var(0, len(rack), f"tool into {u}") for u in mine}
        carried_out: dict[str, Any] = {}
        for u in mine:
            pieces = problem.units[u].pieces
            change = next((p.interval.tool for p in pieces if p.role is Role.TOOL_CHANGE), None)
            carried_out[u] = code[change] if change is not None else carried_in[u]
            for piece in pieces:
                if change is None and piece.interval.tool in rack:
                    model.add(carried_in[u] == code[piece.interval.tool])
        mounted = code[cell.arms[arm].mounted_tool]
        for (a, b), literal in v.lit.items():
            if isinstance(b, str) and b in carried_in:
                before = mounted if a is None else carried_out[a if isinstance(a, str) else a[1]]
                model.add(carried_in[b] == before).only_enforce_if(literal)

    def _any_of(self, literals: list[Any], label: str) -> Any:
        """A literal true exactly when one of ``literals`` is."""
        if len(literals) == 1:
            return literals[0]
        either = self.model.new_bool_var(label)
        self.model.add_bool_or(literals).only_enforce_if(either)
        for literal in literals:
            self.model.add_implication(literal, either)
        return either

    def moving(self) -> list[tuple[Sweep, Any]]:
        """Each moving sweep with its interval, present when the sweep happens (a move onto a unit
        from one place: when its arm comes from there)."""
        moving: list[tuple[Sweep, Any]] = []
        for sweep in moving_sweeps(self.problem):
            if sweep.kind == "piece":
                assert sweep.piece is not None
                moving.append((sweep, self.v.interval[sweep.piece.name]))
                continue
            assert sweep.unit is not None
            u = sweep.unit.name
            if sweep.kind == "retreat":
                moving.append((sweep, self.v.retreat[u]))
                continue
            assert sweep.start is not None
            sources = [a for (a, b) in self.v.lit
                       if b == u and same_place(node_place(self.problem, a, sweep.arm), sweep.start)]
            if not sources:
                continue
            first = self.v.first(u)
            present = self._any_of([self.v.lit[(a, u)] for a in sources], f"{u} from {sweep.start}")
            moving.append((sweep, self.model.new_optional_interval_var(self.v.start[first], self.v.size[first],
                                                                       self.v.end[first], present,
                                                                       f"transit {u} from {sweep.start}")))
        return moving

    def workspaces(self, moving: list[tuple[Sweep, Any]]) -> None:
        """Moving sweeps of two arms that clash never run at once."""
        model, problem = self.model, self.problem
        for a, b in problem.conflicts:
            model.add_no_overlap([self.v.interval[a], self.v.interval[b]])
        first_sweep = {sweep.piece.name: sweep for sweep, _ in moving if sweep.piece is not None}
        for (one, x), (two, y) in itertools.combinations(moving, 2):
            if one.kind == two.kind == "piece":
                continue  # the fixed conflicts, above
            if clash(problem, one, two) and not covered(problem, one, two, first_sweep):
                model.add_no_overlap([x, y])

    def idle(self, arm: str, mine: list[str], others: list[tuple[Sweep, Any]]) -> None:
        """Where the arm stands idle, from the end of a unit (or its retreat, or the start) until it
        leaves, no moving sweep of another arm that clashes with its tool there may run."""
        model, units, lit = self.model, self.problem.units, self.v.lit
        stands: list[tuple[Node, Vec3]] = [(None, self.problem.home(arm))]
        stands += [(u, units[u].end) for u in mine]
        stands += [(home_after(u), self.problem.home(arm)) for u in mine if u in self.v.retreat]
        for node, pose in stands:
            stand = Sweep("standing", arm, self.problem.standing(arm, pose))
            before = units[node] if isinstance(node, str) else None
            clashing = in_the_way(stand, before, None, others)
            if not clashing:
                continue
            leave = model.new_int_var(0, self.v.horizon, f"leave {node}")
            since: Any
            alive: Any = None  # whether the arm stands there at all (after a retreat: if it is made)
            if node is None:
                since = 0
                if not mine:
                    model.add(leave >= self.v.makespan)
            elif isinstance(node, str):
                since = self.v.end[self.v.last(node)]
                if node in self.v.retreat:
                    model.add(leave >= self.v.r_start[node]).only_enforce_if(self.v.makes_retreat(node))
            else:
                since, alive = self.v.r_end[node[1]], lit[(node[1], node)]
            if node is not None and (node, None) in lit:
                model.add(leave >= self.v.makespan).only_enforce_if(lit[(node, None)])
            for nxt in mine:
                if (node, nxt) in lit:
                    model.add(leave >= self.v.start[self.v.first(nxt)]).only_enforce_if(lit[(node, nxt)])
            length = model.new_int_var(0, self.v.horizon, f"stand {node}")
            model.add(length == leave - since)
            for mover, iv in clashing:
                excused = [lit[(node, w)] for w in mine if (node, w) in lit
                           and not standing_clash(stand, before, units[w], mover)]
                conditions = [alive] if alive is not None else []
                if excused or conditions:
                    on = model.new_bool_var(f"stands {node} against {mover.kind}")
                    model.add_bool_or([*excused, *(c.Not() for c in conditions), on])
                    standing_iv = model.new_optional_interval_var(since, length, leave, on, f"standing {node}")
                else:
                    standing_iv = model.new_interval_var(since, length, leave, f"standing {node}")
                model.add_no_overlap([standing_iv, iv])

    def guarded(self) -> None:
        """No piece that could trap its arm (``trapping``) runs while the unit it could trap has
        started and not reached the piece in whose space it would stand."""
        model = self.model
        for first, later, trap in trapping(self.problem):
            before = model.new_bool_var(f"{trap.name} before {first.name}")
            model.add(self.v.end[trap.name] <= self.v.start[first.name]).only_enforce_if(before)
            model.add(self.v.start[trap.name] >= self.v.start[later.name]).only_enforce_if(before.Not())

    def waiting(self, arm: str, others: list[tuple[Sweep, Any]]) -> None:
        """Where the arm waits inside a unit (``waits``), from one piece's end to the next one's
        start, its tool standing where the piece before left it: no moving sweep of another arm
        that clashes with it there may run then (as for an idle arm). A wait of no length
        constrains nothing: its interval is present only when it lasts."""
        model = self.model
        for unit, one, two in waits(self.problem, arm):
            clashing = in_the_way(waiting_sweep(self.problem, one), unit, unit, others)
            if not clashing:
                continue
            since, until = self.v.end[one.name], self.v.start[two.name]
            length = model.new_int_var(0, self.v.horizon, f"wait {two.name}")
            model.add(length == until - since)
            lasts = model.new_bool_var(f"waits before {two.name}")
            model.add(length >= 1).only_enforce_if(lasts)
            model.add(length == 0).only_enforce_if(lasts.Not())
            model.add_hint(lasts, ticks(two.start) > ticks(one.start + one.duration))
            wait = model.new_optional_interval_var(since, length, until, lasts, f"waiting {two.name}")
            for _, iv in clashing:
                model.add_no_overlap([wait, iv])
