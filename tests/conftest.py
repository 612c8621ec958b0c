"""Shared fixtures: the bundled HDD pack, the test-owned packs under tests/data/, and the CLI run in-process.

Engine tests use the test drive (tests/data/drive: pack, scenes, pack tests) or the minimal pack, never the
shipped device_packs/hdd_3_5, so a pack author editing the shipped pack breaks no engine test; the tests
that check the shipped files themselves use ``hdd_pack``."""
from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import json
import os
import re
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from egrap.cli import main
from engine.actions.factory import Action
from engine.geometry import Vec3
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.records import Outcome
from sim.model import ModelPart, ScrewVariant

if TYPE_CHECKING:
    from egrap.xarm_emulated import ServedControllers
    from engine.cell.model import Cell
    from executors.xarm.emulator import ControllerEmulator, EmulatedCell, Ports

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
MINIMAL_PACK = DATA / "minimal_pack.yaml"
DRIVE = DATA / "drive"  # the test drive: a three-layer pack with every relation, see its pack.yaml
DRIVE_SCENES = DRIVE / "scenes"
CELL = DATA / "cell.yaml"  # the tests' two-arm cell, modelled on the paper's testbed


@dataclass(frozen=True)
class CliResult:
    """What one ``egrap`` command returned and printed."""
    returncode: int
    stdout: str
    stderr: str


def egrap(*args: str, cwd: Path = REPO) -> CliResult:
    """Run ``egrap ARGS`` in this process through ``egrap.cli.main`` (so coverage counts it),
    from the working folder ``cwd``, capturing what it prints."""
    out, err = io.StringIO(), io.StringIO()
    previous = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    finally:
        os.chdir(previous)
    return CliResult(code, out.getvalue(), err.getvalue())


def first_pose(action: Action) -> Vec3:
    """The pose of ``action``'s first step, where the tests start the arm that runs it."""
    pose = action.steps[0].pose
    assert pose is not None, f"{action.id} starts with a step that does not move"
    return pose


def next_outcome(executor: Executor, timeout: float | None = None) -> Outcome:
    """The next outcome of ``executor``, which comes (within ``timeout`` s where one is given)."""
    outcome = executor.wait_next(timeout=timeout)
    assert outcome is not None, "no outcome came" if timeout is None else f"no outcome within {timeout} s"
    return outcome


def screw_variant(part: ModelPart) -> ScrewVariant:
    """The variant of ``part``, a screw (every screw of a device model has one)."""
    assert part.variant is not None, f"part '{part.id}' is not a screw"
    return part.variant


@pytest.fixture(scope="session")
def hdd_pack() -> Pack:
    return load_pack("hdd_3_5")


def hdd_in_format_3(folder: Path) -> str:
    """The HDD pack (with its device models) copied into ``folder``: its ``pack.yaml``'s text, made
    format 3, for a test to add a format-3 key to and write back."""
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", folder)
    text = (folder / "pack.yaml").read_text()
    assert text.count("\negrap_pack: 2\n") == 1
    return text.replace("\negrap_pack: 2\n", "\negrap_pack: 3\n")


def write_pack(folder: Path, data: dict[str, Any], name: str = "pack.yaml") -> Path:
    """Pack ``data`` written to ``folder/name`` (as JSON, which is YAML: one key a line)."""
    file = folder / name
    file.write_text(json.dumps(data, indent=1))
    return file


def uncounted_hdd(folder: Path) -> Path:
    """The HDD pack (with its device models) copied into ``folder``, its expected counts taken out:
    a pack that expects nothing, for a test of what a run does where only the world (or nothing)
    says what a device holds."""
    shutil.copytree(REPO / "device_packs" / "hdd_3_5", folder)
    path = folder / "pack.yaml"
    path.write_text(re.sub(r"    expected_count: .*\n", "", path.read_text()))
    return folder


@pytest.fixture(scope="session")
def uncounted_hdd_pack() -> Pack:
    """The HDD pack with no expected counts: scenes of a part of a drive, judged by what they hold."""
    return load_pack(REPO / "device_packs" / "hdd_3_5").without_counts()


@pytest.fixture(scope="session")
def minimal_pack() -> Pack:
    return load_pack(MINIMAL_PACK)


@pytest.fixture(scope="session")
def drive_pack() -> Pack:
    return load_pack(DRIVE)


# -- the xArm controller emulator (tests/test_xarm_emulator.py, tests/test_xarm_stops.py) ---------
_loopback_addresses = itertools.count(2)


def fresh_address() -> str:
    """A loopback address no other test (nor another run at the same time) uses."""
    n = next(_loopback_addresses)
    return f"127.{100 + os.getpid() % 150}.{n // 250}.{n % 250 + 1}"


