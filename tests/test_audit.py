"""The independent safety audit: it passes the shipped runs and names what a bad timeline breaks."""
from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from egrap.scheduling import schedule_scene
from engine.actions.roles import Role
from engine.audit.checks import AuditReport, IntervalRole, audit_run, read_roles
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import InvalidPartError, SafetyViolation
from engine.pack.model import Pack
from engine.records import FailureReason, Interval
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings
from executors.registry import load_registry
from tests.conftest import CELL, DRIVE_SCENES, REPO, egrap

SHIPPED_SCENES = REPO / "device_packs" / "hdd_3_5" / "scenes"
SCENES = DRIVE_SCENES  # hand-made timelines name the test drive's parts and rules


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell(CELL)


_PIECES = {"hold": Role.TAKE_HOLD, "holding": Role.HOLDING, "unhold": Role.LET_GO}


def iv(arm: str, action: str, start: float, end: float, outcome: str = "success") -> Interval:
    """A hand-made interval, written in the test's shorthand (``part/template``,
    ``part/template/holding``, ``device:top->bottom/flip``) with its typed fields set to match."""
    head, _, last = action.rpartition("/")
    if action.startswith("device:"):
        from_side, to_side = head[len("device:"):].split("->")
        return Interval(arm, action, last.split("#")[0], "whatever", None, "reorient", start, end, outcome,
                        role=Role.REORIENT, from_side=from_side, to_side=to_side)
    if last in _PIECES:
        return Interval(arm, action, last, "whatever", head.split("/")[0], "hold", start, end, outcome,
                        role=_PIECES[last], held=head, held_template=head.split("/")[1].split("#")[0])
    return Interval(arm, action, last.split("#")[0], "whatever", head.split("/")[0], "other", start, end, outcome)


def screw_chain(arm: str, screw: str, start: float) -> list[Interval]:
    return [iv(arm, f"{screw}/unscrew", start, start + 5), iv(arm, f"{screw}/drop_screw", start + 5, start + 7)]


def part_chain(arm: str, part: str, take: str, drop: str, start: float) -> list[Interval]:
    return [iv(arm, f"{part}/{take}", start, start + 3), iv(arm, f"{part}/{drop}", start + 3, start + 5)]


def full_scene(pack: Pack) -> Scene:
    return load_scene(SCENES / "full_teardown.yaml", pack)


def audit(pack: Pack, cell: Cell, intervals: list[Interval], scene: Scene | None = None) -> AuditReport:
    return audit_run(pack, scene or full_scene(pack), cell, intervals)


def messages(report: AuditReport) -> list[str]:
    return [v.format() for v in report.violations]


# -- the shipped runs pass -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["l1_lid", "l2_internals", "l3_bottom", "full_teardown"])
def test_the_schedules_of_the_shipped_scenes_pass(hdd_pack: Pack, name: str) -> None:
    """Each shipped scene, scheduled by the shipped pack on the shipped default cell, passes the audit."""
    cell = load_cell()
    scene = load_scene(SHIPPED_SCENES / f"{name}.yaml", hdd_pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(hdd_pack, cell, executor).run(scene)
    report = audit_run(hdd_pack, scene, cell, run.intervals)
    assert report.passed, messages(report)
    assert report.checks > len(run.intervals)
    assert report.summary() == f"passed, {report.checks} checks"


@pytest.mark.parametrize(("name", "settings"), [
    ("l1_lid", {"scripted": {"screw_3/unscrew": ["failed_engagement", "slip"]}}),
    ("l2_internals", {"scripted": {"actuator_screw_1/unscrew_held/hold": ["lost_suction"]}}),
    ("l2_internals", {"seed": 7, "faults": FaultRates(failed_engagement=0.3, lost_suction=0.2)}),
    ("full_teardown", {"seed": 3, "faults": FaultRates(failed_engagement=0.2, slip=0.1)}),
], ids=["retried_screw", "retried_grip", "seeded_faults", "seeded_full"])
def test_runs_with_retries_pass_too(drive_pack: Pack, cell: Cell, name: str, settings: dict[str, Any]) -> None:
    scene = load_scene(SCENES / f"{name}.yaml", drive_pack)
    executor = KinematicExecutor(KinematicSettings(**settings))
    executor.setup(cell)
    run = Scheduler(drive_pack, cell, executor).run(scene)
    assert any(i.outcome != "success" for i in run.intervals)
    report = audit_run(drive_pack, scene, cell, run.intervals)
    assert report.passed, messages(report)


def test_a_run_with_parts_revealed_on_both_sides_passes(drive_pack: Pack, cell: Cell) -> None:
    lid = load_scene(SCENES / "l1_lid.yaml", drive_pack)
    internals = load_scene(SCENES / "l2_internals.yaml", drive_pack).instances
    underneath = PartInstance.make("hidden_screw", "case_bottom_screw", (0.0, 0.0, 0.028))
    executor = KinematicExecutor(KinematicSettings(reveals={"lid/drop_cover": internals,
                                                            "screw_1/drop_screw": [underneath]}))
    executor.setup(cell)
    run = Scheduler(drive_pack, cell, executor).run(lid)
    assert run.complete
    everything = Scene((*lid.instances, *internals, underneath), lid.side)
    report = audit_run(drive_pack, everything, cell, run.intervals)
    assert report.passed, messages(report)
    assert not audit_run(drive_pack, lid, cell, run.intervals).passed  # parts it was not told of are refused


def test_a_correct_hand_made_timeline_passes(drive_pack: Pack, cell: Cell) -> None:
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id in {"lid", "screw_1"}), "top")
    timeline = screw_chain("tooling", "screw_1", 0) + part_chain("manipulation", "lid", "lift_cover",
                                                                  "drop_cover", 7)
    assert audit(drive_pack, cell, timeline, scene).passed


