"""The report ports' frames, laid out as the SDK's report thread parses them (``x3/base.py``).

Every frame starts with its own length (u32) and the state (low nibble) and mode (high nibble)
byte, then the command count, the joint angles (rad), the TCP pose (mm, rad) and the joint
torques. The real-time frame (port 30003) ends there; the normal frame (30001) adds the motor
flags, the error and warning codes, the TCP offset and payload and the sensitivities; the rich
frame (30002, the SDK's default) adds the arm type, the speed limits, the joint currents,
the controller GPIO, the F/T sensor, reduced mode, the TCP boundary and the fence.
"""
from __future__ import annotations

import math
import struct

from executors.xarm.emulator.controller import MAX_TCP_SPEED, Controller

REAL_SIZE, NORMAL_SIZE, RICH_SIZE = 87, 145, 587


def _common(c: Controller) -> bytearray:
    frame = bytearray(RICH_SIZE)
    frame[4] = (c.mode << 4) | c.state
    struct.pack_into(">H", frame, 5, len(c.queue))
    struct.pack_into("<7f", frame, 7, *c.joints)
    struct.pack_into("<6f", frame, 35, *c.pose)
    return frame


def _normal(c: Controller, frame: bytearray) -> None:
    motors = 0xFF if c.enabled else 0
    frame[87:91] = bytes([motors, motors, c.error, c.warning])
    struct.pack_into("<6f", frame, 91, *c.tcp_offset)
    struct.pack_into("<4f", frame, 115, *c.tcp_load)
    frame[131:133] = bytes([c.collision_sensitivity, c.teach_sensitivity])
    struct.pack_into("<3f", frame, 133, 0.0, 0.0, -1.0)


def _rich(c: Controller, frame: bytearray) -> None:
    frame[145:151] = bytes([c.model.arm_type, c.model.axis, 0, 0, 0, 0])
    frame[151:181] = f"v{c.model.firmware}".encode().ljust(30, b"\0")
    struct.pack_into("<5f", frame, 181, 10000.0, 1.0, 50000.0, 0.1, MAX_TCP_SPEED)
    struct.pack_into("<5f", frame, 201, 20.0, 0.01, 20.0, 0.0001, math.pi)
    struct.pack_into("<2f", frame, 221, 2.3, 2.7)
    struct.pack_into("<f", frame, 252, c.speed)
    frame[314] = int(c.simulation)
    frame[315] = int(c.collision_sensitivity > 0)
    struct.pack_into(">7H", frame, 341, *([4800] * 7))
    struct.pack_into(">HHH", frame, 385, c.tooling.controller_inputs_word() & 0xFF,
                     0, c.tooling.controller_outputs_word() & 0xFF)
    frame[401:433] = bytes([0xFF] * 32)  # every line a plain digital line (no function)
    struct.pack_into("<6f", frame, 433, *c.ft_reading())
    struct.pack_into("<6f", frame, 457, *c.surroundings.force(c.pose))
    frame[494] = int(c.limits.reduced) | int(c.limits.fence) << 1
    frame[495] = int(c.limits.reduced)
    struct.pack_into(">6h", frame, 496, *(int(max(-32768, min(32767, v))) for v in c.limits.boundary))
    struct.pack_into("<2f", frame, 508, c.limits.tcp_speed, c.limits.joint_speed)
    frame[572] = int(c.limits.fence)
    frame[578] = int(c.ft_enabled)


def encode(c: Controller, size: int) -> bytes:
    """One report frame of ``size`` (REAL_SIZE, NORMAL_SIZE or RICH_SIZE) from ``c`` now (the
    caller holds ``c.lock``)."""
    frame = _common(c)
    if size >= NORMAL_SIZE:
        _normal(c, frame)
    if size >= RICH_SIZE:
        _rich(c, frame)
    struct.pack_into(">I", frame, 0, size)
    return bytes(frame[:size])
