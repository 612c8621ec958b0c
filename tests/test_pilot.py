"""The planned order (engine.scheduling.pilot): rollouts on the kinematic motion model, followed by the scheduler."""
from __future__ import annotations

from typing import Any

import pytest

from egrap.scene_generators.random_hdd import instances
from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.pilot import MAX_ROLLOUTS, MAX_WIDTH, PlannedOrder, beam_width, plan_order, ranks_of
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings
from tests.conftest import CELL, DRIVE_SCENES


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


def _model(cell: Cell, **settings: Any) -> Executor:
    executor = KinematicExecutor(KinematicSettings(**settings))
    executor.setup(cell)
    return executor


def _run(pack: Pack, cell: Cell, scene: Scene, order: dict[tuple[str, str], int] | None = None,
         **settings: Any) -> RunResult:
    with _model(cell, **settings) as executor:
        return Scheduler(pack, cell, executor, order=order).run(scene)


def _scene(pack: Pack, name: str) -> Scene:
    return load_scene(DRIVE_SCENES / f"{name}.yaml", pack)


def _plan(pack: Pack, cell: Cell, scene: Scene, max_rollouts: int = MAX_ROLLOUTS, width: int | None = None,
          **settings: Any) -> PlannedOrder:
    plan = plan_order(pack, cell, scene, lambda: _model(cell, **settings), max_rollouts=max_rollouts, width=width)
    assert plan is not None  # the drive's scenes are well under the part limit
    return plan


@pytest.mark.slow
def test_the_plan_ranks_every_part_once_and_following_it_ends_when_the_search_said(drive_pack: Pack,
                                                                                  cell: Cell) -> None:
    scene = _scene(drive_pack, "l2_internals")
    plan = _plan(drive_pack, cell, scene)
    assert sorted(part for _, part in plan.ranks) == sorted(p.id for p in scene.instances)
    assert sorted(plan.ranks.values()) == list(range(len(scene.instances)))
    followed = _run(drive_pack, cell, scene, dict(plan.ranks))
    assert followed.complete and followed.makespan == pytest.approx(plan.planned)
    assert list(ranks_of(followed.started)) == list(plan.ranks)  # the jobs started in the planned order


@pytest.mark.slow
def test_the_plan_beats_the_scheduler_alone_where_its_first_choices_cost_time(drive_pack: Pack,
                                                                             cell: Cell) -> None:
    scene = _scene(drive_pack, "l2_internals")
    unplanned = _run(drive_pack, cell, scene)
    plan = _plan(drive_pack, cell, scene)
    assert plan.unplanned == pytest.approx(unplanned.makespan)
    followed = _run(drive_pack, cell, scene, dict(plan.ranks))
    assert followed.makespan < unplanned.makespan - 0.5  # about a second shorter on this scene
    assert plan.gain == pytest.approx(1 - followed.makespan / unplanned.makespan)
    assert audit_run(drive_pack, scene, cell, followed.intervals).passed


def test_an_order_that_breaks_the_packs_rules_is_followed_only_as_far_as_they_allow(drive_pack: Pack,
                                                                                   cell: Cell) -> None:
    """Safety never rests on the plan: an order that ranks the lid before its screws, and the
    platter before what lies on it, still runs the screws first and passes the audit."""
    scene = _scene(drive_pack, "full_teardown")
    order = {("manipulation", "lid"): 0, ("manipulation", "platter"): 1, ("tooling", "no_such_part"): 2,
             ("no_such_arm", "screw_1"): 3}
    run = _run(drive_pack, cell, scene, order)
    assert run.complete and audit_run(drive_pack, scene, cell, run.intervals).passed
    first_op: dict[str, float] = {}
    for interval in sorted(run.intervals, key=lambda i: i.start):
        if interval.role is Role.OPERATE and interval.part is not None:
            first_op.setdefault(interval.part, interval.start)
    assert all(first_op[f"screw_{i}"] < first_op["lid"] for i in range(1, 5))
    assert run.started[0] != ("manipulation", "lid")


@pytest.mark.slow
def test_a_wider_beam_finds_a_detour_the_plain_search_misses(drive_pack: Pack, cell: Cell) -> None:
    """On this small scene the beam ends 2.35 s sooner than the plain search (a beam of one):
    134.69 s against 137.04 s. (On stray_021, the scene this test took before holds were staged
    while the tool works, it was 6.3 s; with them the plain search itself ends there.)"""
    scene = dict(instances(29, 0, 4, 6))["stray_028"]
    plain, beam = _plan(drive_pack, cell, scene, width=1), _plan(drive_pack, cell, scene)
    assert beam.width == 7 and plain.width == 1
    assert beam.planned < plain.planned - 2.0
    followed = _run(drive_pack, cell, scene, dict(beam.ranks))
    assert followed.complete and followed.makespan == pytest.approx(beam.planned)
    assert audit_run(drive_pack, scene, cell, followed.intervals).passed


