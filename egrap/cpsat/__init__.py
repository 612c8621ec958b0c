"""An exact CP-SAT model of a dual-arm run, with travel and idle arms, read off the run's own data:
an independent check of the scheduler (it re-derives every rule it checks and never imports the
scheduler; ``tests/test_boundaries.py`` holds it to that) and the optimality benchmark's yardstick.

Laid out as OR-Tools' samples are: the problem data (``problem``, with ``sweeps``, ``arcs``,
``apart`` and ``bounds`` derived from it), the variables (``variables``), the constraints one
method per family (``constraints``, and ``implied``: the redundant ones for the bound), the
objective (``objective``) and the solve (``solver``; ``child``: in a child process).
``check.schedule_violations`` checks the run's own schedule against the same rules. OR-Tools is
imported only when a model is solved (``pip install -e .[bench]``).

What it keeps of the cell's rules (``docs/benchmarks.md`` says the same, and where it differs from
the scheduler):

* every action on the arm that ran it; each action's time is its *arrival* (the move from where
  the arm was, ``engine.actions.travel``: the kinematic executor's own motion model) plus the rest, which
  no order changes;
* a *unit* is what an arm does without a choice in between: a job (a part's next actions on one
  arm: unscrew, then drop the screw held on the bit) or the holding arm's take / hold / let-go
  round a held operation, or the flip. In a job of one arm with no hold (``Unit.may_wait``) the arm
  may wait between two actions, its tool standing where the action before left it (the cell's
  rules allow it; today's scheduler never does, it reserves a job's space from its start);
  anything else in a unit runs back to back. Per arm, the units form one sequence (a
  CP-SAT circuit from the arm's home); between two units the arm either stands where the unit
  before left it, or *retreats* (an optional move home, on the same motion model, the scheduler's
  ``retreat``) and stands at home; a unit's arrival is the travel from where the arm stands;
* a part's actions run in order; part edges (``RunResult.edges``): the target's first activity
  (for a held action, the take) starts after the source's last action ends;
* hold-operate: the take ends before the operation starts, the holder lets go when it ends or
  later (its let-go kept apart from the part's next action, as any two pieces);
* workspaces, the boxes of ``engine.actions.workspace`` (the tool's radius and length, the cell's margin):
  two things on different arms whose boxes overlap do not overlap in time. Each action sweeps its
  own box and the move onto it (``action_space``; for a unit's first action, the move from where
  its arm stood, so it depends on the order), a retreat its move home, and an idle arm the box of
  its tool where it stands, from the end of its unit until it leaves (to the end of the run after
  its last), and an arm waiting inside a job the box of its tool where the action before left it,
  while it waits (a wait of no length takes nothing). As in ``engine.audit.checks``: a held part's
  actions and the holder's wait are not kept apart, nor its take and let-go from the held
  operation, nor an arm standing next to a unit of its own on a held part from that part's work;
* tools (``Constraints.tools``): an arm carries into each unit the tool it carried out of the one
  before (or its ``mounted_tool``), a tool change (a unit of its own, which the model may move)
  mounts its tool, and work that needs a rack tool runs with it on, as ``engine.audit.checks`` has it;
* the flip: after everything of the first side, before everything of the second; an arm standing
  in its way must leave first, as the scheduler's does;
* failures, as the scheduler guards against them though the model has none: no part's action on
  one arm runs while a job of the other arm that may wait has started and not yet reached a later
  action, where a failed step of the first (its tool stopped at a step pose) would leave that arm
  in the later action's space with no way home past the waiting arm (``trapping``): each arm
  would wait for the other.

For the solver's bound it adds what follows from these rules and forbids nothing they allow
(``implied``, ``bounds``); ``solve`` reports whether the model, all of it, took the run's schedule.
"""
from __future__ import annotations

from egrap.cpsat.arcs import SCALE
from egrap.cpsat.bounds import ImpliedBounds, implied_bounds
from egrap.cpsat.check import schedule_violations
from egrap.cpsat.problem import Piece, Problem, Unit, build_problem
from egrap.cpsat.solver import Solution, solve
from egrap.cpsat.sweeps import trapping, waits

__all__ = ["SCALE", "ImpliedBounds", "Piece", "Problem", "Solution", "Unit", "build_problem", "implied_bounds",
           "schedule_violations", "solve", "trapping", "waits"]
