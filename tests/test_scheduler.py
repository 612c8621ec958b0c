"""The dual-arm run on the test drive's scenes (tests/data/drive), checked on the timeline itself."""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Iterator
from dataclasses import replace
from types import MappingProxyType
from typing import Any

import pytest

from engine.actions.factory import Action, ActionFactory
from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.audit.quality import measure_quality
from engine.audit.space import SAMPLE, Sweep, closest
from engine.cell.loader import load_cell
from engine.cell.model import Arm, Cell
from engine.geometry import Vec3, add, rotate
from engine.order.sequencer import remaining_work
from engine.pack.loader import load_pack
from engine.pack.model import Pack, RetryPolicy
from engine.records import FailureReason, Interval, Outcome, RunResult
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.decisions import Decisions
from engine.scheduling.doubles import ChangesOnNeed
from engine.scheduling.scheduler import Scheduler
from engine.scheduling.state import Progress, Start
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings
from tests.conftest import CELL, DATA, DRIVE_SCENES, REPO, first_pose

SCENES = DRIVE_SCENES
LAYER_SCENES = ["l1_lid", "l2_internals", "l3_bottom", "full_teardown"]


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


def run(pack: Pack, cell: Cell, scene: str | Scene, **settings: Any) -> RunResult:
    executor = KinematicExecutor(KinematicSettings(**settings))
    executor.setup(cell)
    if isinstance(scene, str):
        scene = load_scene(SCENES / f"{scene}.yaml", pack)
    return Scheduler(pack, cell, executor).run(scene)


