"""A first run on a real cell, through the unmodified SDK against emulated controllers: the speed
scale (every motion's speed and acceleration scaled, never above the cell's limits), the step
mode (the operator asked on the terminal before each motion, answered by a scripted stdin) and the
rehearsal (every motion at the cell's rehearsal height, no contact, no vacuum); and ``egrap
teardown --executor xarm --step`` stopped by ``q``, its journal ending ``interrupted``."""
from __future__ import annotations

import io
import json
import signal
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from egrap.xarm_emulated import ServedControllers
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import EgrapError, UsageError
from engine.loop.journal import JOURNAL_NAME
from engine.pack.model import Pack
from engine.records import FailureReason
from executors.xarm.emulator import ControllerEmulator, EmulatedCell, Received
from executors.xarm.executor import XArmExecutor
from executors.xarm.frames import MM, to_world
from executors.xarm.step_prompt import TerminalStepper
from tests.conftest import egrap
from tests.test_xarm_stops import action

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)


def tool_point(move: tuple[float, ...]) -> tuple[float, float, float]:
    """A move's tool point (mm, the arm's frame)."""
    return move[0], move[1], move[2]


def moves(emulator: ControllerEmulator | Received) -> list[tuple[float, ...]]:
    """Each set_position the controller received: x y z (mm) roll pitch yaw (deg), speed, acceleration."""
    return [tuple(struct.unpack_from("<9f", entry.params))[:8] for entry in emulator.sent("set_position")]


@pytest.fixture
def executor_on(emulated_cell: tuple[Cell, EmulatedCell],
                minimal_pack: Pack) -> Iterator[Callable[..., XArmExecutor]]:
    """Set up an executor (made with the given keywords) on the emulated example cell."""
    cell, _ = emulated_cell
    made: list[XArmExecutor] = []

    def make(the_cell: Cell = cell, **options: object) -> XArmExecutor:
        executor = XArmExecutor(**options)  # type: ignore[arg-type]
        made.append(executor)
        executor.setup(the_cell)
        executor.load_device(minimal_pack, ())
        return executor

    yield make
    for executor in made:
        executor.shutdown()


def test_the_speed_scale_scales_every_motions_speed_and_acceleration(
        emulated_cell: tuple[Cell, EmulatedCell], executor_on: Callable[..., XArmExecutor]) -> None:
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    executor = executor_on(speed_scale=0.25)
    target = (arm.home[0] + 0.05, *arm.home[1:])
    outcome = executor.execute(arm, action("approach", "vacuum", {}, target), arm.home)
    assert outcome.success, outcome.detail
    ((*_, speed, acceleration),) = moves(emulated.arms["manipulation"])
    travel = min(arm.speed, cell.max_speed or arm.speed)  # the cell's cap on the arm's travel speed
    assert speed == pytest.approx(0.25 * travel * MM) and acceleration == pytest.approx(0.25 * arm.acceleration * MM)


@pytest.mark.parametrize("scale", [0.0, 1.5])
def test_a_speed_scale_that_would_exceed_the_cells_limits_is_refused(scale: float) -> None:
    with pytest.raises(UsageError, match=rf"--speed-scale {scale:g}: must be above 0 and at most 1"):
        XArmExecutor(speed_scale=scale)


def test_a_rehearsal_moves_at_the_safe_height_with_no_contact_and_no_vacuum(
        emulated_cell: tuple[Cell, EmulatedCell], executor_on: Callable[..., XArmExecutor]) -> None:
    cell, emulated = emulated_cell
    assert cell.rehearsal_height is not None
    arm = cell.arms["manipulation"]
    executor = executor_on(rehearse=True)
    low = (arm.home[0], arm.home[1], cell.holder[2] + 0.01)  # 1 cm above the holder: a part's surface
    for primitive in ("approach", "pick", "lift", "place", "release"):
        step = action(primitive, "vacuum", {"height": 0.02} if primitive == "lift" else {}, low)
        outcome = executor.execute(arm, step, arm.home)
        assert outcome.success, (primitive, outcome.detail)
    assert "rehearsed" in outcome.detail
    emulator = emulated.arms["manipulation"]
    heights = [to_world(arm, tool_point(move))[2] for move in moves(emulator)]
    assert len(heights) == 4 and min(heights) == pytest.approx(cell.holder[2] + cell.rehearsal_height, abs=1e-4)
    assert not emulator.sent("set_tgpio_digital")  # the vacuum pump never switched
    assert not emulator.controller.tooling.pump_since and not executor.stopped


def test_a_rehearsal_needs_the_cells_rehearsal_height(emulated_cell: tuple[Cell, EmulatedCell],
                                                       executor_on: Callable[..., XArmExecutor]) -> None:
    import dataclasses

    cell, emulated = emulated_cell
    with pytest.raises(EgrapError, match=r"has no safety.rehearsal_height; a rehearsal keeps every motion"):
        executor_on(dataclasses.replace(cell, rehearsal_height=None), rehearse=True)
    assert all(not emu.journal for emu in emulated.arms.values())  # refused before connecting


