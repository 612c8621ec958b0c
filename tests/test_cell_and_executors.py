"""Cell files, the Executor protocol, the kinematic executor and the executor registry."""
from __future__ import annotations

import math
from importlib.metadata import EntryPoint
from pathlib import Path
from typing import Any

import pytest

from engine.actions.factory import Action, ActionFactory
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.errors import EgrapError, InvalidInputError
from engine.graph.part_graph import PartGraph
from engine.pack.model import Pack
from engine.protocols.executor import UnsupportedAction
from engine.records import FailureReason, Outcome
from engine.scene.model import PartInstance
from executors.kinematic import KinematicExecutor, KinematicSettings
from executors.kinematic.executor import move_time
from executors.registry import ENTRY_POINT_GROUP, load_registry
from tests.conftest import CELL, DRIVE, egrap, first_pose, next_outcome
from tests.plugin_samples import DryRunExecutor


def _location(text: str, after: str, value: str) -> str:
    """``line:col`` of the first ``value`` that follows ``after`` in ``text``, counted here."""
    at = text.index(value, text.index(after))
    return f"{text.count(chr(10), 0, at) + 1}:{at - text.rfind(chr(10), 0, at)}"


def test_default_cell_is_the_papers_testbed() -> None:
    cell = load_cell()
    assert cell.name == "paper_testbed"
    assert cell.arms["tooling"].model == "xArm5" and cell.arms["manipulation"].model == "UF850"
    assert cell.arms["tooling"].capabilities == {"screwdriver", "camera"}
    assert cell.arms["manipulation"].capabilities == {"vacuum"}
    assert "micro_camera" in cell.arms["tooling"].cameras


def test_cell_errors_are_located(tmp_path: Path) -> None:
    broken = tmp_path / "cell.yaml"
    text = CELL.read_text().replace("cameras: [rgbd_camera, micro_camera]", "cameras: [rgbd_camera, micro_camra]")
    broken.write_text(text)
    with pytest.raises(InvalidInputError) as excinfo:
        load_cell(broken, display_name="cell.yaml")
    assert [p.format() for p in excinfo.value.problems] == [
        f"cell.yaml:{_location(text, 'cameras: [', 'micro_camra')}: arms.tooling.cameras[1]: undeclared camera "
        "'micro_camra'; did you mean 'micro_camera'?"]


def test_a_cell_without_a_vacuum_arm_does_not_fit_the_pack(tmp_path: Path, drive_pack: Pack) -> None:
    no_vacuum = tmp_path / "cell.yaml"
    no_vacuum.write_text(CELL.read_text().replace("capabilities: [vacuum]", "capabilities: [gripper]"))
    problems = dict(check_pack_against_cell(drive_pack, load_cell(no_vacuum)))
    assert problems[("templates", "lift_cover", "capability")] == (
        "template 'lift_cover' needs capability 'vacuum', which no arm of cell 'test_cell' has "
        "(arms: tooling [camera, screwdriver], manipulation [gripper])")
    assert ("templates", "unscrew_held", "hold") in problems  # the drive's held unscrew grips by vacuum
    assert ("templates", "unscrew", "capability") not in problems


def test_validate_with_a_cell_names_the_template_and_the_cell(tmp_path: Path) -> None:
    no_vacuum = tmp_path / "cell.yaml"
    no_vacuum.write_text(CELL.read_text().replace("capabilities: [vacuum]", "capabilities: [gripper]"))
    result = egrap("validate", str(DRIVE), "--cell", str(no_vacuum))
    assert result.returncode == 1
    where = _location((DRIVE / "pack.yaml").read_text(), "  lift_cover:\n", "vacuum")
    assert (f"tests/data/drive/pack.yaml:{where}: templates.lift_cover.capability: template "
            "'lift_cover' needs capability 'vacuum', which no arm of cell 'test_cell' has") in result.stdout
    assert egrap("validate", str(DRIVE), "--cell", str(CELL)).returncode == 0


def test_move_time_follows_a_trapezoid_then_a_triangle() -> None:
    assert move_time(0.0, 0.2, 1.0) == 0.0
    assert move_time(0.2, 0.2, 1.0) == pytest.approx(0.2 / 0.2 + 0.2 / 1.0)  # cruise reached
    assert move_time(0.01, 0.2, 1.0) == pytest.approx(2 * math.sqrt(0.01))     # never reaches 0.2 m/s


SCREW = PartInstance.make("s1", "screw", (0.0, 0.0, 0.027))


def _screw_action(pack: Pack) -> Action:
    graph = PartGraph(pack)
    graph.add([SCREW])
    return ActionFactory(pack, load_cell(CELL).bins).for_part(graph, "s1")[0]