def _overlap_in_time(a: Interval, b: Interval) -> bool:
    return a.start < b.end - 1e-9 and b.start < a.end - 1e-9


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_every_part_is_removed(drive_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(drive_pack, cell, scene)
    assert result.complete, result.summary()
    assert len(result.removed) == len(load_scene(SCENES / f"{scene}.yaml", drive_pack).instances)


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_arm_ever_does_two_things_at_once(drive_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(drive_pack, cell, scene)
    for arm in cell.arms:
        mine = sorted((i for i in result.intervals if i.arm == arm), key=lambda i: i.start)
        assert all(a.end <= b.start + 1e-9 for a, b in itertools.pairwise(mine)), arm


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_action_runs_on_an_arm_without_its_capability(drive_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(drive_pack, cell, scene)
    assert result.intervals
    for interval in result.intervals:
        assert interval.capability in cell.arms[interval.arm].capabilities, interval


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_action_starts_before_its_predecessors_are_gone(drive_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(drive_pack, cell, scene)
    by_part: dict[str, list[Interval]] = {}
    for interval in result.intervals:
        if interval.part is not None:
            by_part.setdefault(interval.part, []).append(interval)
    assert result.edges
    for edge in result.edges:
        before_done = max(i.end for i in by_part[edge.source])
        after_starts = min(i.start for i in by_part[edge.target])
        assert before_done <= after_starts + 1e-9, edge


def _swept_box(pack: Pack, cell: Cell, part: PartInstance, interval: Interval) -> tuple[list[float], list[float]]:
    """The space an operating interval's tool passes through, worked out here from the pack's steps,
    the part's position and the cell's tool and margin (parts of these scenes are not rotated)."""
    assert part.orientation == (0.0, 0.0, 0.0, 1.0) and interval.attempt == 0
    x, y, z = part.position
    here: tuple[float, float, float] | None = None
    poses = []
    for step in pack.templates[interval.template].steps:
        kind, params = step.primitive, step.params
        if kind in ("approach", "retract", "pick") or (kind == "place" and "offset" in params):
            dx, dy, dz = params.get("offset", (0.0, 0.0, 0.0))
            here = (x + dx, y + dy, z + dz)
        elif kind == "seat":
            here = (x, y, z - params["depth"])
        elif kind in ("align", "rotate"):
            here = (x, y, z)
        elif kind == "lift":
            hx, hy, hz = here or (x, y, z)
            here = (hx, hy, hz + params["height"])
        elif kind == "place":
            here = cell.bins[params["bin"]]
        if here is not None:
            poses.append(here)
    tool, margin = cell.arms[interval.arm].tool, cell.margin
    side = tool.radius + margin
    lo = [min(p[0] for p in poses) - side, min(p[1] for p in poses) - side, min(p[2] for p in poses) - margin]
    hi = [max(p[0] for p in poses) + side, max(p[1] for p in poses) + side,
          max(p[2] for p in poses) + tool.length + margin]
    return lo, hi


def _boxes_meet(a: tuple[list[float], list[float]], b: tuple[list[float], list[float]]) -> bool:
    return all(a[0][k] < b[1][k] and b[0][k] < a[1][k] for k in range(3))


@pytest.mark.parametrize("scene", [*LAYER_SCENES, "two_sites"])
def test_concurrent_actions_never_share_workspace(drive_pack: Pack, cell: Cell, scene: str) -> None:
    path = DATA / f"{scene}.yaml" if scene == "two_sites" else SCENES / f"{scene}.yaml"
    observed = {p.id: p for p in load_scene(path, drive_pack).instances}
    result = run(drive_pack, cell, load_scene(path, drive_pack))
    ops = [i for i in result.intervals if i.role is Role.OPERATE]
    assert ops and all(i.outcome == "success" for i in ops)
    concurrent = 0
    for a in ops:
        for b in ops:
            if a.arm < b.arm and _overlap_in_time(a, b):
                concurrent += 1
                assert a.part is not None and b.part is not None
                assert not _boxes_meet(_swept_box(drive_pack, cell, observed[a.part], a),
                                       _swept_box(drive_pack, cell, observed[b.part], b)), (a, b)
    if scene == "two_sites":
        assert concurrent > 0  # the far actuator went while the holder screws came out
        near = next(i for i in ops if i.part == "near_actuator")
        screws = [i for i in ops if i.part is not None and i.part.startswith("holder_screw")]
        assert near.start >= max(i.end for i in screws) - 1e-9  # too close to go while they did


def test_a_held_unscrew_reserves_both_arms(drive_pack: Pack, cell: Cell) -> None:
    result = run(drive_pack, cell, "l2_internals")
    op = next(i for i in result.intervals if i.template == "unscrew_held")
    pieces = {i.role: i for i in result.intervals if i.held == op.action}
    assert set(pieces) == {Role.TAKE_HOLD, Role.HOLDING, Role.LET_GO}
    take, holding, release = pieces[Role.TAKE_HOLD], pieces[Role.HOLDING], pieces[Role.LET_GO]
    assert all(i.part == op.part and i.category == "hold" for i in pieces.values())
    assert holding.arm == take.arm == release.arm == "manipulation" and op.arm == "tooling"
    assert take.end == pytest.approx(op.start) and holding.start == pytest.approx(op.start)
    # the holder lets go once the operating arm has moved off the part: its move clear of the hold
    # (part of the way to the bin, alone) has ended; the carry to the bin goes on meanwhile
    moved_off = next(i for i in result.intervals if i.arm == op.arm and i.start == pytest.approx(op.end))
    drop = next(i for i in result.intervals if i.arm == op.arm and i.start == pytest.approx(moved_off.end))
    assert moved_off.part == op.part and moved_off.role is Role.TRANSIT and moved_off.held_template == "drop_screw"
    assert moved_off.stopped_at is not None and drop.part == op.part and drop.template == "drop_screw"
    assert holding.end == pytest.approx(moved_off.end) and release.start == pytest.approx(moved_off.end)
    assert release.end < drop.end  # the let-go while the screw is carried off


class _CollidesOffTheHold(KinematicExecutor):
    """The kinematic arms, where the first move off a held part strikes something halfway (as a
    real arm's collision sensing stops it): the boundary where a controller reports the stop."""

    struck = False

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        outcome = super()._simulate(arm, action, start_pose, start_time)
        if action.role is not Role.TRANSIT or self.struck:
            return outcome
        self.struck = True
        (x0, y0, z0), (x1, y1, z1) = start_pose, action.target
        halfway = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
        return replace(outcome, success=False, duration=outcome.duration / 2, end_pose=halfway,
                       reason=FailureReason.COLLISION, detail="simulated collision halfway")


def test_a_move_off_a_held_part_that_fails_gets_clear_before_the_holder_lets_go(drive_pack: Pack,
                                                                              cell: Cell) -> None:
    """The move off the held part stops halfway: the arm goes home from there first (the holder
    keeps its hold meanwhile), then the holder lets go, and the screw in the bit is carried to the
    bin by a later job; the run completes and passes the audit."""
    executor = _CollidesOffTheHold()
    executor.setup(cell)
    scene = load_scene(SCENES / "l2_internals.yaml", drive_pack)
    result = Scheduler(drive_pack, cell, executor).run(scene)
    assert result.complete, result.summary()
    assert audit_run(drive_pack, scene, cell, result.intervals).passed
    struck = next(i for i in result.intervals if i.role is Role.TRANSIT)
    assert struck.outcome == "collision" and struck.stopped_at is not None
    home = next(i for i in result.intervals if i.arm == struck.arm and i.start == pytest.approx(struck.end))
    let_go = next(i for i in result.intervals if i.role is Role.LET_GO and i.part == struck.part)
    assert home.role is Role.RETREAT and home.part == struck.part and let_go.start == pytest.approx(home.end)
    drops = [i for i in result.intervals if i.part == struck.part and i.template == "drop_screw"]
    assert [i.outcome for i in drops] == ["success"] and drops[0].start >= let_go.start


HELD = "actuator_screw_1/unscrew_held"


def test_after_a_failed_held_unscrew_the_arm_gets_clear_before_the_holder_lets_go(drive_pack: Pack,
                                                                                  cell: Cell) -> None:
    """A failed held unscrew leaves the bit beside the hold (issue 11: in the sim the holder let go at
    once and its tool swept into the screwdriver's): the failed arm goes home first, the holder
    keeps its hold meanwhile and lets go once the arm is home; the next try holds again."""
    result = run(drive_pack, cell, "l2_internals", scripted={HELD: ["failed_engagement"]})
    assert result.complete, result.summary()
    failed = next(i for i in result.intervals if i.action == HELD)
    assert failed.outcome == "failed_engagement"
    after = min((i for i in result.intervals if i.arm == failed.arm and i.start >= failed.end - 1e-9),
                key=lambda i: i.start)
    assert after.role is Role.RETREAT and after.part == failed.part and after.outcome == "success"
    assert after.start == pytest.approx(failed.end)
    pieces = {i.role: i for i in result.intervals if i.held == HELD}
    holding, release = pieces[Role.HOLDING], pieces[Role.LET_GO]
    assert holding.end == pytest.approx(after.end) and release.start == pytest.approx(after.end)
    assert any(i.action == f"{HELD}#2" and i.outcome == "success" for i in result.intervals)
    scene = load_scene(SCENES / "l2_internals.yaml", drive_pack)
    assert audit_run(drive_pack, scene, cell, result.intervals).passed


class _StopsOnItsWayHome(KinematicExecutor):
    """Ctrl-C while an arm goes home to get clear of a held part (the stop every executor has, at
    that moment); an idle arm's move home, which names no part, goes on."""

    def start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        super().start(arm, action, start_pose)
        if action.role is Role.RETREAT and action.part is not None:
            self.stop_all("Ctrl-C")


def test_a_stop_while_the_failed_arm_gets_clear_leaves_no_hold_open(drive_pack: Pack, cell: Cell) -> None:
    executor = _StopsOnItsWayHome(KinematicSettings(scripted={HELD: ["failed_engagement"]}))
    executor.setup(cell)
    scheduler = Scheduler(drive_pack, cell, executor)
    result = scheduler.run(load_scene(SCENES / "l2_internals.yaml", drive_pack))
    assert not scheduler.state.holding and not scheduler.state.running and not scheduler.state.clearing
    assert result.blocked["actuator_screw_1"] == "retreat stopped: stopped: Ctrl-C"
    pieces = {i.role for i in result.intervals if i.held == HELD}
    assert pieces == {Role.TAKE_HOLD, Role.HOLDING}  # nothing is sent after a stop: no let-go


def test_failed_engagement_is_retried_with_the_next_offset_while_work_goes_on(drive_pack: Pack,
                                                                            cell: Cell) -> None:
    result = run(drive_pack, cell, "l1_lid",
                 scripted={"screw_3/unscrew": ["failed_engagement", "failed_engagement"]})
    assert result.complete
    tries = [i for i in result.intervals if i.part == "screw_3" and i.template == "unscrew"]
    assert [(t.action, t.outcome) for t in tries] == [
        ("screw_3/unscrew", "failed_engagement"), ("screw_3/unscrew#2", "failed_engagement"),
        ("screw_3/unscrew#3", "success")]
    between = [i for i in result.intervals if tries[0].end <= i.start < tries[1].start]
    assert any(i.part != "screw_3" for i in between)  # other ready work ran before the retry
    factory = ActionFactory(drive_pack, cell.bins)
    screw = next(p for p in load_scene(SCENES / "l1_lid.yaml", drive_pack).instances if p.id == "screw_3")
    first, second = (factory.resolve(drive_pack.templates["unscrew"], screw, k) for k in (0, 1))
    assert first_pose(second)[0] - first_pose(first)[0] == pytest.approx(0.0005)  # the drive: +0.5 mm in x


def test_a_screw_that_never_engages_blocks_the_lid_and_ends_the_run(drive_pack: Pack, cell: Cell) -> None:
    result = run(drive_pack, cell, "full_teardown", scripted={"screw_3/unscrew": ["failed_engagement"] * 4})
    assert not result.complete
    assert result.blocked == {"screw_3": "unscrew failed: failed_engagement on try 4 of 4"}
    assert result.waiting["lid"] == "waits for screw_3 (lid_screws_hold_lid)"
    assert result.waiting["platter"] == "waits for lid (lid_blocks_internals); platter_holder (holder_clamps_platter)"
    assert result.waiting["pcb"].startswith("on side 'bottom'; the device was not turned over (screw_3)")
    others = {f"screw_{i}" for i in (1, 2, 4, 5, 6, 7)}
    assert others <= set(result.removed)
    assert "blocked  screw_3: unscrew failed: failed_engagement on try 4 of 4" in result.summary()


def test_a_part_held_from_the_start_on_a_side_never_turned_up_is_blocked_not_waiting(
        drive_pack: Pack, cell: Cell) -> None:
    executor = KinematicExecutor(KinematicSettings())
    executor.setup(cell)
    scene = load_scene(SCENES / "full_teardown.yaml", drive_pack)
    result = Scheduler(drive_pack, cell, executor).run(scene, blocked={"lid": "held", "pcb": "held too"})
    assert result.blocked == {"lid": "held", "pcb": "held too"}
    assert "pcb" not in result.waiting  # said once, as blocked
    assert result.waiting["case"] == "on side 'bottom'; the device was not turned over (lid, pcb)"


def test_a_failure_outside_the_retry_policy_blocks_at_once(drive_pack: Pack, cell: Cell) -> None:
    # the paper's resistance stop: the guarded lid lift meets a screw that still holds
    result = run(drive_pack, cell, "l1_lid", scripted={"lid/lift_cover": ["resistance_stop"]})
    assert result.blocked == {"lid": "lift_cover failed: resistance_stop on try 1 of 2"}
    assert [i.outcome for i in result.intervals if i.part == "lid"] == ["resistance_stop"]


def test_a_slip_is_within_the_unscrew_retry_policy(drive_pack: Pack, cell: Cell) -> None:
    result = run(drive_pack, cell, "l1_lid", scripted={"screw_2/unscrew": ["slip"]})
    assert result.complete
    assert [i.outcome for i in result.intervals if i.template == "unscrew" and i.part == "screw_2"] == [
        "slip", "success"]


def test_seeded_fault_rates_are_reproducible(drive_pack: Pack, cell: Cell) -> None:
    faults = FaultRates(failed_engagement=0.3)
    first = run(drive_pack, cell, "l2_internals", seed=7, faults=faults)
    again = run(drive_pack, cell, "l2_internals", seed=7, faults=faults)
    other = run(drive_pack, cell, "l2_internals", seed=8, faults=faults)
    assert first.intervals == again.intervals
    assert first.intervals != other.intervals
    assert any(i.outcome == "failed_engagement" for i in first.intervals)


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_quality_bound_is_below_the_makespan(drive_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(drive_pack, cell, scene)
    quality = measure_quality(result.intervals, result.edges, cell)
    assert quality.makespan == pytest.approx(result.makespan)
    assert 0 < quality.lower_bound <= quality.makespan + 1e-9
    assert quality.critical_path <= quality.lower_bound and quality.max_arm_load <= quality.lower_bound
    assert quality.serial >= quality.makespan - 1e-9
    for arm in cell.arms:
        assert quality.busy[arm] + quality.idle[arm] == pytest.approx(quality.makespan)


def test_parts_revealed_during_the_run_are_scheduled_too(drive_pack: Pack, cell: Cell) -> None:
    lid_layer = load_scene(SCENES / "l1_lid.yaml", drive_pack).instances
    internals = load_scene(SCENES / "l2_internals.yaml", drive_pack).instances
    result = run(drive_pack, cell, "l1_lid", reveals={"lid/drop_cover": internals})
    assert result.complete
    assert set(result.removed) == {p.id for p in (*lid_layer, *internals)}
    lid_gone = max(i.end for i in result.intervals if i.part == "lid")
    assert all(i.start >= lid_gone for i in result.intervals if i.part in {p.id for p in internals})
    assert any(e.target == "platter" for e in result.edges)  # their edges were made when they appeared


def _with_actions(pack: Pack, label: str, actions: tuple[str, ...]) -> Pack:
    """The pack with one label removed by other templates."""
    changed = replace(pack.labels[label], actions=actions)
    return replace(pack, labels=MappingProxyType({**pack.labels, label: changed}))


def _with_retry(pack: Pack, template: str, retry: RetryPolicy) -> Pack:
    """The pack with one template retried by another policy."""
    changed = replace(pack.templates[template], retry=retry)
    return replace(pack, templates=MappingProxyType({**pack.templates, template: changed}))


def test_a_hold_on_a_later_action_starts_a_job_of_its_own(drive_pack: Pack, cell: Cell) -> None:
    pack = _with_actions(drive_pack, "screw", ("unscrew", "unscrew_held", "drop_screw"))
    result = run(pack, cell, "l1_lid")
    assert result.complete
    held = [i for i in result.intervals if i.part == "screw_1"]
    assert [(i.role, i.template) for i in held] == [
        (Role.OPERATE, "unscrew"), (Role.TAKE_HOLD, "hold"), (Role.OPERATE, "unscrew_held"),
        (Role.TRANSIT, "transit"), (Role.HOLDING, "holding"), (Role.LET_GO, "unhold"), (Role.OPERATE, "drop_screw")]


def test_a_failed_flip_is_retried_by_its_own_policy(drive_pack: Pack, cell: Cell) -> None:
    assert drive_pack.templates["flip_over"].retry.tries == 1
    pack = _with_retry(drive_pack, "flip_over",
                       RetryPolicy(tries=2, on=frozenset({"lost_suction"}), offsets=((0.002, 0.0, 0.0),)))
    result = run(pack, cell, "full_teardown", scripted={"device:top->bottom/flip_over": ["lost_suction"]})
    assert result.complete
    flips = [(i.action, i.outcome, i.from_side, i.to_side) for i in result.intervals if i.role is Role.REORIENT]
    assert flips == [("device:top->bottom/flip_over", "lost_suction", "top", "bottom"),
                     ("device:top->bottom/flip_over#2", "success", "top", "bottom")]


def test_a_flip_that_fails_for_good_ends_the_run_saying_why(drive_pack: Pack, cell: Cell) -> None:
    result = run(drive_pack, cell, "full_teardown", scripted={"device:top->bottom/flip_over": ["lost_suction"]})
    assert result.blocked == {"device:top->bottom": "flip_over failed: lost_suction on try 1 of 1"}
    assert result.waiting["pcb"] == ("on side 'bottom'; the device was not turned over "
                                     "(device:top->bottom)")


def test_a_failed_grip_is_retried_and_reported_as_the_holds(drive_pack: Pack, cell: Cell) -> None:
    grip = "actuator_screw_1/unscrew_held/hold"
    retried = run(drive_pack, cell, "l2_internals", scripted={grip: ["lost_suction"]})
    assert retried.complete
    assert [i.outcome for i in retried.intervals if i.action == grip] == ["lost_suction", "success"]
    given_up = run(drive_pack, cell, "l2_internals", scripted={grip: ["lost_suction"] * 4})
    assert given_up.blocked == {"actuator_screw_1": "hold for unscrew_held failed: lost_suction, 4 times"}


def test_a_scene_that_starts_on_a_side_with_no_way_back_says_so(drive_pack: Pack, cell: Cell) -> None:
    scene = load_scene(SCENES / "full_teardown.yaml", drive_pack)
    bottom_first = Scene(scene.instances, "bottom", scene.start)
    result = run(drive_pack, cell, bottom_first)
    assert set(result.removed) == {p.id for p in scene.instances if drive_pack.side_of(p.label) == "bottom"}
    assert result.blocked == {"device:bottom->top": "pack 'test_drive' has no reorientation from 'bottom' to 'top'"}
    from engine.order.planner import plan_scene

    plan = plan_scene(drive_pack, bottom_first)
    assert plan.unfinished["lid"] == "on side 'top'; pack 'test_drive' has no reorientation from 'bottom' to 'top'"


def test_scripts_reach_parts_named_by_default(drive_pack: Pack, cell: Cell) -> None:
    from engine.scene.loader import parse_scene

    scene = parse_scene("egrap_scene: 1\ninstances:\n  - {label: screw, position: [0.0, 0.0, 0.027]}\n", drive_pack)
    result = run(drive_pack, cell, scene, scripted={"screw#1/unscrew": ["failed_engagement"] * 4})
    assert result.blocked == {"screw#1": "unscrew failed: failed_engagement on try 4 of 4"}


def test_a_part_revealed_on_the_other_side_waits_for_the_flip(drive_pack: Pack, cell: Cell) -> None:
    underneath = PartInstance.make("hidden_screw", "case_bottom_screw", (0.0, 0.0, 0.028))
    result = run(drive_pack, cell, "l1_lid", reveals={"screw_1/drop_screw": [underneath]})
    assert result.complete and "hidden_screw" in result.removed
    flip_end = next(i.end for i in result.intervals if i.role is Role.REORIENT)
    assert min(i.start for i in result.intervals if i.part == "hidden_screw") >= flip_end


def test_a_part_no_arm_can_reach_is_reported(drive_pack: Pack, cell: Cell) -> None:
    far = Scene((PartInstance.make("far_screw", "screw", (2.5, 0.0, 0.027)),), "top")
    result = run(drive_pack, cell, far)
    assert result.waiting == {"far_screw": "out of reach of every arm with 'screwdriver'"}


@pytest.mark.parametrize(("tie_breaks", "first"), [(("priority", "short_move"), "loose_screw"),
                                                   (("priority", "critical_path", "short_move"), "chain_screw")])
def test_the_packs_tie_breaks_order_the_schedule_as_they_order_the_plan(drive_pack: Pack, cell: Cell,
                                                                      tie_breaks: tuple[str, ...], first: str) -> None:
    from engine.order.planner import plan_scene

    pack = replace(drive_pack, tie_breaks=tie_breaks)
    scene = load_scene(DATA / "chain_or_near.yaml", pack)
    result = run(pack, cell, scene)
    screws = [i.part for i in sorted(result.intervals, key=lambda i: i.start) if i.template == "unscrew"]
    assert screws[0] == "chain_screw"  # among what the pack's keys tie, the scheduler's look-ahead
    assert plan_scene(pack, scene, cell.bins).part_order[0] == first


def test_without_short_move_ties_go_by_id_in_plan_and_schedule(drive_pack: Pack, cell: Cell) -> None:
    from engine.order.planner import plan_scene

    pack = replace(drive_pack, tie_breaks=("priority",))
    scene = load_scene(SCENES / "l1_lid.yaml", pack)
    result = run(pack, cell, scene)
    screws = [i.part for i in sorted(result.intervals, key=lambda i: i.start) if i.template == "unscrew"]
    assert screws == sorted(p.id for p in scene.instances if p.label == "screw")
    assert plan_scene(pack, scene, cell.bins).part_order[:7] == screws


def test_a_retry_goes_after_fresh_work_that_ties_on_the_packs_keys(drive_pack: Pack, cell: Cell) -> None:
    result = run(drive_pack, cell, "l1_lid", scripted={"screw_1/unscrew": ["failed_engagement"]})
    unscrews = [i for i in sorted(result.intervals, key=lambda i: i.start) if i.template == "unscrew"]
    assert unscrews[0].part == "screw_1" and unscrews[0].outcome == "failed_engagement"
    assert unscrews[-1].part == "screw_1" and unscrews[-1].attempt == 1  # every fresh screw went first


class _SortsEveryCandidate(Decisions):
    """The decision as first written: every (part, arm) pair keyed and sorted, at every decision."""

    def candidates(self, free: list[str], taken: set[str], employing: set[str] | None = None,
                   finishing: Iterable[str] = ()) -> Iterator[tuple[str, str, str | None]]:
        state = self.state
        running = state.worked_on()
        finishing = [a for a in finishing if a not in free]
        policy = self.policy
        found = []
        for part_id in state.graph.ready:
            if part_id in running:
                continue
            part = state.graph.instance(part_id)
            progress = state.progress.setdefault(part_id, Progress())
            template = state.pack.templates[state.pack.labels[part.label].actions[progress.index]]
            target = part.position if progress.attempt == 0 else add(
                part.position, rotate(part.orientation, template.retry.offset_for(progress.attempt)))
            work = remaining_work(state.graph, [part_id])[part_id]
            job_end = self.job_end(part.label, progress.index)
            for arm in (*free, *finishing) if template.hold is not None else free:  # finishing: held jobs only
                if template.capability not in state.arms[arm].capabilities or not self.reaches(arm, target):
                    continue
                holder = None
                if template.hold is not None:
                    holder = next((h for h in free if h != arm
                                   and template.hold.capability in state.arms[h].capabilities), None)
                    if holder is None:
                        continue
                if employing is not None and arm not in employing and holder not in employing:
                    continue
                travel = math.dist(state.pose[arm], target) if policy.short_move else 0.0
                if policy.short_move and job_end is not None and math.dist(state.pose[arm], job_end) > 1e-3:
                    travel -= math.dist(job_end, target)  # what taking it now saves against later
                found.append(((*policy.part_key(part.label, work), -work, progress.attempt, travel, part_id, arm),
                              arm, part_id, holder))
        for _, arm, part_id, holder in sorted(found, key=lambda c: c[0]):
            if arm not in taken and holder not in taken:
                yield arm, part_id, holder


@pytest.mark.parametrize("tie_breaks", [("priority", "short_move"), ("priority", "critical_path", "short_move"),
                                        ("critical_path", "priority")])
@pytest.mark.parametrize("seed", [1, 2])
def test_the_indexed_decision_equals_sorting_every_candidate(drive_pack: Pack, cell: Cell,
                                                             tie_breaks: tuple[str, ...], seed: int) -> None:
    from egrap.scene_generators.synthetic_drive import synthetic_scene

    pack = replace(drive_pack, tie_breaks=tie_breaks)
    faults = FaultRates(failed_engagement=0.2, slip=0.1, lost_suction=0.2)
    internals = load_scene(SCENES / "l2_internals.yaml", pack)
    platter = next(p for p in internals.instances if p.label == "platter")
    without_platter = Scene(tuple(p for p in internals.instances if p is not platter), "top")
    dry = run(pack, cell, without_platter, seed=seed, faults=faults)
    first = next(i.part for i in sorted(dry.intervals, key=lambda i: i.end) if i.template == "drop_screw")
    cases = [(load_scene(SCENES / "full_teardown.yaml", pack), {}),
             (Scene(tuple(p for p in synthetic_scene(120) if math.dist(p.position, (0, 0, 0)) < 0.5), "top"), {}),
             # the platter is seen once the first screw is out: the holder screws' chains grow by one
             (without_platter, {f"{first}/drop_screw": [platter]})]
    for scene, reveals in cases:
        runs = []
        for decisions in (Decisions, _SortsEveryCandidate):
            executor = KinematicExecutor(KinematicSettings(seed=seed, faults=faults, reveals=reveals))
            executor.setup(cell)
            runs.append(Scheduler(pack, cell, executor, decisions=decisions).run(scene))
        assert runs[0].intervals == runs[1].intervals
        assert len(runs[0].intervals) > 20


def test_a_tool_change_goes_ahead_while_the_other_arm_works_where_the_job_goes_next() -> None:
    """On the laptop, the tooling arm's change to the Torx bit does not wait for the space its board
    screw needs: it runs while the manipulation arm works, and the screw is unscrewed once that
    space is clear, the move from the rack made alone first (a transit); the audit passes."""
    pack, cell = load_pack("laptop_14"), load_cell(REPO / "device_packs" / "cells" / "laptop_cell.yaml")
    scene = load_scene(REPO / "device_packs" / "laptop_14" / "scenes" / "full_teardown.yaml", pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor).run(scene)
    assert result.complete and audit_run(pack, scene, cell, result.intervals).passed
    change = next(i for i in result.intervals if i.role is Role.TOOL_CHANGE and i.tool == "torx_t5")
    meanwhile = [i for i in result.intervals
                 if i.arm == "manipulation" and i.start < change.end and i.end > change.start]
    assert meanwhile, "the manipulation arm stood idle through the tool change"
    transit, op = sorted((i for i in result.intervals if i.arm == "tooling" and i.start >= change.end - 1e-9),
                         key=lambda i: i.start)[:2]
    assert transit.part == op.part == change.part and transit.role is Role.TRANSIT and op.role is Role.OPERATE
    assert transit.held == op.action and op.start == pytest.approx(transit.end)


def test_the_move_from_the_rack_gives_its_space_back_once_the_arm_is_there() -> None:
    """The laptop's move from the rack to the first board screw crosses the battery: made alone, its
    space is free once the screwdriver is at the screw, and the vacuum arm sets off for the battery
    while the screw is still being loosened (before, it waited for the unscrew to end: 209.1 s, now
    207.3 s simulated); the bound is the same, a bound still."""
    pack, cell = load_pack("laptop_14"), load_cell(REPO / "device_packs" / "cells" / "laptop_cell.yaml")
    scene = load_scene(REPO / "device_packs" / "laptop_14" / "scenes" / "full_teardown.yaml", pack)
    result = run(pack, cell, scene)
    assert result.complete and audit_run(pack, scene, cell, result.intervals).passed
    transit = next(i for i in result.intervals if i.role is Role.TRANSIT and i.part == "board_screw_3")
    op = next(i for i in result.intervals if i.action == transit.held)
    assert any(i.arm == "manipulation" and transit.end - 1e-9 <= i.start < op.end for i in result.intervals)
    quality = measure_quality(result.intervals, result.edges, cell, result.moves)
    assert quality.lower_bound <= quality.makespan


def test_an_arm_standing_in_the_space_a_job_waits_for_at_the_rack_goes_home() -> None:
    """The laptop's tooling arm changes to its Torx bit while the vacuum arm unplugs the fan and
    then stands where the screwdriver must go. Once a move home crossing the space the screwdriver
    claimed at the rack did not go, and the board screw was never unscrewed; an idle arm now goes
    home at once (before the claim), and the screwdriver leaves the rack only once it is home. (The
    change made as the job starts: ahead of need, it is made while the connectors are unplugged,
    tests/test_tools_ahead.py.)"""
    pack, cell = load_pack("laptop_14"), load_cell(REPO / "device_packs" / "cells" / "laptop_cell.yaml")
    full = load_scene(REPO / "device_packs" / "laptop_14" / "scenes" / "full_teardown.yaml", pack)
    scene = Scene(tuple(p for p in full.instances if p.id in {"battery_connector", "fan_connector", "board_screw_3"}),
                  full.side)
    executor = KinematicExecutor()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor, decisions=ChangesOnNeed).run(scene)
    assert result.complete, result.summary()
    change = next(i for i in result.intervals if i.role is Role.TOOL_CHANGE and i.arm == "tooling")
    home = next(i for i in result.intervals if i.role is Role.RETREAT)
    transit = next(i for i in result.intervals if i.role is Role.TRANSIT and i.arm == "tooling")  # from the rack
    assert home.arm == "manipulation" and home.start < change.end  # idle, it went home at once
    assert transit.start >= home.end - 1e-9
    assert audit_run(pack, scene, cell, result.intervals).passed


def _along(start: Vec3, end: Vec3, k: int, pieces: int) -> Vec3:
    """The point ``k`` of ``pieces`` equal steps along the straight line from ``start`` to ``end``."""
    x, y, z = (a + (b - a) * k / pieces for a, b in zip(start, end, strict=True))
    return x, y, z


def test_two_idle_arms_each_in_the_way_of_the_others_move_home_do_not_both_wait(hdd_pack: Pack) -> None:
    """Under many faults (a run of egrap/scene_generators/random_hdd.py) the screwdriver stopped on a screw it
    could not engage, beside the vacuum arm that had let go of the actuator screw next to it: each
    arm's move home met the other's box, both waited, and the run stalled with work ready. Where
    the boxes meet, the tools themselves are tested: one arm passes and goes home."""
    cell = load_cell()
    executor = KinematicExecutor()
    executor.setup(cell)
    scheduler = Scheduler(hdd_pack, cell, executor)
    state = scheduler.reset(Scene((), "top"))
    state.pose.update(tooling=(0.045, 0.01, 0.02), manipulation=(-0.061, -0.026, 0.07))
    reservations = scheduler.reservations
    standing = reservations.standing()
    for arm, other in (("tooling", "manipulation"), ("manipulation", "tooling")):
        move_home = ActionFactory.retreat(cell.arms[arm], 1)
        boxes = [box for space in reservations.spaces(arm, (move_home,)) for box in space]
        assert any(standing[other].overlaps(box) for box in boxes)  # what made both wait
    (retreat,) = reservations.retreats(["tooling", "manipulation"], [], {"tooling", "manipulation"})
    other = "tooling" if retreat.arm == "manipulation" else "manipulation"  # it goes when the first is home
    start, home, mover = state.pose[retreat.arm], cell.arms[retreat.arm].home, cell.arms[retreat.arm].tool
    line = tuple(_along(start, home, k, 200) for k in range(201))
    tool = cell.arms[other].tool
    here = Sweep((state.pose[other],), tool.radius, tool.length)
    assert closest(Sweep(line, mover.radius, mover.length), here, cell.margin + SAMPLE) is None  # the audit's geometry


def test_a_held_job_decided_while_its_arm_goes_home_starts_once_it_is_home(hdd_pack: Pack) -> None:
    """An arm on its move home counts as finishing a job, so a held job may be decided for it, the
    other arm taking hold meanwhile. The job used to be left queued when the move home ended: it
    never started, and the holder held for ever."""
    cell = load_cell()
    scene = Scene((PartInstance.make("pivot", "actuator_screw", (0.0, 0.0, 0.03), (0.006, 0.006)),), "top")
    executor = KinematicExecutor()
    executor.setup(cell)
    scheduler = Scheduler(hdd_pack, cell, executor)
    state = scheduler.reset(scene)
    state.pose["tooling"] = (0.15, -0.1, 0.15)  # away from home, where a failure may leave it
    home = ActionFactory.retreat(cell.arms["tooling"], 1)
    state.retreats = 1
    scheduler.jobs.start(Start("tooling", None, (home,), None, scheduler.reservations.spaces("tooling", (home,))))
    result = scheduler.cycle()
    assert result.complete and result.removed == ("pivot",)
    hold = next(i for i in result.intervals if i.role is Role.TAKE_HOLD)
    unscrew = next(i for i in result.intervals if i.template == "unscrew_held")
    assert hold.start < result.intervals[0].end <= unscrew.start  # taken while it went home
    assert audit_run(hdd_pack, scene, cell, result.intervals).passed


@pytest.mark.parametrize("hold_at", [(-0.12, 0.0, 0.0), (0.0, 0.12, 0.0)])  # away from the screw bin
def test_a_holder_far_from_the_screw_lets_go_as_the_held_unscrew_ends(drive_pack: Pack, cell: Cell,
                                                                      hold_at: tuple[float, float, float]) -> None:
    """Where the let-go's space is clear of the screw's carry to its bin, the holder lets go as the
    held unscrew ends, while the screw is carried off; the audit checks the two moves apart. (At the
    drive's own 50 mm the two tools stand too close: the holder lets go after the carry.)"""
    held = drive_pack.templates["unscrew_held"]
    assert held.hold is not None
    far = replace(held, hold=replace(held.hold, offset=hold_at))
    pack = replace(drive_pack, templates=MappingProxyType({**drive_pack.templates, "unscrew_held": far}))
    scene = load_scene(SCENES / "l2_internals.yaml", pack)
    result = run(pack, cell, scene)
    assert result.complete and audit_run(pack, scene, cell, result.intervals).passed
    ops = [i for i in result.intervals if i.template == "unscrew_held"]
    for op in ops:
        pieces = {i.role: i for i in result.intervals if i.held == op.action}
        carry = next(i for i in result.intervals if i.arm == op.arm and i.start == pytest.approx(op.end))
        assert carry.template == "drop_screw"
        assert pieces[Role.HOLDING].end == pytest.approx(op.end)
        assert pieces[Role.LET_GO].start == pytest.approx(op.end) and op.end < carry.end
