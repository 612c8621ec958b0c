"""Redundant constraints for the solver's bound: each follows from the rules and forbids nothing they
allow. None needs a unit's pieces back to back: each rests on the pieces' least lengths, their order
and what can never run at once, and a wait inside a job only adds time between two of its pieces."""
from __future__ import annotations

from typing import Any

from egrap.cpsat.apart import apart_cliques, apart_test
from egrap.cpsat.arcs import hold_of, ticks
from egrap.cpsat.bounds import implied_bounds
from egrap.cpsat.variables import Variables
from engine.actions.roles import Role


class ImpliedConstraints:
    """Adds the redundant constraints to the model of ``variables``."""

    def __init__(self, variables: Variables):
        self.v = variables
        self.model = variables.model
        self.problem = variables.problem

    def add_all(self) -> None:
        """Every family, in turn."""
        self.arrivals()
        self.arm_loads()
        self.overlaps()
        self.never_at_once()
        self.heads_and_tails()

    def arrivals(self) -> None:
        """A unit's arrival is the travel of the one arc its circuit enters it by, as a sum over those
        arcs (the linear relaxation then pays each unit one arrival from its own predecessor)."""
        v = self.v
        for unit in self.problem.units:
            entries = [(literal, v.travel[(a, b)]) for (a, b), literal in v.lit.items() if b == unit]
            self.model.add(v.arrival[unit] == sum(t * literal for literal, t in entries))

    def arm_loads(self) -> None:
        """An arm's pieces and retreats fit one after another in the run (its waits inside jobs, and
        where it stands, only add to them)."""
        v = self.v
        for mine in v.by_arm.values():
            sizes = [v.size[p.name] for u in mine for p in self.problem.units[u].pieces]
            retreats = [v.retreat_ticks[u] * v.makes_retreat(u) for u in mine if u in v.retreat]
            self.model.add(v.makespan >= sum(sizes) + sum(retreats))

    def overlaps(self) -> None:
        """With two arms, the run lasts at least both arms' pieces less the time they overlap, and
        that is the sum of each pair's overlap (one arm's pieces never overlap each other; a wait
        inside a job is no piece and only leaves more of the run uncovered): a piece overlaps the
        other arm's pieces for at most its own length, and only pieces that may run at once (not
        ordered, boxes apart) overlap at all. A variable per such pair lets the linear relaxation
        bound the time both arms work at once (a flow from one arm's pieces to the other's)."""
        problem, model, v = self.problem, self.model, self.v
        arms = sorted(v.by_arm)
        if len(arms) != 2:
            return
        apart = apart_test(problem)
        covers = {frozenset(hold_of(problem, u)) for u in problem.units.values() if u.holds}
        ones = [n for n, p in problem.pieces.items() if p.arm == arms[0]]
        twos = [n for n, p in problem.pieces.items() if p.arm == arms[1]]
        shared: dict[str, list[Any]] = {n: [] for n in problem.pieces}
        for x in ones:
            for y in twos:
                if apart(x, y):
                    continue
                overlap = model.new_int_var(0, v.horizon, f"overlap {x} {y}")
                if frozenset((x, y)) in covers:  # the wait covers the operation: they overlap all of it
                    model.add(overlap == v.size[x if problem.pieces[x].role is not Role.HOLDING else y])
                px, py = problem.pieces[x], problem.pieces[y]
                hint = min(ticks(px.interval.end), ticks(py.interval.end)) - max(ticks(px.start), ticks(py.start))
                model.add_hint(overlap, max(0, hint))
                shared[x].append(overlap)
                shared[y].append(overlap)
        for name, overlaps in shared.items():
            if overlaps:
                model.add(sum(overlaps) <= v.size[name])
        both = [o for x in ones for o in shared[x]]
        model.add(v.makespan >= sum(v.size[n] for n in problem.pieces) - sum(both))

    def never_at_once(self) -> None:
        """One no-overlap over each set of pieces no two of which can ever run at once: the load the
        solver must run one after another, which pairwise constraints do not give it."""
        for clique in apart_cliques(self.problem):
            self.model.add_no_overlap([self.v.interval[n] for n in clique])

    def heads_and_tails(self) -> None:
        """The heads, tails and makespan bound of ``implied_bounds``."""
        v, model = self.v, self.model
        bounds = implied_bounds(self.problem)
        for name in self.problem.pieces:
            model.add(v.start[name] >= bounds.head[name])
            model.add(v.makespan >= v.end[name] + bounds.tail[name])
        model.add(v.makespan >= bounds.makespan)
