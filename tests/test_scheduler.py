"""The dual-arm run on the HDD scenes, checked on the timeline itself."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.actions import ActionFactory
from engine.cell import Cell, load_cell
from engine.pack_model import Pack
from engine.quality import measure_quality
from engine.scene import Scene, load_scene
from engine.scheduler import RunResult, Scheduler
from engine.timeline import Interval
from engine.workspace import action_boxes, any_overlap
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings

SCENES = Path(__file__).resolve().parents[1] / "device_packs" / "hdd_3_5" / "scenes"
LAYER_SCENES = ["l1_lid", "l2_internals", "l3_bottom", "full_teardown"]


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def run(pack: Pack, cell: Cell, scene: str | Scene, **settings: object) -> RunResult:
    executor = KinematicExecutor(KinematicSettings(**settings))  # type: ignore[arg-type]
    executor.setup(cell)
    if isinstance(scene, str):
        scene = load_scene(SCENES / f"{scene}.yaml", pack)
    return Scheduler(pack, cell, executor).run(scene)


def _overlap_in_time(a: Interval, b: Interval) -> bool:
    return a.start < b.end - 1e-9 and b.start < a.end - 1e-9


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_every_part_is_removed(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    assert result.complete, result.summary()
    assert len(result.removed) == len(load_scene(SCENES / f"{scene}.yaml", hdd_pack).instances)


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_arm_ever_does_two_things_at_once(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    for arm in cell.arms:
        mine = sorted((i for i in result.intervals if i.arm == arm), key=lambda i: i.start)
        assert all(a.end <= b.start + 1e-9 for a, b in zip(mine, mine[1:])), arm


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_action_runs_on_an_arm_without_its_capability(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    assert result.intervals
    for interval in result.intervals:
        assert interval.capability in cell.arms[interval.arm].capabilities, interval


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_no_action_starts_before_its_predecessors_are_gone(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    by_part: dict[str, list[Interval]] = {}
    for interval in result.intervals:
        if interval.part is not None:
            by_part.setdefault(interval.part, []).append(interval)
    assert result.edges
    for edge in result.edges:
        before_done = max(i.end for i in by_part[edge.source])
        after_starts = min(i.start for i in by_part[edge.target])
        assert before_done <= after_starts + 1e-9, edge


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_concurrent_actions_never_share_workspace(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    observed = {p.id: p for p in load_scene(SCENES / f"{scene}.yaml", hdd_pack).instances}
    factory = ActionFactory(hdd_pack, cell.bins)

    def boxes(i: Interval):  # noqa: ANN202
        action = factory.resolve(hdd_pack.templates[i.template], observed[i.part], i.attempt)
        return action_boxes((action,), cell.arms[i.arm].tool, cell.margin)

    ops = [i for i in result.intervals if i.part is not None and i.template in hdd_pack.templates]
    concurrent = 0
    for a in ops:
        for b in ops:
            if a.arm < b.arm and a.part != b.part and _overlap_in_time(a, b):
                concurrent += 1
                assert not any_overlap(boxes(a), boxes(b)), (a, b)
    if scene == "l2_internals":
        assert concurrent > 0  # the arms really did work in parallel here


def test_a_held_unscrew_reserves_both_arms(hdd_pack: Pack, cell: Cell) -> None:
    result = run(hdd_pack, cell, "l2_internals")
    op = next(i for i in result.intervals if i.template == "unscrew_held")
    holding = next(i for i in result.intervals if i.action == f"{op.action}/holding")
    take = next(i for i in result.intervals if i.action == f"{op.action}/hold")
    release = next(i for i in result.intervals if i.action == f"{op.action}/unhold")
    assert holding.arm == take.arm == release.arm == "manipulation" and op.arm == "tooling"
    assert take.end == pytest.approx(op.start) and holding.start == pytest.approx(op.start)
    assert holding.end == pytest.approx(op.end) and release.start == pytest.approx(op.end)


def test_failed_engagement_is_retried_with_the_next_offset_while_work_goes_on(hdd_pack: Pack,
                                                                            cell: Cell) -> None:
    result = run(hdd_pack, cell, "l1_lid",
                 scripted={"screw_3/unscrew": ["failed_engagement", "failed_engagement"]})
    assert result.complete
    tries = [i for i in result.intervals if i.part == "screw_3" and i.template == "unscrew"]
    assert [(t.action, t.outcome) for t in tries] == [
        ("screw_3/unscrew", "failed_engagement"), ("screw_3/unscrew#2", "failed_engagement"),
        ("screw_3/unscrew#3", "success")]
    between = [i for i in result.intervals if tries[0].end <= i.start < tries[1].start]
    assert any(i.part != "screw_3" for i in between)  # other ready work ran before the retry
    factory = ActionFactory(hdd_pack, cell.bins)
    screw = next(p for p in load_scene(SCENES / "l1_lid.yaml", hdd_pack).instances if p.id == "screw_3")
    first, second = (factory.resolve(hdd_pack.templates["unscrew"], screw, k) for k in (0, 1))
    assert second.steps[0].pose[0] - first.steps[0].pose[0] == pytest.approx(0.0004)


def test_a_screw_that_never_engages_blocks_the_lid_and_ends_the_run(hdd_pack: Pack, cell: Cell) -> None:
    result = run(hdd_pack, cell, "full_teardown", scripted={"screw_3/unscrew": ["failed_engagement"] * 4})
    assert not result.complete
    assert result.blocked == {"screw_3": "unscrew failed: failed_engagement on try 4 of 4"}
    assert result.waiting["lid"] == "waits for screw_3"
    assert result.waiting["platter"] == "waits for lid, platter_holder"
    assert result.waiting["pcb"].startswith("on side 'bottom'; the device was not turned over (screw_3)")
    others = {f"screw_{i}" for i in (1, 2, 4, 5, 6, 7)}
    assert others <= set(result.removed)
    assert "blocked  screw_3: unscrew failed: failed_engagement on try 4 of 4" in result.summary()


def test_a_failure_outside_the_retry_policy_blocks_at_once(hdd_pack: Pack, cell: Cell) -> None:
    # the paper's resistance stop: the guarded lid lift meets a screw that still holds
    result = run(hdd_pack, cell, "l1_lid", scripted={"lid/lift_cover": ["resistance_stop"]})
    assert result.blocked == {"lid": "lift_cover failed: resistance_stop on try 1 of 2"}
    assert [i.outcome for i in result.intervals if i.part == "lid"] == ["resistance_stop"]


def test_a_slip_is_within_the_unscrew_retry_policy(hdd_pack: Pack, cell: Cell) -> None:
    result = run(hdd_pack, cell, "l1_lid", scripted={"screw_2/unscrew": ["slip"]})
    assert result.complete
    assert [i.outcome for i in result.intervals if i.template == "unscrew" and i.part == "screw_2"] == [
        "slip", "success"]


def test_seeded_fault_rates_are_reproducible(hdd_pack: Pack, cell: Cell) -> None:
    faults = FaultRates(failed_engagement=0.3)
    first = run(hdd_pack, cell, "l2_internals", seed=7, faults=faults)
    again = run(hdd_pack, cell, "l2_internals", seed=7, faults=faults)
    other = run(hdd_pack, cell, "l2_internals", seed=8, faults=faults)
    assert first.intervals == again.intervals
    assert first.intervals != other.intervals
    assert any(i.outcome == "failed_engagement" for i in first.intervals)


@pytest.mark.parametrize("scene", LAYER_SCENES)
def test_quality_bound_is_below_the_makespan(hdd_pack: Pack, cell: Cell, scene: str) -> None:
    result = run(hdd_pack, cell, scene)
    quality = measure_quality(result.intervals, result.edges, cell)
    assert quality.makespan == pytest.approx(result.makespan)
    assert 0 < quality.lower_bound <= quality.makespan + 1e-9
    assert quality.critical_path <= quality.lower_bound and quality.max_arm_load <= quality.lower_bound
    assert quality.serial >= quality.makespan - 1e-9
    for arm in cell.arms:
        assert quality.busy[arm] + quality.idle[arm] == pytest.approx(quality.makespan)


def test_parts_revealed_during_the_run_are_scheduled_too(hdd_pack: Pack, cell: Cell) -> None:
    internals = load_scene(SCENES / "l2_internals.yaml", hdd_pack).instances
    result = run(hdd_pack, cell, "l1_lid", reveals={"lid/drop_cover": internals})
    assert result.complete
    assert len(result.removed) == 8 + len(internals)
    lid_gone = max(i.end for i in result.intervals if i.part == "lid")
    assert all(i.start >= lid_gone for i in result.intervals if i.part in {p.id for p in internals})
    assert any(e.target == "platter" for e in result.edges)  # their edges were made when they appeared
