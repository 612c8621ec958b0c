"""The xarm executor against fake controllers (the true boundary): safety order, a full teardown,
both arms at once, every injected fault stopping both arms, the CLI check and dry run."""
from __future__ import annotations

import itertools
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.cell.loader import load_cell
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.executor import ExecutorStopped
from engine.records import FailureReason
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from executors.registry import load_registry
from executors.xarm.dry_run import dry_run_executor
from executors.xarm.executor import XArmExecutor
from executors.xarm.fake import FakeWorld, FakeXArm
from executors.xarm.frames import TargetRefused
from tests.conftest import next_outcome

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "device_packs" / "hdd_3_5" / "scenes" / "full_teardown.yaml"
STOP_CALLS = {"get_state", "get_err_warn_code", "set_state", "emergency_stop", "set_tgpio_digital",
              "set_cgpio_digital", "disconnect"}
SAFETY_ORDER = ["connect", "get_version", "clean_error", "clean_warn", "get_err_warn_code", "motion_enable",
                "set_mode", "set_state", "set_tcp_offset", "set_tcp_load", "set_collision_sensitivity",
                "set_reduced_max_tcp_speed", "set_reduced_mode"]


@pytest.fixture(scope="module")
def pack() -> Pack:
    return load_pack("hdd_3_5", load_registry().primitives())


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell("xarm_example")


@pytest.fixture(scope="module")
def scene(pack: Pack) -> Scene:
    return load_scene(SCENE, pack)


def calls_of(world: FakeWorld, arm: str) -> list[str]:
    return [c.name for c in world.calls if c.arm == arm]


def first_motion(world: FakeWorld) -> int:
    return next(i for i, c in enumerate(world.calls) if c.name == "set_position")


