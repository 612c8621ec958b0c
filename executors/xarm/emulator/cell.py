"""One emulated controller per arm of a cell, at each arm's controller address.

``EmulatedCell(cell)`` starts them in background threads (a context manager; ``stop`` ends them
within a bound); ``serve(cell, until)`` serves in the foreground until ``until()`` says stop,
for a command line. Their clocks run ``cell.time_scale`` times faster than the wall clock (the
cell's ``emulation.time_scale``), and each arm's tool meets what ``surroundings`` gives it (by
arm name; default: free space). Each arm's controller address must be a loopback address (127.0.0.0/8,
all loopback on Linux): the SDK's ports are fixed, so each arm needs its own address.
"""
from __future__ import annotations

import ipaddress
import math
import time
from collections.abc import Callable, Mapping

from engine.cell.arm_models import arm_model as described_model
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from executors.xarm.emulator.controller import ArmModel, Surroundings
from executors.xarm.emulator.server import SDK_PORTS, ControllerEmulator, Ports
from executors.xarm.frames import MM, to_arm_mm


def arm_model(arm: Arm) -> ArmModel:
    """The emulated arm for ``arm``: its reach, its axes, its tool at the arm's home pose."""
    x, y, z = to_arm_mm(arm, arm.home)
    roll, pitch, yaw = (math.radians(v) for v in (arm.controller.tool_orientation if arm.controller
                                                  else (180.0, 0.0, 0.0)))
    return ArmModel(reach=arm.reach * MM, axis=described_model(arm.model).dof, pose=(x, y, z, roll, pitch, yaw))


def loopback_address(arm: Arm) -> str:
    if arm.controller is None:
        raise EgrapError(f"arm '{arm.name}' has no controller address to emulate")
    address = arm.controller.ip
    if not ipaddress.ip_address(address).is_loopback:
        raise EgrapError(f"arm '{arm.name}': controller address {address} is not a loopback address; "
                         f"the emulator serves on 127.0.0.0/8 only")
    return address


class EmulatedCell:
    """The emulated controllers of ``cell``'s arms, by arm name."""

    def __init__(self, cell: Cell, ports: Ports = SDK_PORTS, surroundings: Mapping[str, Surroundings] | None = None):
        addresses = {name: loopback_address(arm) for name, arm in cell.arms.items()}
        if len(set(addresses.values())) < len(addresses):
            raise EgrapError(f"cell '{cell.name}': two arms share a controller address ({addresses})")
        self.time_scale = cell.time_scale
        self.arms = {name: ControllerEmulator(addresses[name], arm_model(arm), ports, name, cell.time_scale)
                     for name, arm in cell.arms.items()}
        for name, around in (surroundings or {}).items():
            self.arms[name].controller.surroundings = around

    def start(self) -> EmulatedCell:
        try:
            for emulator in self.arms.values():
                emulator.start()
        except OSError:
            self.stop()
            raise
        return self

    def stop(self, timeout: float = 2.0) -> None:
        for emulator in self.arms.values():
            emulator.stop(timeout)

    def __enter__(self) -> EmulatedCell:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve(cell: Cell, until: Callable[[], bool], poll: float = 0.2, ports: Ports = SDK_PORTS,
          started: Callable[[EmulatedCell], None] | None = None,
          surroundings: Mapping[str, Surroundings] | None = None) -> EmulatedCell:
    """Serve ``cell``'s emulated controllers until ``until()`` is true (checked every ``poll`` s);
    a KeyboardInterrupt also ends it.

    ``cell``: the cell; ``until``: says when to stop; ``poll``: seconds between two looks at it;
    ``ports``: where to listen; ``started``: told once every port listens; ``surroundings``: what
    each arm's tool meets (by arm name). Returns the stopped cell (for its logs)."""
    emulated = EmulatedCell(cell, ports, surroundings).start()
    try:
        if started is not None:
            started(emulated)
        while not until():
            time.sleep(poll)
    except KeyboardInterrupt:
        pass
    finally:
        emulated.stop()
    return emulated
