"""The CP-SAT schedule model lets an arm wait inside a job of its own, its tool standing where the
action before left it, and keeps the other arm's moves out of where it waits."""
from __future__ import annotations

import dataclasses
import faulthandler
import os
import random
import signal
from collections.abc import Sequence

import pytest

from egrap.scene_generators.random_hdd import instances, random_scene
from engine.actions.factory import ActionFactory
from engine.actions.travel import end_pose
from engine.actions.workspace import action_space, any_overlap, standing_box
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.model import Pack
from engine.records import Interval, RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from tests.conftest import REPO

pytest.importorskip("ortools")
from egrap.cpsat import Problem, Unit, build_problem, schedule_violations, solve, trapping, waits

SCENES = REPO / "device_packs" / "hdd_3_5" / "scenes"
# CP-SAT's deterministic time for a solve that must end on its proof, one worker: the same search on any
# machine and load (the two proofs below take 2.2 and 0.8 units)
PROOF_WORK = 10.0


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
    solution = solve(problem, time_limit=None, workers=1, seed=0, work_limit=1.0)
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



@pytest.mark.slow
def test_waiting_inside_a_job_beats_every_back_to_back_schedule(hdd_pack: Pack, cell: Cell,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A small stray-screw scene: the proven optimum has the tooling arm unscrew a stray screw and
    wait above it while the manipulation arm carries the actuator to its bin, then drop the screw
    (126.99 s); with every unit back to back (the model as it was: no unit may wait) the proven
    optimum is longer (127.14 s). Both solves end on their proofs (a few seconds each)."""
    rng = random.Random(7)
    scene = random_scene(rng, "stray", rng.randint(1, 4))
    executor = KinematicExecutor()
    executor.setup(cell)
    problem = build_problem("stray", hdd_pack, cell, scene, Scheduler(hdd_pack, cell, executor).run(scene))
    waiting = solve(problem, time_limit=None, workers=1, seed=0, work_limit=PROOF_WORK)
    assert waiting.optimal and waiting.best is not None
    assert audit_run(hdd_pack, scene, cell, waiting.schedule).passed
    timed = {(i.arm, i.action): i for i in waiting.schedule}
    gaps = [timed[(b.arm, b.interval.action)].start - timed[(a.arm, a.interval.action)].end
            for arm in cell.arms for _, a, b in waits(problem, arm)]
    assert max(gaps) > 1.0  # it waits inside a job
    monkeypatch.setattr(Unit, "may_wait", property(lambda unit: False))
    back_to_back = solve(problem, time_limit=None, workers=1, seed=0, work_limit=PROOF_WORK)
    assert back_to_back.optimal and back_to_back.best is not None
    assert waiting.best < back_to_back.best - 0.05


def test_an_abort_inside_cp_sat_costs_the_bench_one_row_not_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """OR-Tools' native code has aborted long solves (heap corruption, exit 134): the optimality
    bench solves each instance in a child process, and an abort there comes back as its exit code."""
    from egrap.cpsat import child, solver

    def abort(*_: object) -> None:
        faulthandler.disable()  # pytest's: its dump of the child's stack is noise here
        os.abort()

    monkeypatch.setattr(solver, "solve", abort)
    nothing = Problem("nothing", load_cell(), units={}, pieces={}, after=[], conflicts=[], actions=0, flips=0,
                      scheduler_makespan=0.0)  # never solved: the child aborts first
    assert child.solve_apart(problem=nothing, time_limit=1.0, workers=1, seed=0) == -signal.SIGABRT


def _trap_scene() -> Scene:
    """``stray_140`` of the optimality bench's default run: a stray screw beside the platter holder."""
    return dict(instances(160, 0, 4, 6))["stray_140"]


def _runs_across(schedule: Sequence[Interval], trap: str, first: str, later: str) -> bool:
    """Whether ``trap`` runs while the job that starts with ``first`` has started and not yet ``later``."""
    by_action = {i.action: i for i in schedule}
    return (by_action[trap].start < by_action[later].start - 1e-6
            and by_action[trap].end > by_action[first].start + 1e-6)


@pytest.mark.slow
def test_no_schedule_leaves_an_arm_where_a_failure_would_trap_it(hdd_pack: Pack, cell: Cell) -> None:
    """The stray screw lies in the holder's carry path, and the screwdriver's way home from it
    crosses the lifted holder: had its unscrew failed while the vacuum arm waited, holder in hand,
    for that path, each arm would wait for the other. The scheduler never runs that, nor do the
    model's schedules (without this guard the model's proven optimum, 141.5 s, does; with it the
    best is about 149 s, docs/benchmarks.md)."""
    scene = _trap_scene()
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(hdd_pack, cell, executor).run(scene)
    problem = build_problem("stray_140", hdd_pack, cell, scene, run)
    first, later, trap = "platter_holder/remove_component", "platter_holder/drop_component", "stray_screw_2/unscrew"
    # the trap, from the run's own actions: the screw's pose in the carry's space, the move home
    # from it crossing the vacuum arm's tool where the lift left it
    moves = {i.action: (i.arm, *move) for i, move in zip(run.intervals, run.moves, strict=True) if move}
    (tooling, unscrew, _), (manipulation, lift, lifted_from), (_, carry, carried_from) = (
        moves[trap], moves[first], moves[later])
    screwdriver, vacuum = cell.arms[tooling], cell.arms[manipulation]
    screw = next(step.pose for step in unscrew.steps if step.pose is not None)
    carried = action_space(carry, carried_from, vacuum.tool, cell.margin)
    assert any_overlap((standing_box(screw, screwdriver.tool, cell.margin),), carried)
    lifted = standing_box(end_pose(lift, lifted_from), vacuum.tool, cell.margin)
    way_home = action_space(ActionFactory.retreat(screwdriver, 0), screw, screwdriver.tool, cell.margin)
    assert any_overlap(way_home, (lifted,))
    traps = {(f.interval.action, lt.interval.action, t.interval.action) for f, lt, t in trapping(problem)}
    assert (first, later, trap) in traps
    assert schedule_violations(problem) == []
    guarded = solve(problem, time_limit=None, workers=1, seed=0, work_limit=1.0)
    assert guarded.best is not None
    for schedule in (run.intervals, guarded.schedule):
        assert not any(_runs_across(schedule, t, f, lt) for f, lt, t in traps)