def test_construction_connects_to_nothing(pack: Pack, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    assert world.calls == [] and executor.links == {}
    assert XArmExecutor().links == {}  # the real SDK factory is not even called


def test_safety_steps_run_in_order_before_any_motion(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        assert [c.name for c in world.calls if c.name == "set_position"] == []
        tooling = calls_of(world, "tooling")
        assert tooling[:len(SAFETY_ORDER)] == SAFETY_ORDER
        assert tooling[len(SAFETY_ORDER):] == ["set_ft_sensor_enable", "get_state", "get_position"]
        manipulation = calls_of(world, "manipulation")  # joint-current force sensing: no F/T sensor
        assert manipulation == [*SAFETY_ORDER, "get_state", "get_position"]
    offsets = [c for c in world.calls if c.name == "set_tcp_offset"]
    assert offsets[0].args == ([0, 0, 140, 0, 0, 0],) and offsets[0].kwargs["is_radian"] is False
    loads = [c for c in world.calls if c.name == "set_tcp_load"]
    assert loads[0].args == (0.9, [0, 0, 60])  # kg, mm
    assert [c.args for c in world.calls if c.name == "set_reduced_max_tcp_speed"] == [(50.0,), (50.0,)]  # mm/s


def test_an_uncleared_controller_error_refuses_setup(pack: Pack, cell: Cell, scene: Scene) -> None:
    world = FakeWorld.from_scene(scene, pack)

    class Jammed(FakeXArm):
        def clean_error(self) -> int:  # the controller keeps its error (e.g. the e-stop button is in)
            self._log("clean_error")
            return 0

    def factory(arm: Arm) -> FakeXArm:
        fake = Jammed(do_not_open=True, world=world, arm=arm)
        fake.error_code = 1 if arm.name == "manipulation" else 0
        return fake

    with pytest.raises(EgrapError, match="controller error C1 The Emergency Stop Button on the xArm Controller"):
        XArmExecutor(factory).setup(cell)
    assert not any(c.name == "set_position" for c in world.calls)
    assert [c.name for c in world.calls if c.arm == "tooling"][-2:] == ["set_state", "disconnect"]


def test_a_cell_without_controllers_is_refused_before_connecting(pack: Pack, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    with pytest.raises(EgrapError, match="arm 'tooling' has no controller"):
        executor.setup(load_cell("paper_testbed"))
    assert world.calls == []


def test_full_hdd_teardown_against_two_fake_controllers(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        run = Scheduler(pack, cell, executor).run(scene)
    assert run.complete and len(run.removed) == 30
    assert world.side_up == "bottom" and len(world.removed) == 30
    kinematic_executor = KinematicExecutor()
    kinematic_executor.setup(cell)
    kinematic = Scheduler(pack, cell, kinematic_executor).run(scene)
    # the same work on the same arms; the moves home in between follow the controllers' real timing
    # (which job comes free first), so their number may differ from the kinematic run's
    work, kinematic_work = ([i for i in r.intervals if i.role is not Role.RETREAT] for r in (run, kinematic))
    assert sorted(i.action for i in work) == sorted(i.action for i in kinematic_work)
    assert {i.action: i.arm for i in work} == {i.action: i.arm for i in kinematic_work}
    # the seat met each screw: a contact force from the world, not a timeout
    seats = [c for c in world.calls if c.name == "get_ft_sensor_data"]
    assert len(seats) >= 2 * 24  # 24 screws, at least a contact and a preload reading each
    assert world.calls[-1].name == "disconnect" and executor.stops == {"tooling": "set_state(4)",
                                                                      "manipulation": "set_state(4)"}


def test_a_target_outside_the_safety_box_is_refused_and_nothing_is_sent(pack: Pack, cell: Cell, scene: Scene) -> None:
    far = load_scene(SCENE, pack)
    executor, world = dry_run_executor(pack, far)
    factory_actions = Scheduler(pack, cell, executor).factory
    part = next(p for p in far.instances if p.id == "lid")
    moved = type(part)(part.id, part.label, (0.6, 0.0, 0.026), part.footprint)
    action = factory_actions.resolve(pack.templates["lift_cover"], moved)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        before = len(world.calls)
        with pytest.raises(TargetRefused, match="outside the safety box"):
            executor.execute(cell.arms["manipulation"], action, cell.arms["manipulation"].home)
        sent = [c.name for c in world.calls[before:]]
    assert "set_position" not in sent and set(sent) <= STOP_CALLS
    assert executor.stopped


def _two_actions(pack: Pack, cell: Cell, scene: Scene, executor: XArmExecutor) -> tuple[Action, Action]:
    factory = Scheduler(pack, cell, executor).factory
    parts = {p.id: p for p in scene.instances}
    screw = factory.resolve(pack.templates["unscrew"], parts["screw_1"])
    lid = factory.resolve(pack.templates["lift_cover"], parts["lid"])
    return screw, lid


def test_both_arms_run_at_once_and_outcomes_come_in_completion_order(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene, time_scale=0.02)
    screw, lid = _two_actions(pack, cell, scene, executor)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        started = time.monotonic()
        executor.start(cell.arms["tooling"], screw, cell.arms["tooling"].home)   # 6 s rotation: slow
        executor.start(cell.arms["manipulation"], lid, cell.arms["manipulation"].home)
        with pytest.raises(EgrapError, match="busy"):
            executor.start(cell.arms["tooling"], screw, cell.arms["tooling"].home)
        first = next_outcome(executor, 10)
        second = next_outcome(executor, 10)
        elapsed = time.monotonic() - started
        assert executor.wait_next(timeout=0.1) is None  # nothing left running
    assert (first.arm, second.arm) == ("manipulation", "tooling")
    assert first.success and second.success, (first.detail, second.detail)
    assert first.started_at + first.duration <= second.started_at + second.duration
    assert elapsed < first.duration + second.duration  # they overlapped
    arms_in_order = [c.arm for c in world.calls[first_motion(world):]]
    switches = sum(1 for a, b in itertools.pairwise(arms_in_order) if a != b)
    assert switches > 2  # the two arms' calls interleave


FAULTS = [
    ("collision", "manipulation", 6, FailureReason.COLLISION, "C31 Collision Caused Abnormal Current"),
    ("joint_limit", "tooling", 3, FailureReason.STOPPED, "C23 Joints Angle Exceed Limit"),
    ("lost_connection", "tooling", 3, FailureReason.STOPPED, "connection"),
]


@pytest.mark.parametrize(("fault", "arm", "after", "reason", "message"), FAULTS)
def test_a_controller_fault_mid_run_stops_both_arms(pack: Pack, cell: Cell, scene: Scene, fault: str, arm: str,
                                                    after: int, reason: FailureReason, message: str) -> None:
    executor, world = dry_run_executor(pack, scene, time_scale=0.01, injections=[(arm, fault, after)])
    screw, lid = _two_actions(pack, cell, scene, executor)
    other = "manipulation" if arm == "tooling" else "tooling"
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        executor.start(cell.arms["tooling"], screw, cell.arms["tooling"].home)
        executor.start(cell.arms["manipulation"], lid, cell.arms["manipulation"].home)
        outcomes = {o.arm: o for o in (next_outcome(executor, 10), next_outcome(executor, 10))}
        stop_at = len(world.calls)
        with pytest.raises(ExecutorStopped, match=message):
            executor.start(cell.arms[other], screw if other == "tooling" else lid, cell.arms[other].home)
    assert outcomes[arm].reason is reason and message in outcomes[arm].detail
    assert outcomes[other].reason is FailureReason.STOPPED and "stopped" in outcomes[other].detail
    assert executor.stopped and message in executor.stop_reason
    assert other in executor.stops
    if fault != "lost_connection":
        assert arm in executor.stops
    else:
        assert "connection is lost" in executor.stops[arm]
    assert {c.name for c in world.calls[stop_at:]} <= {"disconnect"}
    stop_index = max(i for i, c in enumerate(world.calls) if c.name in ("set_state", "emergency_stop")
                     and c.args != (0,))
    assert {c.name for c in world.calls[stop_index + 1:]} <= {"disconnect"}


def test_the_vacuum_that_never_reaches_pressure_is_lost_suction_and_retried(pack: Pack, cell: Cell,
                                                                            scene: Scene) -> None:
    tries = pack.templates["lift_cover"].retry.tries
    executor, world = dry_run_executor(pack, scene, injections=[("manipulation", "no_vacuum", 0)] * tries)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        run = Scheduler(pack, cell, executor).run(scene)
    lid = [i for i in run.intervals if i.action.startswith("lid/lift_cover")]
    assert tries > 1 and [i.outcome for i in lid] == ["lost_suction"] * tries
    assert run.blocked == {"lid": f"lift_cover failed: lost_suction on try {tries} of {tries}"}
    vacuum_offs = [c for c in world.calls if c.name == "set_vacuum_gripper" and c.args == (False,)]
    assert vacuum_offs  # a failed pick leaves the gripper off
    stop_index = max(i for i, c in enumerate(world.calls) if c.name == "set_state" and c.args == (4,))
    assert {c.name for c in world.calls[stop_index + 1:]} <= {"set_state", "get_state", "get_err_warn_code",
                                                             "disconnect", "set_tgpio_digital"}


def test_a_stuck_lid_is_a_resistance_stop_put_back_and_let_go(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    world.stuck.add("lid")
    _, lid = _two_actions(pack, cell, scene, executor)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        outcome = executor.execute(cell.arms["manipulation"], lid, cell.arms["manipulation"].home)
    assert outcome.reason is FailureReason.RESISTANCE_STOP and "put back and let go" in outcome.detail
    assert "lid" not in world.taken and "lid" not in world.removed


def test_a_slipping_driver_is_reported_by_its_alarm_input(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, _world = dry_run_executor(pack, scene, injections=[("tooling", "slip", 0)])
    screw, _ = _two_actions(pack, cell, scene, executor)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        outcome = executor.execute(cell.arms["tooling"], screw, cell.arms["tooling"].home)
    assert outcome.reason is FailureReason.SLIP and "alarm input" in outcome.detail


def test_the_watchdog_stops_both_arms_when_a_call_stalls(pack: Pack, scene: Scene, tmp_path: Path) -> None:
    text = (REPO / "device_packs" / "cells" / "xarm_example.yaml").read_text().replace("watchdog: 30", "watchdog: 0.3")
    quick = tmp_path / "cell.yaml"
    quick.write_text(text)
    cell = load_cell(quick)
    executor, _world = dry_run_executor(pack, scene, injections=[("tooling", "stall", 0)])
    screw, _ = _two_actions(pack, cell, scene, executor)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        executor.start(cell.arms["tooling"], screw, cell.arms["tooling"].home)
        outcome = next_outcome(executor, 5)
    assert outcome.reason is FailureReason.STOPPED
    assert "watchdog: arm 'tooling' made no progress" in executor.stop_reason
    assert executor.stops["tooling"] == "set_state(4)" and "manipulation" in executor.stops


def test_ctrl_c_stops_both_arms(pack: Pack, cell: Cell, scene: Scene) -> None:
    executor, world = dry_run_executor(pack, scene)
    with pytest.raises(KeyboardInterrupt), executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        raise KeyboardInterrupt
    assert executor.stop_reason == "interrupted (Ctrl-C)"
    assert set(executor.stops) == {"tooling", "manipulation"}
    executor.shutdown()  # twice is safe
    assert [c.name for c in world.calls].count("disconnect") == 2


def test_a_lost_connection_while_idle_is_seen_by_the_watchdog(pack: Pack, scene: Scene, tmp_path: Path) -> None:
    text = (REPO / "device_packs" / "cells" / "xarm_example.yaml").read_text().replace("watchdog: 30", "watchdog: 0.2")
    cell_file = tmp_path / "cell.yaml"
    cell_file.write_text(text)
    cell = load_cell(cell_file)
    executor, _world = dry_run_executor(pack, scene)
    with executor:
        executor.setup(cell)
        executor.load_device(pack, scene.instances)
        executor.links["manipulation"].controller.disconnect()
        deadline = time.monotonic() + 3
        while not executor.stopped and time.monotonic() < deadline:
            time.sleep(0.02)
    assert "manipulation" in executor.stop_reason and "connection" in executor.stop_reason
    assert executor.stops["tooling"] == "set_state(4)"


# -- the CLI -------------------------------------------------------------------------------------
def run_cli(*args: str) -> Result:
    from egrap.cli import app

    return CliRunner().invoke(app, list(args))


def test_xarm_check_reports_each_arm_and_moves_nothing(monkeypatch: pytest.MonkeyPatch, cell: Cell) -> None:
    import egrap.xarm_cli as xarm_cli

    world = FakeWorld()
    made: dict[str, FakeXArm] = {}

    def factory(arm: Arm) -> FakeXArm:
        assert arm.controller is not None  # each arm of xarm_example has one
        made[arm.name] = FakeXArm(arm.controller.ip, do_not_open=True, world=world, arm=arm)
        made[arm.name].warn_code = 14 if arm.name == "manipulation" else 0
        return made[arm.name]

    monkeypatch.setattr(xarm_cli, "make_controller", factory)
    result = run_cli("xarm", "check", "--cell", "xarm_example")
    assert result.exit_code == 0, result.output
    assert "tooling (xArm5, 192.168.1.201): connected, firmware v2.5.0, state 4 (stopped)" in result.output
    assert "warning: controller warning W14 User instructions and parameters have no solution" in result.output
    sent = {c.name for c in world.calls}
    assert sent == {"connect", "get_version", "get_state", "get_err_warn_code", "get_position", "disconnect"}


def test_xarm_check_fails_on_a_controller_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import egrap.xarm_cli as xarm_cli

    def factory(arm: Arm) -> FakeXArm:
        fake = FakeXArm(do_not_open=True, world=FakeWorld(), arm=arm)
        fake.error_code = 22 if arm.name == "tooling" else 0
        return fake

    monkeypatch.setattr(xarm_cli, "make_controller", factory)
    result = run_cli("xarm", "check", "--cell", "xarm_example")
    assert result.exit_code == 1
    assert "error: controller error C22 Self-Collision Error" in result.output


class _Unanswered(FakeXArm):
    """A controller nothing answers at: the SDK's connect raises a bare Exception."""

    def connect(self, *args: object, **kwargs: object) -> None:
        raise Exception("failed to check version, close")


def test_a_controller_that_does_not_answer_is_a_clean_error(monkeypatch: pytest.MonkeyPatch, cell: Cell) -> None:
    import egrap.xarm_cli as xarm_cli

    def factory(arm: Arm) -> FakeXArm:
        return _Unanswered(do_not_open=True, world=FakeWorld(), arm=arm)

    monkeypatch.setattr(xarm_cli, "make_controller", factory)
    result = run_cli("xarm", "check", "--cell", "xarm_example")
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "tooling (xArm5, 192.168.1.201): not reachable (failed to check version, close)" in result.output
    with pytest.raises(EgrapError, match=r"arm 'tooling': could not connect to the controller at 192.168.1.201: "
                                         r"failed to check version, close"):
        XArmExecutor(factory).setup(cell)


def test_dry_run_prints_every_call_and_completes() -> None:
    result = run_cli("xarm", "dry-run", "--pack", "hdd_3_5", "--scene", str(SCENE), "--cell", "xarm_example")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "tooling: connect()"
    assert "tooling: set_tcp_offset([0, 0, 140, 0, 0, 0], is_radian=False, wait=True)" in lines
    assert "manipulation: set_vacuum_gripper(True, wait=True, timeout=3, hardware_version=1)" in lines
    assert "dry run (simulated, no controller connected)" in result.output
    assert lines[-1] == "all 30 parts removed"


@pytest.mark.parametrize(("inject", "reason"), [
    (["manipulation:collision@5"], "C31 Collision Caused Abnormal Current"),
    (["tooling:joint_limit@3"], "C23 Joints Angle Exceed Limit"),
    (["tooling:lost_connection@3"], "not connected (the connection to the control box is lost)"),
    (["manipulation:no_vacuum"] * 3, "lift_cover failed: lost_suction on try 3 of 3"),
    (["stuck:lid"], "lift_cover failed: resistance_stop")])
def test_dry_run_with_a_fault_exits_1_with_the_reason(inject: list[str], reason: str) -> None:
    options = [arg for item in inject for arg in ("--inject", item)]
    result = run_cli("xarm", "dry-run", "--pack", "hdd_3_5", "--scene", str(SCENE), "--cell", "xarm_example",
                     *options)
    assert result.exit_code == 1, result.output
    assert reason in result.output
    calls = [line for line in result.output.splitlines() if line.startswith(("tooling: ", "manipulation: "))]
    stops = [i for i, line in enumerate(calls) if "set_state(4)" in line or "emergency_stop()" in line]
    assert stops and all(line.split(": ", 1)[1].split("(")[0] in STOP_CALLS for line in calls[stops[0]:])


def test_dry_run_rejects_an_unknown_fault() -> None:
    result = run_cli("xarm", "dry-run", "--pack", "hdd_3_5", "--scene", str(SCENE), "--cell", "xarm_example",
                     "--inject", "tooling:gremlins")
    assert result.exit_code != 0
