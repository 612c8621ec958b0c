"""An xArm controller emulator that the unmodified xarm-python-sdk connects to over loopback.

See docs/real-cell.md ("The controller emulator") for what it models and what it does not.
"""

from executors.xarm.emulator.cell import EmulatedCell, serve
from executors.xarm.emulator.controller import ArmModel, Controller, FreeSpace, Surroundings
from executors.xarm.emulator.server import ANY_PORTS, SDK_PORTS, ControllerEmulator, Entry, Ports, Received

__all__ = ["ANY_PORTS", "SDK_PORTS", "ArmModel", "Controller", "ControllerEmulator", "EmulatedCell", "Entry",
           "FreeSpace", "Ports", "Received", "Surroundings", "serve"]
