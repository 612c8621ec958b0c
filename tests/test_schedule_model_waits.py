"""The CP-SAT schedule model lets an arm wait inside a job of its own, its tool standing where the
action before left it, and keeps the other arm's moves out of where it waits."""
from __future__ import annotations

import dataclasses
import faulthandler
import os
import random
import signal

import pytest

from _hdd_instances import random_scene
from engine.audit import audit_run
from engine.cell import Cell, load_cell
from engine.pack_model import Pack
from engine.scene import Scene, load_scene
from engine.scheduler import RunResult, Scheduler
from executors.kinematic import KinematicExecutor
from tests.conftest import REPO

pytest.importorskip("ortools")
from _schedule_model import Problem, Unit, build_problem, schedule_violations, solve, waits

SCENES = REPO / "device_packs" / "hdd_3_5" / "scenes"


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


@pytest.fixture(scope="module")
def lid(hdd_pack: Pack) -> Scene:
    return load_scene(SCENES / "l1_lid.yaml", hdd_pack)


@pytest.fixture(scope="module")
def lid_run(hdd_pack: Pack, cell: Cell, lid: Scene) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(hdd_pack, cell, executor).run(lid)
    assert run.complete and audit_run(hdd_pack, lid, cell, run.intervals).passed
    return run


def _job(problem: Problem, first_action: str) -> Unit:
    """The unit that starts with the action of id ``first_action``."""
    return next(u for u in problem.units.values() if u.pieces[0].interval.action == first_action)


def _with_gap(run: RunResult, since: float, seconds: float, arms: set[str]) -> RunResult:
    """A copy of ``run`` in which every interval of ``arms`` that starts at ``since`` or later runs
    ``seconds`` later."""
    intervals = tuple(dataclasses.replace(i, start=i.start + seconds, end=i.end + seconds)
                      if i.arm in arms and i.start >= since - 1e-9 else i for i in run.intervals)
    return dataclasses.replace(run, intervals=intervals)


def _gap_after(problem: Problem, unit: Unit) -> float:
    """When the first piece of ``unit`` ends (where the gap goes)."""
    first = unit.pieces[0]
    return first.start + first.duration


def test_a_wait_inside_a_one_arm_job_is_admitted(hdd_pack: Pack, cell: Cell, lid: Scene,
                                                  lid_run: RunResult) -> None:
    """The lid's lift and its carry to the bin, 3 s apart, the whole cell waiting: no rule is broken,
    the CP-SAT model takes that schedule, and its own best passes the safety audit."""
    problem = build_problem("l1_lid", hdd_pack, cell, lid, lid_run)
    lift = _job(problem, "lid/lift_cover")
    assert len(lift.pieces) == 2
    since = _gap_after(problem, lift)
    assert not any(i.start < since - 1e-6 and i.end > since + 1e-6 for i in lid_run.intervals)  # nothing runs across
    waited = _with_gap(lid_run, since, 3.0, set(cell.arms))
    assert waited.makespan == pytest.approx(lid_run.makespan + 3.0)
    problem = build_problem("l1_lid", hdd_pack, cell, lid, waited)
    lift = _job(problem, "lid/lift_cover")
    assert lift.pieces[1].start - _gap_after(problem, lift) == pytest.approx(3.0)
    assert schedule_violations(problem) == []
    solution = solve(problem, time_limit=2.0, workers=1, seed=0)
    assert solution.admits_run
    assert solution.best is not None and solution.best <= waited.makespan + 0.01
    assert audit_run(hdd_pack, lid, cell, solution.schedule).passed


def test_a_move_through_where_an_arm_waits_breaks_the_model(hdd_pack: Pack, cell: Cell, lid: Scene,
                                                             lid_run: RunResult) -> None:
    """The tooling arm waits above the last lid screw before carrying it off, while the manipulation
    arm lifts the lid under it (the tooling arm's later work alone is put off): the lid's lift is
    named as sweeping where the tooling arm waits."""
    problem = build_problem("l1_lid", hdd_pack, cell, lid, lid_run)
    lift = _job(problem, "lid/lift_cover")
    last_screw = max((u for u in problem.units.values() if u.arm != lift.arm and u.start < lift.start),
                     key=lambda u: u.start)
    assert len(last_screw.pieces) == 2
    since = _gap_after(problem, last_screw)
    waiting = lift.pieces[0].start + lift.pieces[0].duration - since + 1.0  # until the lift is over
    problem = build_problem("l1_lid", hdd_pack, cell, lid, _with_gap(lid_run, since, waiting, {last_screw.arm}))
    unscrew, lifting = last_screw.pieces[0].interval.action, lift.pieces[0].interval.action
    found = schedule_violations(problem)
    assert any(v.startswith(f"{lifting}@") and f"'{last_screw.arm}' waits after {unscrew}@" in v for v in found), found



def test_waiting_inside_a_job_beats_every_back_to_back_schedule(hdd_pack: Pack, cell: Cell,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A small stray-screw scene: the proven optimum has the tooling arm unscrew a stray screw and
    wait above it while the manipulation arm carries the actuator to its bin, then drop the screw
    (126.62 s); with every unit back to back (the model as it was: no unit may wait) the proven
    optimum is longer (126.78 s). Both solves end on their proofs (a few seconds each)."""
    rng = random.Random(7)
    scene = random_scene(rng, "stray", rng.randint(1, 4))
    executor = KinematicExecutor()
    executor.setup(cell)
    problem = build_problem("stray", hdd_pack, cell, scene, Scheduler(hdd_pack, cell, executor).run(scene))
    waiting = solve(problem, time_limit=60.0, workers=1, seed=0)
    assert waiting.optimal and waiting.best is not None
    assert audit_run(hdd_pack, scene, cell, waiting.schedule).passed
    timed = {(i.arm, i.action): i for i in waiting.schedule}
    gaps = [timed[(b.arm, b.interval.action)].start - timed[(a.arm, a.interval.action)].end
            for arm in cell.arms for _, a, b in waits(problem, arm)]
    assert max(gaps) > 1.0  # it waits inside a job
    monkeypatch.setattr(Unit, "may_wait", property(lambda unit: False))
    back_to_back = solve(problem, time_limit=60.0, workers=1, seed=0)
    assert back_to_back.optimal and back_to_back.best is not None
    assert waiting.best < back_to_back.best - 0.05


def test_an_abort_inside_cp_sat_costs_the_bench_one_row_not_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """OR-Tools' native code has aborted long solves (heap corruption, exit 134): the optimality
    bench solves each instance in a child process, and an abort there comes back as its exit code."""
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import bench_schedule_optimality as bench

    def abort(*_: object) -> None:
        faulthandler.disable()  # pytest's: its dump of the child's stack is noise here
        os.abort()

    monkeypatch.setattr(bench, "solve", abort)
    nothing = Problem("nothing", load_cell(), units={}, pieces={}, after=[], conflicts=[], actions=0, flips=0,
                      scheduler_makespan=0.0)  # never solved: the child aborts first
    assert bench.solve_apart(problem=nothing, time_limit=1.0, workers=1, seed=0) == -signal.SIGABRT
