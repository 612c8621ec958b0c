"""The emulated arm's I/O: the tool connector's and the control box's digital lines, and the
UFACTORY vacuum gripper on the tool connector.

Tool outputs are written, and tool inputs read, as the SDK addresses the end effector's
registers through the controller; a write's high byte says which outputs change, its low byte
their values, in the bit order of the SDK's ``tgpio_set_digital``. The vacuum gripper's pump runs
while its "on" output is 1 and its "off" output 0 (tool outputs 0/1 on hardware version 1, 3/4
on version 2); its "object picked" input (tool input 0, or 3) rises ``PICK_DELAY`` seconds later
if something is under the cup (the controller's surroundings say).
"""
from __future__ import annotations

from dataclasses import dataclass, field

TOOL_DIGITAL_IN = 0x0A14
TOOL_DIGITAL_OUT = 0x0A15
TOOL_DIGITAL_IN_2 = 0x0A12     # tool input 2 (xArm Lite 6 and 850)
TOOL_OUTPUT_STATES = 0x0A18
OUTPUT_BITS = (0, 1, 4, 2, 3)  # the register bit of tool outputs 0..4
INPUT_BITS = (0, 1, None, 2, 3)  # the register bit of tool inputs 0..4 (input 2 has its own register)
PICK_DELAY = 0.2               # s from the pump starting to the "object picked" input rising
PUMP_LINES = {1: (0, 1), 2: (3, 4)}  # hardware version -> (on output, off output); the sensor is the on line's input


@dataclass
class Tooling:
    """Digital lines by (bus, number), bus "tool" or "controller", and the vacuum's state."""

    outputs: dict[tuple[str, int], int] = field(default_factory=dict)
    inputs: dict[tuple[str, int], int] = field(default_factory=dict)
    pump_since: dict[int, float] = field(default_factory=dict)  # hardware version -> when the pump started

    def write_tool(self, word: int, now: float) -> None:
        """Apply a write to the tool's output register."""
        for line, bit in enumerate(OUTPUT_BITS):
            if word & (0x100 << bit):
                self.outputs[("tool", line)] = (word >> bit) & 1
        for version, (on, off) in PUMP_LINES.items():
            running = self.outputs.get(("tool", on), 0) == 1 and self.outputs.get(("tool", off), 0) == 0
            if not running:
                self.pump_since.pop(version, None)
            else:
                self.pump_since.setdefault(version, now)

    def write_controller(self, words: list[int]) -> None:
        """Apply a write to the control box's outputs: word 0 for lines 0-7, word 1 for 8-15."""
        for bank, word in enumerate(words):
            for bit in range(8):
                if word & (0x100 << bit):
                    self.outputs[("controller", bank * 8 + bit)] = (word >> bit) & 1

    def tool_input(self, line: int, now: float, held: bool) -> int:
        """Tool input ``line``; ``held``: whether an object lies under the suction cup."""
        for version, (on, _) in PUMP_LINES.items():
            if line == on and version in self.pump_since:
                return int(held and now - self.pump_since[version] >= PICK_DELAY)
        return self.inputs.get(("tool", line), 0)

    def tool_inputs_word(self, now: float, held: bool) -> int:
        return sum(self.tool_input(line, now, held) << bit for line, bit in enumerate(INPUT_BITS) if bit is not None)

    def tool_outputs_word(self) -> int:
        return sum(self.outputs.get(("tool", line), 0) << bit for line, bit in enumerate(OUTPUT_BITS))

    def controller_inputs_word(self) -> int:
        return sum(self.inputs.get(("controller", line), 0) << line for line in range(16))

    def controller_outputs_word(self) -> int:
        return sum(self.outputs.get(("controller", line), 0) << line for line in range(16))