# -- each check catches its own kind of bad timeline ----------------------------------------------
def test_a_lid_lifted_before_its_screw_is_out_breaks_the_screw_rule(drive_pack: Pack, cell: Cell) -> None:
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id in {"lid", "screw_1"}), "top")
    timeline = screw_chain("tooling", "screw_1", 0) + part_chain("manipulation", "lid", "lift_cover",
                                                                  "drop_cover", 3)
    found = messages(audit(drive_pack, cell, timeline, scene))
    assert [m for m in found if not m.startswith("workspace")] == [
        "precedence [lid_screws_hold_lid]: lid is worked on at 3.00 s while screw_1 is in place (removed at "
        "7.00 s); rule 'lid_screws_hold_lid' puts screw_1 first [manipulation lid/lift_cover 3.00-6.00 s; "
        "tooling screw_1/drop_screw 5.00-7.00 s]"]


def test_a_failed_try_counts_as_work_and_an_unfinished_chain_as_never_removed(drive_pack: Pack,
                                                                             cell: Cell) -> None:
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id in {"lid", "screw_1"}), "top")
    timeline = [iv("tooling", "screw_1/unscrew", 0, 5), iv("manipulation", "lid/lift_cover", 6, 7, "resistance_stop")]
    (violation,) = audit(drive_pack, cell, timeline, scene).violations
    assert violation.rule == "lid_screws_hold_lid" and violation.intervals == (timeline[1],)
    assert "while screw_1 is in place (never removed)" in violation.message


def test_every_relation_is_checked(drive_pack: Pack, cell: Cell) -> None:
    timeline = (part_chain("manipulation", "platter", "remove_component", "drop_component", 0)   # covers, all
                + part_chain("manipulation", "actuator", "remove_component", "drop_component", 5))  # nearest
    report = audit(drive_pack, cell, timeline)
    broken = {(v.rule, v.message.split(" while ")[1].split(" ")[0]) for v in report.violations}
    assert broken == {("lid_blocks_internals", "lid"), ("holder_clamps_platter", "platter_holder")} | {
        ("actuator_screws_hold_actuator", f"actuator_screw_{i}") for i in range(1, 7)}
    (blocked_by_lid,) = [v for v in report.violations if v.rule == "lid_blocks_internals" and "platter " in v.message]
    assert blocked_by_lid.intervals == (timeline[0],)


