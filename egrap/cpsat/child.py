"""``solve`` in a child process, so that an abort in OR-Tools' native code costs one solve, not the
caller's whole run."""
from __future__ import annotations

import multiprocessing
from multiprocessing.connection import Connection

from egrap.cpsat import solver
from egrap.cpsat.problem import Problem
from egrap.cpsat.solver import Solution


def _solve_into(send: Connection, problem: Problem, time_limit: float | None, workers: int, seed: int,
                work_limit: float | None) -> None:
    send.send(solver.solve(problem, time_limit, workers, seed, work_limit))
    send.close()


def solve_apart(problem: Problem, time_limit: float | None, workers: int, seed: int,
                work_limit: float | None = None) -> Solution | int:
    """``solve`` (same parameters) in a child process (forked: the problem is not copied), so that an
    abort in OR-Tools' native code (seen in long solves on a loaded machine: heap corruption, exit
    134) costs this solve, not the caller; the child's exit code when it died instead (an error in
    the child prints its traceback there and exits 1)."""
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    child = context.Process(target=_solve_into, args=(send, problem, time_limit, workers, seed, work_limit))
    child.start()
    send.close()
    try:
        solution: Solution | int = receive.recv()
    except EOFError:  # it died before it could answer
        solution = -1
    child.join()
    return solution if isinstance(solution, Solution) else (child.exitcode or solution)