@pytest.mark.slow
def test_the_beam_never_ends_later_than_the_plain_search(drive_pack: Pack, cell: Cell) -> None:
    """The beam keeps the plain search's own path: on this scene a beam of the three shortest
    rollouts alone lost it, and ended 1.9 s later than the plain search (203.6 s against 201.7 s)."""
    scene = dict(instances(7, 0, 8, 30))["mixed_006"]
    plain, beam = _plan(drive_pack, cell, scene, width=1), _plan(drive_pack, cell, scene, width=3)
    assert beam.rollouts > plain.rollouts
    assert beam.planned <= plain.planned


def test_the_beam_is_as_wide_as_the_rollout_budget_allows() -> None:
    assert beam_width([6] * 8 + [5, 4, 3, 2, 1, 0], max_rollouts=400) == 6  # 54 rollouts a kept rollout
    assert beam_width([6] * 6, max_rollouts=400) == MAX_WIDTH               # 36: the widest
    assert beam_width([7] * 40, max_rollouts=400) == 1                      # 280: the plain search
    assert beam_width([7] * 200, max_rollouts=400) == 1                     # over the budget still 1
    assert beam_width([], max_rollouts=400) == beam_width([0, 0], max_rollouts=400) == 1  # nothing to try


@pytest.mark.slow
def test_the_beam_ends_near_the_proven_optimum_of_a_stray_screw_scene(hdd_pack: Pack) -> None:
    """On stray_091 of the optimality bench CP-SAT proves the optimum 133.574 s; the beam, seven
    wide, ends within 1 % of it, and never later than the scheduler alone. (Before holds were
    staged while the tool works the optimum was 133.69 s and the scheduler alone took 144.4 s: the
    beam's detour of three decisions is the scheduler's own now.)"""
    scene, cell = dict(instances(92, 0, 4, 6))["stray_091"], load_cell()
    plan = _plan(hdd_pack, cell, scene)
    assert plan.width == 7 and plan.rollouts <= MAX_ROLLOUTS
    assert 133.574 <= plan.planned < 133.574 * 1.01 and plan.planned <= plan.unplanned


def test_the_search_stops_at_its_rollout_budget(drive_pack: Pack, cell: Cell) -> None:
    scene = _scene(drive_pack, "full_teardown")
    plan = _plan(drive_pack, cell, scene, max_rollouts=5)
    assert plan.rollouts == 5 and plan.planned <= plan.unplanned
    assert sorted(part for _, part in plan.ranks) == sorted(p.id for p in scene.instances)


def test_a_scene_the_model_cannot_finish_gets_no_plan(drive_pack: Pack, cell: Cell) -> None:
    scene = _scene(drive_pack, "l1_lid")
    plan = _plan(drive_pack, cell, scene, faults=FaultRates(failed_engagement=1.0))
    assert plan.ranks == {} and plan.rollouts == 1 and plan.gain == 0.0


def test_a_scene_over_the_part_limit_gets_no_plan(drive_pack: Pack, cell: Cell,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    scene = _scene(drive_pack, "l2_internals")
    monkeypatch.setattr("engine.scheduling.pilot.MAX_PARTS", len(scene.instances) - 1)
    made: list[Executor] = []

    def model() -> Executor:
        made.append(_model(cell))
        return made[-1]

    assert plan_order(drive_pack, cell, scene, model) is None
    assert not made  # not even one rollout


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_a_plan_made_without_faults_is_followed_safely_through_them(drive_pack: Pack, cell: Cell, seed: int) -> None:
    scene = _scene(drive_pack, "full_teardown")
    plan = _plan(drive_pack, cell, scene)
    faults = FaultRates(failed_engagement=0.3, slip=0.1, lost_suction=0.2, resistance_stop=0.1)
    run = _run(drive_pack, cell, scene, dict(plan.ranks), seed=seed, faults=faults)
    assert any(i.outcome != "success" for i in run.intervals)  # the faults struck
    assert audit_run(drive_pack, scene, cell, run.intervals).passed
    assert run.complete or run.blocked  # a run with work left ends on a part blocked after its retries