def test_nearest_links_each_screw_to_its_nearest_host_only(drive_pack: Pack, cell: Cell) -> None:
    far = PartInstance.make("actuator_2", "actuator", (-0.05, -0.03, 0.018), (0.02, 0.02))
    scene = Scene((*full_scene(drive_pack).instances, far), "top")
    report = audit(drive_pack, cell, part_chain("manipulation", "actuator_2", "remove_component",
                                              "drop_component", 0), scene)
    assert {v.rule for v in report.violations} == {"lid_blocks_internals"}  # no screw is nearer to it
    closest = PartInstance.make("actuator_2", "actuator", (0.0301, 0.0201, 0.020), (0.02, 0.02))
    scene = Scene((*full_scene(drive_pack).instances, closest), "top")
    report = audit(drive_pack, cell, part_chain("manipulation", "actuator_2", "remove_component",
                                              "drop_component", 0), scene)
    assert {v.rule for v in report.violations} == {"lid_blocks_internals", "actuator_screws_hold_actuator"}
    assert [v.message.split(" while ")[1].split(" ")[0] for v in report.violations
            if v.rule == "actuator_screws_hold_actuator"] == ["actuator_screw_1", "actuator_screw_5"]


def test_an_arm_doing_two_things_at_once_is_named(drive_pack: Pack, cell: Cell) -> None:
    first, second = iv("tooling", "screw_1/unscrew", 0, 5), iv("tooling", "screw_2/unscrew", 4, 9)
    assert messages(audit(drive_pack, cell, [first, second])) == [
        "one_action_per_arm [one action per arm]: arm 'tooling' starts screw_2/unscrew before screw_1/unscrew "
        "ends [tooling screw_1/unscrew 0.00-5.00 s; tooling screw_2/unscrew 4.00-9.00 s]"]


def test_a_held_operation_without_its_hold_is_named(drive_pack: Pack, cell: Cell) -> None:
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id == "actuator_screw_1"), "top")
    op = [iv("tooling", "actuator_screw_1/unscrew_held", 2, 8), iv("tooling", "actuator_screw_1/drop_screw", 8, 9)]
    hold = [iv("manipulation", "actuator_screw_1/unscrew_held/hold", 0, 2),
            iv("manipulation", "actuator_screw_1/unscrew_held/holding", 2, 9),
            iv("manipulation", "actuator_screw_1/unscrew_held/unhold", 9, 10)]
    assert audit(drive_pack, cell, op + hold, scene).passed
    short = [hold[0], replace(hold[1], end=7), hold[2]]
    for bad in ([], short):
        (violation,) = audit(drive_pack, cell, op + bad, scene).violations
        assert violation.check == "hold" and violation.rule == "unscrew_held"
        assert violation.message == ("actuator_screw_1/unscrew_held needs another arm holding with 'vacuum' "
                                     "from start to end, and none did")
        assert violation.intervals[0] == op[0]
    by_itself = audit(drive_pack, cell, [*op, replace(hold[1], arm="tooling")], scene)  # the operating arm
    assert {v.check for v in by_itself.violations} == {"hold", "capability", "one_action_per_arm"}


def test_a_let_go_beside_the_carry_of_the_held_screw_is_checked_like_any_two_tools(drive_pack: Pack,
                                                                                   cell: Cell) -> None:
    # the hold is 50 mm along +x of the screw: letting go while the screw is carried off sweeps past it
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id == "actuator_screw_1"), "top")
    op = [iv("tooling", "actuator_screw_1/unscrew_held", 2, 8), iv("tooling", "actuator_screw_1/drop_screw", 8, 9)]
    take, let_go = iv("manipulation", "actuator_screw_1/unscrew_held/hold", 0, 2), \
        iv("manipulation", "actuator_screw_1/unscrew_held/unhold", 8, 9)
    early = [take, iv("manipulation", "actuator_screw_1/unscrew_held/holding", 2, 8), let_go]
    (violation,) = audit(drive_pack, cell, op + early, scene).violations
    assert violation.check == "workspace" and set(violation.intervals) == {op[1], let_go}
    assert audit(drive_pack, cell, op[:1] + early, scene).passed  # with the unscrew alone it works together


def test_an_action_on_an_arm_without_the_templates_capability_is_named(drive_pack: Pack, cell: Cell) -> None:
    # the interval says 'screwdriver', the template says what the arm needs
    scene = Scene(tuple(p for p in full_scene(drive_pack).instances if p.id in {"screw_1", "actuator_screw_1"}), "top")
    liar = replace(iv("manipulation", "screw_1/unscrew", 0, 5), capability="vacuum")
    holder = iv("tooling", "actuator_screw_1/unscrew_held/hold", 10, 11)
    assert messages(audit(drive_pack, cell, [liar, holder], scene)) == [
        "capability [unscrew]: arm 'manipulation' [vacuum] has no 'screwdriver', which unscrew asks for "
        "[manipulation screw_1/unscrew 0.00-5.00 s]",
        "capability [unscrew_held.hold]: arm 'tooling' [camera, screwdriver] has no 'vacuum', which "
        "unscrew_held.hold asks for [tooling actuator_screw_1/unscrew_held/hold 10.00-11.00 s]"]