def test_kinematic_durations_add_travel_dwell_and_rotation(drive_pack: Pack) -> None:
    cell = load_cell(CELL)
    arm = cell.arms["tooling"]
    assert (arm.speed, arm.acceleration) == (0.25, 1.0)
    # the drive's unscrew: approach +25 mm; align with 0.2 s dwell and at most 4 iterations; seat 2 mm at
    # 5 mm/s; rotate 5 s; retract +30 mm at 50 mm/s
    assert [(s.primitive, s.params) for s in drive_pack.templates["unscrew"].steps][1:4] == [
        ("align", {"camera": "micro_camera", "tolerance": 0.0003, "max_iterations": 4, "dwell": 0.2}),
        ("seat", {"depth": 0.002, "force": 6.0, "speed": 0.005}),
        ("rotate", {"direction": "loosen", "duration": 5.0, "torque": 0.35})]
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(drive_pack, [SCREW])
    action = _screw_action(drive_pack)
    outcome = executor.execute(arm, action, first_pose(action))  # start at the approach pose
    expected = (0.2 + 2 * 0.25 + move_time(0.025, 0.25, 1.0)    # align: dwell, 2 of 4 iterations, descend
                + move_time(0.002, 0.005, 1.0) + 5.0              # seat, rotate 5 s
                + move_time(0.002, 0.25, 1.0) + move_time(0.03, 0.05, 1.0))  # rotate pose, retract
    assert outcome.success and outcome.duration == pytest.approx(expected)
    assert outcome.end_pose == action.steps[-1].pose


def test_executor_checks_setup_device_and_primitives(drive_pack: Pack) -> None:
    action = _screw_action(drive_pack)
    cell = load_cell(CELL)
    executor = KinematicExecutor()
    with pytest.raises(EgrapError, match="was not set up"):
        executor.execute(cell.arms["tooling"], action, (0, 0, 0))
    executor.setup(cell)
    with pytest.raises(EgrapError, match=r"executor 'kinematic' has no device; call load_device\(pack, parts\) "
                                         r"before running s1/unscrew"):
        executor.execute(cell.arms["tooling"], action, (0, 0, 0))
    dry = DryRunExecutor()
    dry.setup(cell)
    dry.load_device(drive_pack, [SCREW])
    with pytest.raises(UnsupportedAction, match=r"executor 'dry_run' cannot run align, retract, rotate, seat"):
        dry.execute(cell.arms["tooling"], action, (0, 0, 0))


# -- the kinematic executor's resistance model ----------------------------------------------------
LID = PartInstance.make("lid", "lid", (0.0, 0.0, 0.026), (0.147, 0.1016))
CORNER_SCREW = PartInstance.make("screw_1", "screw", (-0.068, -0.046, 0.027), (0.006, 0.006))


def _loaded(pack: Pack, parts: list[PartInstance], **settings: Any) -> KinematicExecutor:
    executor = KinematicExecutor(KinematicSettings(**settings))
    executor.setup(load_cell(CELL))
    executor.load_device(pack, parts)
    return executor


def _chain(pack: Pack, part: PartInstance) -> tuple[Action, ...]:
    """The part's actions, resolved on a graph that holds the part alone (no rule in the way)."""
    graph = PartGraph(pack)
    graph.add([part])
    return ActionFactory(pack, load_cell(CELL).bins).for_part(graph, part.id)


def _lift(executor: KinematicExecutor, pack: Pack, part: PartInstance) -> Outcome:
    """The part's first action (lift_cover) on the manipulation arm, alone, at the executor's clock."""
    action = _chain(pack, part)[0]
    return executor.execute(load_cell(CELL).arms["manipulation"], action, first_pose(action))


def test_a_lift_while_a_fastener_still_overlaps_ends_in_a_resistance_stop(drive_pack: Pack) -> None:
    executor = _loaded(drive_pack, [LID, CORNER_SCREW])
    outcome = _lift(executor, drive_pack, LID)
    assert not outcome.success and outcome.reason is FailureReason.RESISTANCE_STOP
    assert outcome.detail == "simulated resistance_stop at lift: screw_1 still holds lid"
    assert outcome.end_pose == _chain(drive_pack, LID)[0].steps[2].pose  # it stopped at the lift


def test_the_screw_holds_until_its_drop_ends_then_the_lid_comes_free(drive_pack: Pack) -> None:
    cell = load_cell(CELL)
    tooling, manipulation = cell.arms["tooling"], cell.arms["manipulation"]
    unscrew, drop = _chain(drive_pack, CORNER_SCREW)
    lift = _chain(drive_pack, LID)[0]
    probe = _loaded(drive_pack, [LID, CORNER_SCREW])
    screw_gone = sum(probe.execute(tooling, a, first_pose(a)).duration for a in (unscrew, drop))
    # the lift step starts about 0.9 s into lift_cover: what counts is whether the screw is gone by then
    for lift_starts, expected in ((screw_gone - 1.5, FailureReason.RESISTANCE_STOP), (screw_gone - 0.5, None)):
        executor = _loaded(drive_pack, [LID, CORNER_SCREW])
        assert executor.execute(tooling, unscrew, first_pose(unscrew)).success
        executor.start(tooling, drop, first_pose(drop))  # both arms at once from here on
        assert executor.wait_next(timeout=lift_starts - executor.clock()) is None  # the drop still runs
        executor.start(manipulation, lift, first_pose(lift))
        outcomes = {o.arm: o for o in (next_outcome(executor), next_outcome(executor))}
        assert outcomes["tooling"].success and outcomes["tooling"].finished_at == pytest.approx(screw_gone)
        assert outcomes["manipulation"].started_at == pytest.approx(lift_starts)
        assert outcomes["manipulation"].reason is expected


