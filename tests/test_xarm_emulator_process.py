"""Emulated controllers served from a process of their own (executors/xarm/emulator_process.py):
the unmodified SDK and the executor set up against them from this process, what they received
read off them where they are, a fault armed there reaching the executor here, and errors there
raised here."""
from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator

import pytest

from engine.cell.loader import load_cell
from engine.errors import EgrapError
from engine.pack.loader import load_pack
from engine.scene.loader import load_scene
from executors.xarm.emulator import EmulatedCell
from executors.xarm.emulator_process import PRIORITY_BOOST, EmulatorProcess
from executors.xarm.executor import XArmExecutor
from tests.conftest import REPO
from tests.test_xarm_stops import until

pytestmark = pytest.mark.slow  # through the real SDK against the emulator: seconds a test (CI runs them)
HDD = REPO / "device_packs" / "hdd_3_5"


def received(emulated: EmulatedCell, arm: str) -> list[str]:
    return [entry.what for entry in emulated.arms[arm].journal]


def server_pid(emulated: EmulatedCell) -> int:
    return os.getpid()


def niceness(emulated: EmulatedCell) -> int:
    return os.nice(0)


def pause(emulated: EmulatedCell, arm: str) -> None:
    emulated.arms[arm].inject_pause()


def fails(emulated: EmulatedCell) -> None:
    raise ValueError("no such register")


@pytest.fixture(scope="module")
def controllers() -> Iterator[EmulatorProcess]:
    with EmulatorProcess() as process:
        yield process


def test_the_sdk_sets_up_against_controllers_in_their_own_process(controllers: EmulatorProcess) -> None:
    pack = load_pack(HDD)
    scene = load_scene(HDD / "scenes" / "l1_lid.yaml", pack)
    with controllers.serving(load_cell("xarm_emulated"), scene) as cell:
        assert controllers.call(server_pid) != os.getpid()
        assert all(arm.controller is not None and arm.controller.ip.startswith("127.") for arm in cell.arms.values())
        with XArmExecutor(simulated=True) as executor:
            executor.setup(cell)
            executor.load_device(pack, scene.instances)
            controllers.call(pause, "tooling")
            assert until(lambda: executor.stopped, timeout=3.0)
            assert executor.stop_reason == "arm 'tooling': the controller reports the arm paused (state 3)"
        for arm in cell.arms:
            commands = controllers.call(received, arm)
            assert commands[0] == "get_version" and "motion_enable" in commands  # the SDK's connect, then setup
        tooling = controllers.call(received, "tooling")
        assert "set_state" in tooling[tooling.index("fault: pause"):]  # the stop came after the pause


def test_an_error_there_is_raised_here_and_a_call_needs_controllers_served(controllers: EmulatorProcess) -> None:
    with pytest.raises(EgrapError, match="no controllers are served"):
        controllers.call(server_pid)
    pack = load_pack(HDD)
    with controllers.serving(load_cell("xarm_emulated"), load_scene(HDD / "scenes" / "l1_lid.yaml", pack)):
        with pytest.raises(EgrapError, match="ValueError: no such register"):
            controllers.call(fails)
        assert controllers.call(server_pid) != os.getpid()  # the process goes on after an error


def test_the_controllers_outlive_the_signals_a_terminal_sends_the_whole_process_group(
        controllers: EmulatorProcess) -> None:
    """Ctrl-C and a hang-up reach every process of the group: the run stops its arms through
    controllers that are still there (as a real cell's are)."""
    pack = load_pack(HDD)
    with controllers.serving(load_cell("xarm_emulated"), load_scene(HDD / "scenes" / "l1_lid.yaml", pack)):
        pid = controllers.call(server_pid)
        for sent in (signal.SIGINT, signal.SIGHUP):
            os.kill(pid, sent)
        time.sleep(0.2)
        assert controllers.call(server_pid) == pid
        assert controllers.call(received, "tooling") == []  # still serving, nothing sent yet


def test_the_controllers_take_a_higher_priority_where_they_may(controllers: EmulatorProcess) -> None:
    """As a real cell's controllers have CPUs of their own: ahead of the run's work (as root)."""
    pack = load_pack(HDD)
    with controllers.serving(load_cell("xarm_emulated"), load_scene(HDD / "scenes" / "l1_lid.yaml", pack)):
        theirs = controllers.call(niceness)
    ours = os.nice(0)
    assert theirs == (max(ours - PRIORITY_BOOST, -20) if os.geteuid() == 0 else ours)