def test_a_bottom_part_before_the_flip_is_named(drive_pack: Pack, cell: Cell) -> None:
    early = screw_chain("tooling", "case_bottom_screw_1", 0)
    report = audit(drive_pack, cell, early)
    assert [v.format() for v in report.violations if v.check == "side"] == [
        "side [layer L3 is on side 'bottom']: case_bottom_screw_1 (side 'bottom') is worked on while side 'top' "
        f"is up [tooling case_bottom_screw_1/{step} {start:.2f}-{end:.2f} s]"
        for step, start, end in (("unscrew", 0, 5), ("drop_screw", 5, 7))]
    flip = iv("manipulation", "device:top->bottom/flip_over", 0, 4)
    assert not [v for v in audit(drive_pack, cell, [flip, *screw_chain("tooling", "case_bottom_screw_1", 4)]).violations
                if v.check == "side"]
    failed_flip = replace(flip, outcome="lost_suction")
    during = audit(drive_pack, cell, [failed_flip, *screw_chain("tooling", "case_bottom_screw_1", 3)])
    assert {v.message for v in during.violations if v.check == "side"} == {
        "case_bottom_screw_1 (side 'bottom') is worked on while side 'top' is up",
        "case_bottom_screw_1 is worked on while the device is being turned"}


def test_a_turn_the_pack_does_not_declare_or_from_the_wrong_side_is_named(drive_pack: Pack, cell: Cell) -> None:
    back = iv("manipulation", "device:bottom->top/flip_over", 0, 4)
    assert messages(audit(drive_pack, cell, [back])) == [
        "side [reorientations]: device:bottom->top/flip_over is not a reorientation pack 'test_drive' declares "
        "[manipulation device:bottom->top/flip_over 0.00-4.00 s]"]
    twice = [iv("manipulation", "device:top->bottom/flip_over", 0, 4),
             iv("manipulation", "device:top->bottom/flip_over#2", 5, 9)]
    assert [v.message for v in audit(drive_pack, cell, twice).violations] == [
        "device:top->bottom/flip_over#2 turns the device from 'top', but 'bottom' is up"]


def test_a_host_without_a_footprint_cannot_be_verified_and_says_so(drive_pack: Pack, cell: Cell) -> None:
    thin = [replace(p, footprint=PartInstance.make(p.id, p.label, p.position).footprint) if p.id == "lid" else p
            for p in full_scene(drive_pack).instances]
    lift = iv("manipulation", "lid/lift_cover", 0, 3)
    assert messages(audit(drive_pack, cell, [lift], Scene(tuple(thin), "top"))) == [
        "precedence [lid_screws_hold_lid]: rule 'lid_screws_hold_lid' needs the footprint of host lid, which "
        "has no area: which parts must go before it cannot be verified [manipulation lid/lift_cover 0.00-3.00 s]"]


def test_intervals_the_audit_cannot_place_are_violations(drive_pack: Pack, cell: Cell) -> None:
    report = audit(drive_pack, cell, [iv("tooling", "ghost/unscrew", 0, 1), iv("third_arm", "screw_1/unscrew", 0, 1),
                                    iv("tooling", "screw_1/polish", 2, 3)])
    assert [(v.check, v.rule, v.message) for v in report.violations] == [
        ("input", "cell", "arm 'third_arm' is not an arm of cell 'test_cell'"),
        ("input", "scene", "part 'ghost' is not a part of the scene"),
        ("input", "pack", "template 'polish' is not a template of pack 'test_drive'")]


def test_roles_are_read_off_the_typed_fields_never_the_ids() -> None:
    operation = replace(iv("tooling", "a_1/unscrew_held#2", 1, 2), action="work")
    holding = replace(iv("manipulation", "a_1/unscrew_held#2/holding", 1, 2), action="hold it")
    flip = replace(iv("manipulation", "device:top->bottom/flip_over#2", 3, 4), action="turn")
    assert read_roles([operation, holding, flip]) == [
        IntervalRole("operate"), IntervalRole("holding", "a_1/unscrew_held#2", "unscrew_held"),
        IntervalRole("reorient", turn=("top", "bottom"))]