def test_the_step_mode_asks_before_each_motion_and_q_stops_every_arm(
        emulated_cell: tuple[Cell, EmulatedCell], executor_on: Callable[..., XArmExecutor],
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    stops: list[str] = []

    class Recorded(TerminalStepper):
        def stopped(self) -> None:  # the terminal's stepper sends SIGINT to this process: here, noted
            stops.append("stopped")

    monkeypatch.setattr("sys.stdin", io.StringIO("\nwhat\n\nq\n"))
    executor = executor_on(stepper=Recorded())
    first, second, third = ((arm.home[0] + dx, *arm.home[1:]) for dx in (0.02, 0.04, 0.06))
    assert executor.execute(arm, action("approach", "vacuum", {}, first), arm.home).success
    second_outcome = executor.execute(arm, action("approach", "vacuum", {}, second), arm.home)
    assert second_outcome.success  # asked again after "what"
    outcome = executor.execute(arm, action("approach", "vacuum", {}, third), arm.home)
    assert outcome.reason is FailureReason.STOPPED and "stopped by the operator at the step prompt" in outcome.detail
    assert len(moves(emulated.arms["manipulation"])) == 2  # the third motion was never sent
    assert executor.stopped and set(executor.stops) == {"tooling", "manipulation"} and stops == ["stopped"]
    assert all(emu.controller.state == 4 for emu in emulated.arms.values())
    asked = capsys.readouterr().err
    assert asked.count("step: manipulation: approach to (") == 4 and "'what' is not an answer" in asked


def test_s_skips_the_rest_of_the_questions(emulated_cell: tuple[Cell, EmulatedCell],
                                          executor_on: Callable[..., XArmExecutor],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    cell, emulated = emulated_cell
    arm = cell.arms["manipulation"]
    monkeypatch.setattr("sys.stdin", io.StringIO("s\n"))  # nothing more to read: a second question would stop
    executor = executor_on(stepper=TerminalStepper())
    for dx in (0.02, 0.04):
        assert executor.execute(arm, action("approach", "vacuum", {}, (arm.home[0] + dx, *arm.home[1:])),
                                arm.home).success
    assert len(moves(emulated.arms["manipulation"])) == 2 and not executor.stopped


@pytest.mark.parametrize("sigint", ["python's handler", "ignored", "its default action"])
def test_teardown_in_step_mode_stopped_by_q_ends_its_journal_interrupted(
        tmp_path: Path, served_cell: tuple[Path, list[ServedControllers]], monkeypatch: pytest.MonkeyPatch,
        sigint: str) -> None:
    """Whatever the process does with SIGINT (a terminal's run: Python's handler; one started in the
    background: ignored; under some harnesses: the default action, which kills), q ends the run as
    Ctrl-C does, recorded."""
    cell, served = served_cell
    monkeypatch.setattr("sys.stdin", io.StringIO("\n\nq\n"))
    handler = signal.default_int_handler if sigint == "python's handler" else \
        signal.SIG_IGN if sigint == "ignored" else signal.SIG_DFL
    run = tmp_path / "run"
    earlier = signal.signal(signal.SIGINT, handler)
    try:
        result = egrap("teardown", "--executor", "xarm", "--cell", str(cell), "--device", "samsung", "--seed", "1",
                       "--run-dir", str(run), "--step", "--speed-scale", "0.5")
    finally:
        signal.signal(signal.SIGINT, earlier)
    assert result.returncode == 130, result.stderr[-3000:]
    assert result.stderr.count("step: ") >= 3 and "interrupted" in result.stderr
    records = [json.loads(line) for line in (run / JOURNAL_NAME).read_text(encoding="utf-8").splitlines()]
    assert records[0]["config"]["step"] is True and records[0]["config"]["speed_scale"] == 0.5
    end = records[-1]
    assert end["kind"] == "end" and end["result"]["result"] == "interrupted", end
    assert "stopped by the operator at the step prompt" in end["result"]["arms_stopped"]
    (controllers,) = served
    assert all(received.state == 4 for received in controllers.received.values())
    assert sum(len(received.sent("set_position")) for received in controllers.received.values()) == 2


def test_a_rehearsed_teardown_touches_nothing_and_stays_at_the_safe_height(
        tmp_path: Path, served_cell: tuple[Path, list[ServedControllers]]) -> None:
    cell, served = served_cell
    run = tmp_path / "run"
    result = egrap("teardown", "--executor", "xarm", "--cell", str(cell), "--device", "samsung", "--seed", "1",
                   "--run-dir", str(run), "--no-live", "--rehearse")
    assert result.returncode == 0, result.stderr[-3000:]
    the_cell = load_cell(cell)
    floor = the_cell.holder[2] + (the_cell.rehearsal_height or 0.0)
    (controllers,) = served
    for name, received in controllers.received.items():
        heights = [to_world(the_cell.arms[name], tool_point(move))[2] for move in moves(received)]
        assert heights and min(heights) >= floor - 1e-4, name
        assert not received.sent("get_ft_sensor_data") and not received.sent("set_cgpio_digital"), name
        written = [int(struct.unpack_from("<f", entry.params, 3)[0]) for entry in received.sent("set_tgpio_digital")]
        assert all(word & 0xFF == 0 for word in written), name  # no tool output switched on (the stop's "off" only)
    assert "rehearsed" in (run / JOURNAL_NAME).read_text(encoding="utf-8")


def test_step_mode_refuses_the_live_display() -> None:
    result = egrap("teardown", "--executor", "xarm", "--cell", "xarm_emulated", "--step", "--live",
                   "--device", "samsung", "--seed", "1", "--run-dir", "/nonexistent/never")
    assert result.returncode != 0 and "--live with --step" in result.stderr


def test_the_first_run_options_are_refused_off_the_xarm_executor(tmp_path: Path) -> None:
    result = egrap("teardown", "--executor", "kinematic", "--rehearse", "--run-dir", str(tmp_path / "run"))
    assert result.returncode != 0 and "executor 'kinematic' has no option rehearse" in result.stderr
