"""Build the model of a problem, solve it and read the schedule back: variables, constraints,
implied constraints, objective; first the run's own schedule completed as the solver's start, then
the search."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from egrap.cpsat.arcs import SCALE
from egrap.cpsat.constraints import Constraints
from egrap.cpsat.implied import ImpliedConstraints
from egrap.cpsat.objective import minimise_makespan
from egrap.cpsat.problem import Problem
from egrap.cpsat.variables import Variables, make_variables
from engine.actions.factory import ActionFactory
from engine.records import Interval

LEAST_LIMIT = 0.01  # what the search gets at least, in either unit, when completing the run's schedule took all


@dataclass(frozen=True)
class Solution:
    """The best schedule a solve found, its makespan, the proven bound and what the solve took."""

    status: str
    best: float | None   # s: the best makespan found
    bound: float         # s: the best proven lower bound
    seconds: float       # solver wall time
    schedule: tuple[Interval, ...] = ()  # the best schedule found, as intervals (retreats included)
    admits_run: bool = True  # whether the model, redundant constraints and all, took the run's own schedule
    work: float = 0.0    # the solver's deterministic time (see ``solve``)

    @property
    def optimal(self) -> bool:
        return self.status == "OPTIMAL"


def solve(problem: Problem, time_limit: float | None, workers: int, seed: int,
          work_limit: float | None = None) -> Solution:
    """Minimise the makespan of ``problem`` with CP-SAT (times rounded to 1 ms).

    :param problem: the model's data (``build_problem``).
    :param time_limit: wall seconds for the whole solve, or None for no wall limit.
    :param workers: CP-SAT's search workers.
    :param seed: CP-SAT's random seed.
    :param work_limit: CP-SAT's deterministic time for the whole solve (its own units, counted from
        the work done, not the clock), or None for no such limit. With one worker the solve is then
        the same on any machine, loaded or not: the same schedule, bound and proof.
    """
    from ortools.sat.python import cp_model

    model = cp_model.CpModel()
    variables = make_variables(model, problem)
    Constraints(variables).add_all()
    ImpliedConstraints(variables).add_all()
    minimise_makespan(variables)
    first, completed = _complete_the_run(variables, time_limit, work_limit)
    spent, worked = first.wall_time, first.deterministic_time
    solver = cp_model.CpSolver()
    _limit(solver, None if time_limit is None else time_limit - spent,
           None if work_limit is None else work_limit - worked)
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = seed
    solver.parameters.cp_model_probing_level = 0  # probing the many optional intervals costs most of a short solve
    solver.parameters.interleave_search = True  # the whole portfolio (LNS and all) in turn on few workers
    status = solver.solve(model)
    seconds, work = solver.wall_time + spent, solver.deterministic_time + worked
    bound = solver.best_objective_bound / SCALE
    if status in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return Solution(solver.status_name(status), solver.objective_value / SCALE, bound, seconds,
                        _schedule(variables, solver), completed, work)
    if not completed:
        return Solution(solver.status_name(status), None, bound, seconds, admits_run=False, work=work)
    # out of time before the search found one: the completed run's schedule is the best found
    return Solution("FEASIBLE", first.objective_value / SCALE, bound, seconds, _schedule(variables, first), work=work)


def _limit(solver: Any, seconds: float | None, work: float | None) -> None:
    """The solver's wall and deterministic time limits, where given (each at least ``LEAST_LIMIT``)."""
    if seconds is not None:
        solver.parameters.max_time_in_seconds = max(seconds, LEAST_LIMIT)
    if work is not None:
        solver.parameters.max_deterministic_time = max(work, LEAST_LIMIT)


def _complete_the_run(variables: Variables, time_limit: float | None, work_limit: float | None) -> tuple[Any, bool]:
    """The run's own schedule, completed to every variable of the model with each hinted variable
    fixed, becomes the hint of them all: the solver that tried, and whether the model took it."""
    from ortools.sat.python import cp_model

    model = variables.model
    solver = cp_model.CpSolver()
    solver.parameters.fix_variables_to_their_hinted_value = True
    solver.parameters.num_workers = 1
    _limit(solver, time_limit, work_limit)
    if solver.solve(model) not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return solver, False
    values = [solver.value(model.get_int_var_from_proto_index(k)) for k in range(len(model.proto.variables))]
    model.clear_hints()
    for k, value in enumerate(values):
        model.add_hint(model.get_int_var_from_proto_index(k), value)
    return solver, True


def _schedule(variables: Variables, solver: Any) -> tuple[Interval, ...]:
    """The solver's schedule as intervals: the run's, re-timed, and the retreats it makes."""
    v, problem = variables, variables.problem
    schedule = [dataclasses.replace(p.interval, start=solver.value(v.start[n]) / SCALE,
                                    end=solver.value(v.end[n]) / SCALE)
                for n, p in problem.pieces.items()]
    made = [u for u in v.retreat if solver.boolean_value(v.makes_retreat(u))]
    for count, u in enumerate(made):
        arm = problem.cell.arms[problem.units[u].arm]
        schedule.append(Interval.of(arm.name, ActionFactory.retreat(arm, count + 1),
                                    solver.value(v.r_start[u]) / SCALE, solver.value(v.r_end[u]) / SCALE,
                                    "success"))
    return tuple(sorted(schedule, key=lambda i: (i.start, i.arm)))
