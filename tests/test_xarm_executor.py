"""The xarm executor through the unmodified SDK against emulated controllers (what the fake
controllers checked before them): construction connects to nothing, a cell without controllers or
with an error that stays is refused before any motion, a target outside the safety box sends
nothing, both arms run at once with outcomes in completion order, ``egrap xarm check`` reads and
moves nothing; and ``egrap xarm dry-run``, every command of a whole HDD teardown received by
emulated controllers on loopback, with rehearsed faults stopping both arms. The stop paths and the
faults met while running are in tests/test_xarm_stops.py."""
from __future__ import annotations

import itertools
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from engine.actions.factory import Action, ResolvedStep
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import EgrapError
from engine.pack.loader import load_pack
from engine.pack.model import Pack, RetryPolicy
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.registry import load_registry
from executors.xarm.emulator import EmulatedCell
from executors.xarm.executor import XArmExecutor
from executors.xarm.frames import TargetRefused
from tests.conftest import next_outcome
from tests.test_xarm_stops import emulated_cell_file, rotation

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "device_packs" / "hdd_3_5" / "scenes" / "full_teardown.yaml"
STOP_CALLS = {"get_state", "get_err_warn_code", "set_state", "set_tgpio_digital", "set_cgpio_digital"}


@pytest.fixture(scope="module")
def pack() -> Pack:
    return load_pack("hdd_3_5", load_registry().primitives())


@pytest.fixture(scope="module")
def scene(pack: Pack) -> Scene:
    return load_scene(SCENE, pack)


def test_construction_connects_to_nothing() -> None:
    assert XArmExecutor().links == {}  # the SDK's controllers are made at setup, not before


def test_a_cell_without_controllers_is_refused_before_connecting() -> None:
    with pytest.raises(EgrapError, match="arm 'tooling' has no controller"):
        XArmExecutor().setup(load_cell("paper_testbed"))


