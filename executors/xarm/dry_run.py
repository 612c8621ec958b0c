"""A dry run: the xarm executor through the unmodified SDK against emulated controllers served
in this process on loopback, connecting to no real controller.

``dry_run_cell(cell, scene, faults)`` serves one emulator per arm of ``cell`` at a loopback
address of its own, at the SDK's own ports (502 needs root or a lowered
``ip_unprivileged_port_start``: the SDK decodes a report by the port it came from, so no other
port will do). Each arm's tool feels the scene's parts where the scene puts them
(``executors/xarm/emulator/device.py``); its vacuum cup catches wherever it is switched on
(``Cup``). The controllers' clocks run ``TIME_SCALE`` times the wall's (a cell's own
``emulation.time_scale`` where it has one). It yields the cell as the run sees it (its
controllers at those addresses) and the emulators. ``inject(emulated, faults)`` rehearses
controller faults (``FAULTS``) at given seconds of the controllers' clock; ``received(emulated)``
is every command the controllers received, in the order they received it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import struct
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

from engine.cell.model import Cell
from engine.errors import EgrapError, UsageError
from engine.scene.model import Scene
from executors.xarm.dry_run_faults import FAULTS
from executors.xarm.emulator import SDK_PORTS, EmulatedCell, Surroundings
from executors.xarm.emulator.device import device_surroundings
from executors.xarm.emulator.motion import Pose

TIME_SCALE = 100.0  # the emulated controllers' clocks against the wall's in a dry run
JOINT_LIMIT_ERROR, COLLISION = 23, "collision"
FLOAT_PARAMS = frozenset({"set_position", "set_servo_angle", "set_pause_time", "set_tcp_offset", "set_tcp_load",
                          "set_reduced_max_tcp_speed", "set_reduced_max_joint_speed"})


@dataclass(frozen=True)
class Fault:
    """A controller fault to rehearse: ``kind`` (one of ``FAULTS``) on ``arm`` at ``at`` seconds
    of the controllers' clock after the run starts."""

    arm: str
    kind: str
    at: float = 0.0


@dataclass(frozen=True)
class Received:
    """A command one emulated controller received (``time``: ``time.monotonic``)."""

    time: float
    arm: str
    what: str
    params: bytes

    def __str__(self) -> str:
        return f"{self.arm}: {self.what}({_shown(self.what, self.params)})"


def _shown(what: str, params: bytes) -> str:
    """A command's parameters as the SDK sent them: floats for the commands that send floats,
    else the bytes."""
    if what in FLOAT_PARAMS and len(params) % 4 == 0:
        return ", ".join(f"{v:g}" for v in (round(f, 3) for f in struct.unpack(f"<{len(params) // 4}f", params)))
    return ", ".join(str(b) for b in params)


@dataclass(frozen=True)
class Cup:
    """``around``'s forces with a vacuum cup that catches wherever it is switched on (a scene's
    heights are what a camera saw, not a model the cup could miss), or nowhere (``catches`` False:
    the ``no_vacuum`` fault)."""

    around: Surroundings
    catches: bool = True

    def force(self, pose: Pose) -> tuple[float, ...]:
        return self.around.force(pose)

    def under_cup(self, pose: Pose) -> bool:
        return self.catches


def loopback_cell(cell: Cell) -> Cell:
    """``cell`` with each arm's controller at a loopback address of this process's own, its
    clocks time-scaled (a cell's own emulation time scale kept)."""
    base = 60 + os.getpid() % 60
    arms = {name: dataclasses.replace(arm, controller=dataclasses.replace(
                arm.controller, ip=f"127.{base}.{os.getpid() // 60 % 250}.{i + 1}"))
            for i, (name, arm) in enumerate(cell.arms.items()) if arm.controller is not None}
    return dataclasses.replace(cell, arms={**cell.arms, **arms}, emulated=True,
                               time_scale=cell.time_scale if cell.emulated else TIME_SCALE)


@contextlib.contextmanager
def dry_run_cell(cell: Cell, scene: Scene, faults: Iterable[Fault] = ()) -> Iterator[tuple[Cell, EmulatedCell]]:
    """While inside: ``cell``'s controllers emulated on loopback (see the module docstring);
    ``no_vacuum`` faults take effect from the start."""
    the_cell = loopback_cell(cell)
    empty = {fault.arm for fault in faults if fault.kind == "no_vacuum"}
    surroundings: dict[str, Surroundings] = {name: Cup(around, name not in empty) for name, around in
                                             device_surroundings(the_cell, scene.instances).items()}
    emulated = EmulatedCell(the_cell, SDK_PORTS, surroundings)
    try:
        emulated.start()
    except OSError as exc:
        raise EgrapError(f"a dry run serves emulated controllers at the SDK's ports on loopback, and cannot "
                         f"({exc.strerror}): port 502 needs root or a lowered net.ipv4.ip_unprivileged_port_start"
                         ) from None
    try:
        yield the_cell, emulated
    finally:
        emulated.stop()


def inject(emulated: EmulatedCell, faults: Iterable[Fault], io: Mapping[str, tuple[str, int]]) -> None:
    """Rehearse ``faults`` from now on (``io``: each arm's driver alarm input, for ``slip``)."""
    for fault in faults:
        emulator = emulated.arms[fault.arm]
        after = fault.at / emulated.time_scale
        if fault.kind == COLLISION:
            emulator.inject_collision(after)
        elif fault.kind == "joint_limit":
            emulator.inject_error(JOINT_LIMIT_ERROR, after)
        elif fault.kind == "lost_connection":
            emulator.drop_link(after)
        elif fault.kind == "stall":
            emulator.stall_link(after)
        elif fault.kind == "pause":
            emulator.inject_pause(after)
        elif fault.kind == "slip":
            if fault.arm not in io:
                raise UsageError(f"--inject {fault.arm}:slip: arm '{fault.arm}' has no io.screwdriver.alarm "
                                 f"input to raise")
            emulator.set_input(*io[fault.arm], 1, after)
        elif fault.kind != "no_vacuum":
            raise UsageError(f"no fault '{fault.kind}' to rehearse (faults: {', '.join(FAULTS)})")


def received(emulated: EmulatedCell) -> list[Received]:
    """Every command the emulated controllers received, in the order they received it."""
    entries = [Received(entry.time, name, entry.what, entry.params) for name, emulator in emulated.arms.items()
               for entry in emulator.journal if not entry.what.startswith("fault: ")]
    return sorted(entries, key=lambda entry: entry.time)