@pytest.fixture
def sdk_ports(monkeypatch: pytest.MonkeyPatch) -> Callable[[ControllerEmulator], None]:
    """Start an emulator at the SDK's ports; where port 502 needs a privilege this process lacks,
    at ports the OS chooses (the same for every emulator of the test), which the SDK is then
    pointed at (its port constants, in this process only)."""
    chosen: list[Ports] = []

    def start(emulator: ControllerEmulator) -> None:
        if start_where_allowed(emulator, chosen):
            point_sdk_at(emulator.ports, monkeypatch)
    return start


def start_where_allowed(emulator: ControllerEmulator, chosen: list[Ports]) -> bool:
    """Start ``emulator`` at the SDK's ports or, where port 502 needs a privilege this process
    lacks, at ``chosen[0]`` (ports the OS chooses for the first, noted in ``chosen``): whether it
    listens elsewhere than at the SDK's ports."""
    from executors.xarm.emulator import ANY_PORTS

    try:
        emulator.start()
        return False
    except PermissionError:
        emulator.ports = chosen[0] if chosen else ANY_PORTS
        emulator.start()
    chosen.append(emulator.ports)
    return True


def point_sdk_at(ports: Ports, monkeypatch: pytest.MonkeyPatch) -> None:
    """Point the SDK (its port constants, in this process only) at ``ports``."""
    from xarm.core.config.x_config import XCONF

    for name, port in (("TCP_CONTROL_PORT", ports.command), ("TCP_REPORT_NORM_PORT", ports.normal),
                       ("TCP_REPORT_RICH_PORT", ports.rich), ("TCP_REPORT_REAL_PORT", ports.real)):
        monkeypatch.setattr(XCONF.SocketConf, name, port)


def loopback_cell(name: str = "xarm_example") -> Cell:
    """Cell ``name`` with each arm's controller at a fresh loopback address."""
    from engine.cell.loader import load_cell

    cell = load_cell(name)
    arms = {name: dataclasses.replace(arm, controller=dataclasses.replace(arm.controller, ip=fresh_address()))
            for name, arm in cell.arms.items() if arm.controller is not None}
    return dataclasses.replace(cell, arms=arms)


@pytest.fixture
def emulated_cell(sdk_ports: Callable[[ControllerEmulator], None]) -> Iterator[tuple[Cell, EmulatedCell]]:
    """The example real cell, its arms at fresh loopback addresses, each served by an emulator."""
    from executors.xarm.emulator import SDK_PORTS, EmulatedCell

    cell = loopback_cell()
    emulated = EmulatedCell(cell, SDK_PORTS)
    for emu in emulated.arms.values():
        sdk_ports(emu)
    yield cell, emulated
    emulated.stop()


@pytest.fixture
def served_cell(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, list[ServedControllers]]:
    """The emulated cell's file with its controllers at fresh loopback addresses, and the
    controllers ``egrap teardown`` serves for it from their own process (``received``: what each
    was sent, once the run is over); where port 502 needs a privilege this process lacks, they
    listen at ports the OS chooses, which the SDK here is then pointed at."""
    from egrap import xarm_emulated
    from executors.xarm.emulator import SDK_PORTS

    cell = xarm_emulated.relocated_cell("xarm_emulated", {"tooling": fresh_address(), "manipulation": fresh_address()},
                                        tmp_path)
    served: list[ServedControllers] = []
    serving = xarm_emulated.serving

    def start(emulated: EmulatedCell) -> None:  # in the emulators' process (forked with this patch)
        chosen: list[Ports] = []
        for emulator in emulated.arms.values():
            start_where_allowed(emulator, chosen)

    @contextlib.contextmanager
    def watched(config: dict[str, object]) -> Iterator[ServedControllers | None]:
        with serving(config) as controllers:
            if controllers is not None:
                served.append(controllers)
                ports = next(iter(controllers.ports.values()))
                if ports != SDK_PORTS:
                    point_sdk_at(ports, monkeypatch)
            yield controllers

    monkeypatch.setattr(xarm_emulated, "start_emulators", start)
    monkeypatch.setattr(xarm_emulated, "serving", watched)
    return cell, served


# -- the view's browser tests (tests/test_view.py, test_view_compare.py, test_run_frames.py) ----
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"  # Debian's; Playwright's own browsers are never fetched


@pytest.fixture
def browser() -> Iterator[object]:
    """Debian's Chromium driven by Playwright (skipped where it is not installed)."""
    if not Path(CHROMIUM).is_file():
        pytest.skip("no Chromium here: apt-get install chromium (.ci/run installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield chromium
        chromium.close()