def test_the_audit_shares_no_code_with_the_scheduler() -> None:
    tree = ast.parse((REPO / "engine" / "audit" / "checks.py").read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    engine = {m for m in imported if m and m.startswith("engine")}
    allowed = {"engine.cell.model", "engine.errors", "engine.pack.model", "engine.actions.roles", "engine.scene.model",
               "engine.records", "engine.geometry", "engine.scene.sides", "engine.audit.space",
               "engine.audit.hazards", "engine.audit.looks", "engine.audit.fallbacks"}
    assert engine <= allowed, engine
    for own in ("space", "hazards", "looks", "fallbacks"):  # its own checks: workspace, hazards, looks, fallbacks
        tree = ast.parse((REPO / "engine" / "audit" / f"{own}.py").read_text())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        assert {m for m in imported if m and m.startswith("engine")} <= allowed


# -- a real violation, from a scheduler that was told other rules --------------------------------
def wide_lid_scene(extent: tuple[float, float] | None) -> Scene:
    """A wide lid with a screw near each corner, far from the lid's centre (issue 12's example)."""
    corners = [(-0.18, -0.13), (0.18, -0.13), (0.18, 0.13), (-0.18, 0.13)]
    parts = [PartInstance.make("lid", "lid", (0.0, 0.0, 0.026), extent)]
    parts += [PartInstance.make(f"screw_{i}", "screw", (x, y, 0.027), (0.006, 0.006))
              for i, (x, y) in enumerate(corners, 1)]
    return Scene(tuple(parts), "top")


def test_a_scheduler_without_the_screw_rule_is_caught_by_the_audit_and_the_lid_resists(
        drive_pack: Pack, cell: Cell) -> None:
    loose = replace(drive_pack, rules=tuple(r for r in drive_pack.rules if r.name != "lid_screws_hold_lid"))
    scene = wide_lid_scene((0.4, 0.3))
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(loose, cell, executor).run(scene)
    (lift,) = [i for i in run.intervals if i.part == "lid"]
    assert lift.start == 0.0 and lift.outcome == FailureReason.RESISTANCE_STOP.value  # the real cell would stop
    report = audit_run(drive_pack, scene, cell, run.intervals)
    assert sorted(v.message.split(" while ")[1].split(" ")[0] for v in report.violations) == [
        "screw_1", "screw_2", "screw_3", "screw_4"]
    assert all(v.rule == "lid_screws_hold_lid" and v.intervals[0] == lift for v in report.violations)
    with pytest.raises(SafetyViolation, match=r"^the safety audit failed \(4 violations in \d+ checks\):\n  "
                                              r"precedence \[lid_screws_hold_lid\]: lid is worked on at 0.00 s"):
        report.raise_if_failed()


def test_a_host_without_a_shape_never_reaches_the_arms_and_a_shaped_one_passes_the_audit(
        drive_pack: Pack, cell: Cell) -> None:
    with pytest.raises(InvalidPartError, match=r"part 'lid' \(lid\) has no area: .*, but rule 'lid_screws_hold_lid'"):
        schedule_scene(drive_pack, cell, wide_lid_scene(None), load_registry(), "kinematic", {})
    safe = schedule_scene(drive_pack, cell, wide_lid_scene((0.4, 0.3)), load_registry(), "kinematic", {})
    assert safe.meta["audit"].startswith("passed, ")


def test_the_cli_refuses_the_issues_wide_lid_without_a_footprint(tmp_path: Path) -> None:
    scene = tmp_path / "wide_lid.yaml"
    lines = ["egrap_scene: 1", "side: top", "instances:", "  - {id: lid, label: lid, position: [0, 0, 0.026]}"]
    lines += [f"  - {{id: screw_{i}, label: screw, position: [{x}, {y}, 0.027], footprint: {{extent: [0.006, 0.006]}}}}"
              for i, (x, y) in enumerate([(-0.18, -0.13), (0.18, -0.13), (0.18, 0.13), (-0.18, 0.13)], 1)]
    scene.write_text("\n".join(lines) + "\n")
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", str(scene), "--schedule")
    assert result.returncode == 1
    assert f"{scene}:4:5: instances[0]: part 'lid' (lid) has no footprint" in result.stderr, result.stderr


def test_the_audit_result_is_in_the_run_meta(tmp_path: Path) -> None:
    import json

    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "l1_lid", "--schedule", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["schedule"]["audit"].startswith("passed, ")