def test_an_error_that_stays_after_clean_error_refuses_setup(emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    cell, emulated = emulated_cell
    emulated.arms["manipulation"].press_emergency_stop()  # the box's button held in: C1 stays
    with pytest.raises(EgrapError, match="controller error C1 The Emergency Stop Button on the xArm Controller"):
        XArmExecutor().setup(cell)
    assert not any(emu.sent("set_position") for emu in emulated.arms.values())
    assert emulated.arms["tooling"].controller.state == 4  # the arm already set up was stopped


def test_a_target_outside_the_safety_box_is_refused_and_nothing_is_sent(
        pack: Pack, scene: Scene, emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    cell, emulated = emulated_cell
    executor = XArmExecutor()
    part = next(p for p in scene.instances if p.id == "lid")
    moved = type(part)(part.id, part.label, (0.6, 0.0, 0.026), part.footprint)
    action = Scheduler(pack, cell, executor).factory.resolve(pack.templates["lift_cover"], moved)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        before = len(emulated.arms["manipulation"].journal)
        with pytest.raises(TargetRefused, match="outside the safety box"):
            executor.execute(cell.arms["manipulation"], action, cell.arms["manipulation"].home)
        sent = {entry.what for entry in emulated.arms["manipulation"].journal[before:]}
    assert "set_position" not in sent and sent <= STOP_CALLS
    assert executor.stopped


def test_both_arms_run_at_once_and_outcomes_come_in_completion_order(
        minimal_pack: Pack, emulated_cell: tuple[Cell, EmulatedCell]) -> None:
    cell, emulated = emulated_cell
    tooling, manipulation = cell.arms["tooling"], cell.arms["manipulation"]
    there = (manipulation.home[0] + 0.02, *manipulation.home[1:])  # 0.4 s at the reduced speed
    moves = Action("test/moves", "test", "vacuum", tuple(ResolvedStep("approach", pose, {})
                                                        for pose in (there, manipulation.home, there)),
                   RetryPolicy(), None, None, None, there)
    with XArmExecutor() as executor:
        executor.setup(cell)
        executor.load_device(minimal_pack, ())
        started = time.monotonic()
        executor.start(tooling, rotation(4.0), tooling.home)  # slower than the three moves
        executor.start(manipulation, moves, manipulation.home)
        with pytest.raises(EgrapError, match="busy"):
            executor.start(tooling, rotation(1.5), tooling.home)
        first, second = next_outcome(executor, 10), next_outcome(executor, 10)
        elapsed = time.monotonic() - started
        assert executor.wait_next(timeout=0.1) is None  # nothing left running
    assert (first.arm, second.arm) == ("manipulation", "tooling")
    assert first.success and second.success, (first.detail, second.detail)
    assert first.started_at + first.duration <= second.started_at + second.duration
    assert elapsed < first.duration + second.duration  # they overlapped
    since = min(e.time for e in emulated.arms["tooling"].sent("set_tgpio_digital"))
    received = sorted((e.time, name) for name, emu in emulated.arms.items() for e in emu.journal if e.time >= since)
    switches = sum(1 for a, b in itertools.pairwise(name for _, name in received) if a != b)
    assert switches >= 2  # the manipulation arm's moves went out while the driver ran


# -- the CLI -------------------------------------------------------------------------------------
def run_cli(*args: str) -> Result:
    from egrap.cli import app

    return CliRunner().invoke(app, list(args))


def test_xarm_check_reports_each_arm_and_moves_nothing(tmp_path: Path, sdk_ports: object) -> None:
    path, addresses = emulated_cell_file(tmp_path)
    emulated = EmulatedCell(load_cell(path))
    for emu in emulated.arms.values():
        sdk_ports(emu)  # type: ignore[operator]
    try:
        emulated.arms["manipulation"].inject_warning(14)
        result = run_cli("xarm", "check", "--cell", str(path))
    finally:
        emulated.stop()
    assert result.exit_code == 0, result.output
    tooling = next(line for line in result.output.splitlines() if line.startswith("tooling (xArm5, "))
    assert tooling.startswith(f"tooling (xArm5, {addresses['tooling']}): connected, firmware ")
    assert "v2.5.0, state 4 (stopped), position [" in tooling
    assert "warning: controller warning W14 User instructions and parameters have no solution" in result.output
    sent = {entry.what for emu in emulated.arms.values() for entry in emu.journal if not entry.what.startswith("fault")}
    assert sent == {"get_version", "get_state", "get_err_warn_code", "get_position"}


def dry_run(*options: str) -> Result:
    return run_cli("xarm", "dry-run", "--pack", "hdd_3_5", "--scene", str(SCENE), "--cell", "xarm_example", *options)


def test_dry_run_prints_every_command_and_completes() -> None:
    result = dry_run()
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "tooling: get_version()"  # the SDK's banner is kept out of the output
    assert "tooling: set_tcp_offset(0, 0, 140, 0, 0, 0)" in lines
    assert "manipulation: set_reduced_max_tcp_speed(50)" in lines
    seats = [line for line in lines if line.startswith("tooling: get_ft_sensor_data(")]
    assert len(seats) >= 2 * 24  # 24 screws, at least a contact and a preload reading each
    assert any(line.startswith("dry run (simulated: emulated controllers on loopback") for line in lines)
    assert "  tooling stopped by set_state(4)" in lines and "  manipulation stopped by set_state(4)" in lines
    assert lines[-1] == "all 30 parts removed"


@pytest.mark.parametrize(("inject", "reason"), [
    (["manipulation:collision@20"], "C31 Collision Caused Abnormal Current"),
    (["tooling:lost_connection@20"], "connection"),
    (["tooling:joint_limit@20"], "C23 Joints Angle Exceed Limit"),
    (["manipulation:no_vacuum"], "lift_cover failed: lost_suction on try 3 of 3")])
def test_dry_run_with_a_fault_exits_1_with_the_reason(inject: list[str], reason: str) -> None:
    result = dry_run(*(arg for item in inject for arg in ("--inject", item)))
    assert result.exit_code == 1, result.output
    assert reason in result.output
    stopped = 0
    for arm in ("tooling", "manipulation"):  # each arm: nothing but its stop's own calls after its stop
        calls = [line for line in result.output.splitlines() if line.startswith(f"{arm}: ")]
        stops = [i for i, line in enumerate(calls) if "set_state(4)" in line]
        stopped += bool(stops)
        after = calls[stops[0]:] if stops else []
        assert all(line.split(": ", 1)[1].split("(")[0] in STOP_CALLS for line in after), (arm, after)
    assert stopped >= 1  # a dropped link's arm gets none


def test_dry_run_rejects_an_unknown_fault() -> None:
    result = dry_run("--inject", "tooling:gremlins")
    assert result.exit_code != 0 and "FAULT one of collision" in str(result.output + str(result.exception))