@pytest.mark.parametrize("screw", [
    PartInstance.make("screw_1", "screw", (0.1, 0.0, 0.027)),             # outside the lid's footprint
    PartInstance.make("screw_1", "screw", (0.0, 0.0, 0.020)),             # below the lid
    PartInstance.make("screw_1", "case_bottom_screw", (0.0, 0.0, 0.028)),  # on the other side
], ids=["outside", "below", "other_side"])
def test_a_fastener_that_does_not_hold_the_part_does_not_resist(drive_pack: Pack, screw: PartInstance) -> None:
    assert _lift(_loaded(drive_pack, [LID, screw]), drive_pack, LID).success


def test_fasteners_are_the_parts_of_the_configured_categories(drive_pack: Pack) -> None:
    assert _lift(_loaded(drive_pack, [LID, CORNER_SCREW], fastener_categories=frozenset({"board"})),
                 drive_pack, LID).success
    with pytest.raises(EgrapError, match=r"executor 'kinematic' takes parts of category fasteners as fasteners, "
                                         r"but pack 'test_drive' declares no such category \(categories: fastener, "):
        _loaded(drive_pack, [LID], fastener_categories=frozenset({"fasteners"}))


def test_a_fastener_revealed_later_is_there_from_the_start(drive_pack: Pack) -> None:
    executor = _loaded(drive_pack, [LID], reveals={"other/drop_cover": [CORNER_SCREW]})
    assert _lift(executor, drive_pack, LID).reason is FailureReason.RESISTANCE_STOP


def test_an_action_on_a_part_not_in_the_device_or_gone_is_refused(drive_pack: Pack) -> None:
    with pytest.raises(EgrapError, match=r"s1/unscrew works on 's1', which is not in the device it was given"):
        _lift(_loaded(drive_pack, [LID]), drive_pack, SCREW)
    executor = _loaded(drive_pack, [LID, SCREW])
    manipulation = load_cell(CELL).arms["manipulation"]
    for action in _chain(drive_pack, LID):
        executor.execute(manipulation, action, first_pose(action))
    unscrew = _chain(drive_pack, SCREW)[0]
    executor.execute(load_cell(CELL).arms["tooling"], unscrew, first_pose(unscrew))  # time goes by
    with pytest.raises(EgrapError, match=r"lid/lift_cover at .* works on 'lid', which left the device at "):
        _lift(executor, drive_pack, LID)


def test_an_outcome_has_a_reason_exactly_when_it_failed() -> None:
    with pytest.raises(ValueError):
        Outcome("a", "arm", False, 1.0, None)
    with pytest.raises(ValueError):
        Outcome("a", "arm", True, 1.0, None, FailureReason.SLIP)


def test_registry_reports_broken_and_duplicate_plugins() -> None:
    plugins = [
        EntryPoint("dry_run", "tests.plugin_samples:DryRunExecutor", ENTRY_POINT_GROUP),
        EntryPoint("kinematic", "tests.plugin_samples:DryRunExecutor", ENTRY_POINT_GROUP),
        EntryPoint("ghost", "tests.no_such_module:Executor", ENTRY_POINT_GROUP),
        EntryPoint("odd", "tests.plugin_samples:NOT_AN_EXECUTOR", ENTRY_POINT_GROUP),
    ]
    registry = load_registry(plugins)
    assert sorted(registry.executors) == ["dry_run", "kinematic", "sim", "xarm"]
    assert registry.get("kinematic") is KinematicExecutor
    assert registry.problems[0] == ("executor 'kinematic' from plugin tests.plugin_samples:DryRunExecutor is "
                                    "ignored: the name is already taken by built-in")
    assert registry.problems[1].startswith("executor 'ghost' from plugin tests.no_such_module:Executor failed "
                                           "to load: ModuleNotFoundError")
    assert registry.problems[2].startswith("executor 'odd' from plugin tests.plugin_samples:NOT_AN_EXECUTOR is "
                                           "not an Executor subclass")
    assert len(registry.problems) == 3


def test_the_pack_schema_and_the_executor_agree_on_failure_reasons() -> None:
    from engine.pack.schema_check import load_schema

    schema_reasons = load_schema("pack.schema.json")["$defs"]["failure_reason"]["enum"]
    # a stopped cell runs nothing more, so no pack can retry on "stopped"
    retriable = [reason.value for reason in FailureReason if reason is not FailureReason.STOPPED]
    assert sorted(schema_reasons) == sorted(retriable)
