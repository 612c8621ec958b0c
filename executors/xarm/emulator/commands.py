"""The command port's registers: each request decoded and applied to the controller.

Register numbers and parameter layouts are those the SDK's ``UxbusCmd`` sends (learnt from its
source). A handler answers the reply's data; the status byte comes from the controller's state
after the command. Registers the emulator does not know are answered as invalid (the SDK's
code 10) and recorded, so a call it does not model shows up instead of passing silently.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from executors.xarm.emulator.controller import PAUSED, Controller, FeedbackSink, Task
from executors.xarm.emulator.protocol import Request, Status, floats, i32_big, reply, u16
from executors.xarm.emulator.tooling import (
    TOOL_DIGITAL_IN,
    TOOL_DIGITAL_IN_2,
    TOOL_DIGITAL_OUT,
    TOOL_OUTPUT_STATES,
)

SERIAL, BOX_SERIAL = "XS1300EMU0001", "AC1300EMU0001"


@dataclass
class Context:
    sink: FeedbackSink


class Refused(Exception):
    """The controller does not take this request (the reply says invalid)."""


Handler = Callable[[Controller, Request, Context], bytes]


def _version(c: Controller, r: Request, ctx: Context) -> bytes:
    m = c.model
    return f"{m.axis},{m.arm_type},{SERIAL},{BOX_SERIAL},v{m.firmware}".encode().ljust(40, b"\0")


def _serial(c: Controller, r: Request, ctx: Context) -> bytes:
    return f"{SERIAL}\0{BOX_SERIAL}\0".encode().ljust(40, b"\0")


def _done(effect: Callable[[Controller, Request], object]) -> Handler:
    """A handler that applies ``effect`` and answers no data."""
    def handle(c: Controller, r: Request, ctx: Context) -> bytes:
        effect(c, r)
        return b""
    return handle


def _queued(build: Callable[[Controller, Request, Context], Task], answer: bytes = b"") -> Handler:
    """A handler that queues the task ``build`` makes, refused while the arm may not take it."""
    def handle(c: Controller, r: Request, ctx: Context) -> bytes:
        c.enqueue(build(c, r, ctx))
        return answer
    return handle


def _task(c: Controller, r: Request, ctx: Context, **what: object) -> Task:
    return Task(r, c.feedback_type, ctx.sink, **what)  # type: ignore[arg-type]


def _line(c: Controller, r: Request, ctx: Context) -> Task:
    values = r.floats(9)
    planned = c.planned_pose()
    target = tuple(v if math.isfinite(v) else planned[i] for i, v in enumerate(values[:6]))
    return _task(c, r, ctx, linear=(target, values[6], values[7]))


def _joint(c: Controller, r: Request, ctx: Context) -> Task:
    values = r.floats(10)
    return _task(c, r, ctx, joints=(tuple(values[:7]), values[7], values[8]))


def _pause(c: Controller, r: Request, ctx: Context) -> Task:
    return _task(c, r, ctx, seconds=max(0.0, r.floats(1)[0]))


def _payload(c: Controller, r: Request, ctx: Context) -> Task:
    load = tuple(r.floats(4))
    return _task(c, r, ctx, action=lambda: setattr(c, "tcp_load", load))


def _check(c: Controller, r: Request, ctx: Context) -> Task:
    return _task(c, r, ctx)


def _gpio(c: Controller, r: Request, ctx: Context, write: Callable[[], None], sync_at: int) -> bytes:
    """Apply a GPIO write: at once, or, when sent with ``sync`` (or with no sync byte, as before
    firmware 2.4.101) while the queue holds work or the arm is paused, after what is queued."""
    if r.byte(sync_at, 1) and (c.queue or c.state == PAUSED):
        c.enqueue(_task(c, r, ctx, action=write))
    else:
        write()
    return b""


def _tool_write(c: Controller, r: Request, ctx: Context) -> bytes:
    address = struct.unpack_from(">H", r.params, 1)[0]
    if address != TOOL_DIGITAL_OUT:
        raise Refused(f"tool register 0x{address:04X}")
    word = int(r.floats(1, 3)[0])
    return _gpio(c, r, ctx, lambda: c.write_tool(word), 7)


def _tool_read(c: Controller, r: Request, ctx: Context) -> bytes:
    address = struct.unpack_from(">H", r.params, 1)[0]
    held = c.cup_holds()
    words = {TOOL_DIGITAL_IN: lambda: c.tooling.tool_inputs_word(c.clock, held),
             TOOL_DIGITAL_IN_2: lambda: c.tooling.tool_input(2, c.clock, held),
             TOOL_OUTPUT_STATES: c.tooling.tool_outputs_word}
    if address not in words:
        raise Refused(f"tool register 0x{address:04X}")
    return i32_big(words[address]())


def _controller_write(c: Controller, r: Request, ctx: Context) -> bytes:
    count = len(r.params) // 2
    words = list(struct.unpack_from(f">{count}H", r.params))
    return _gpio(c, r, ctx, lambda: c.tooling.write_controller(words), 2 * count)


def _boundary(c: Controller, r: Request) -> None:
    c.limits.boundary = tuple(float(v) for v in struct.unpack_from("<6i", r.params))


def _sensitivity(c: Controller, r: Request) -> None:
    if r.byte(0) > 5:
        raise Refused(f"collision sensitivity {r.byte(0)}")
    c.collision_sensitivity = r.byte(0)


def _ft_zero(c: Controller, r: Request) -> None:
    c.force_zero = c.surroundings.force(c.pose)


class Command(NamedTuple):
    name: str  # the SDK's name for the call that sends it
    handle: Handler


COMMANDS: dict[int, Command] = {register: Command(name, handle) for register, name, handle in [
    (1, "get_version", _version),
    (2, "get_robot_sn", _serial),
    (11, "motion_enable", _done(lambda c, r: c.enable(bool(r.byte(1))))),
    (12, "set_state", _done(lambda c, r: c.set_state(r.byte(0)))),
    (13, "get_state", lambda c, r, ctx: bytes([c.state])),
    (14, "get_cmdnum", lambda c, r, ctx: u16(len(c.queue))),
    (15, "get_err_warn_code", lambda c, r, ctx: bytes([c.error, c.warning])),
    (16, "clean_error", _done(lambda c, r: c.clean_error())),
    (17, "clean_warn", _done(lambda c, r: setattr(c, "warning", 0))),
    (19, "set_mode", _done(lambda c, r: setattr(c, "mode", r.byte(0)))),
    (21, "set_position", _queued(_line, bytes(3))),
    (23, "set_servo_angle", _queued(_joint)),
    (26, "set_pause_time", _queued(_pause)),
    (35, "set_tcp_offset", _done(lambda c, r: setattr(c, "tcp_offset", tuple(r.floats(6))))),
    (36, "set_tcp_load", _queued(_payload)),
    (37, "set_collision_sensitivity", _done(_sensitivity)),
    (38, "set_teach_sensitivity", _done(lambda c, r: setattr(c, "teach_sensitivity", r.byte(0)))),
    (41, "get_position", lambda c, r, ctx: floats(*c.pose)),
    (42, "get_servo_angle", lambda c, r, ctx: floats(*c.joints)),
    (47, "set_reduced_max_tcp_speed", _done(lambda c, r: setattr(c.limits, "tcp_speed", r.floats(1)[0]))),
    (48, "set_reduced_max_joint_speed", _done(lambda c, r: setattr(c.limits, "joint_speed", r.floats(1)[0]))),
    (49, "get_reduced_mode", lambda c, r, ctx: bytes([int(c.limits.reduced)])),
    (50, "set_reduced_mode", _done(lambda c, r: setattr(c.limits, "reduced", bool(r.byte(0))))),
    (52, "set_reduced_tcp_boundary", _done(_boundary)),
    (59, "set_fence_mode", _done(lambda c, r: setattr(c.limits, "fence", bool(r.byte(0))))),
    (79, "set_simulation_robot", _done(lambda c, r: setattr(c, "simulation", bool(r.byte(0))))),
    (127, "set_tgpio_digital", _tool_write),
    (128, "get_tgpio_digital", _tool_read),
    (131, "get_cgpio_digital", lambda c, r, ctx: u16(c.tooling.controller_inputs_word())),
    (134, "set_cgpio_digital", _controller_write),
    (200, "get_ft_sensor_data", lambda c, r, ctx: floats(*c.ft_reading())),
    (201, "set_ft_sensor_enable", _done(lambda c, r: setattr(c, "ft_enabled", bool(r.byte(0))))),
    (206, "set_ft_sensor_zero", _done(_ft_zero)),
    (253, "wait_all_task_finish", _queued(_check)),
    (254, "set_feedback_type", _done(lambda c, r: setattr(c, "feedback_type", r.byte(0)))),
]}


def name_of(register: int) -> str:
    return COMMANDS[register].name if register in COMMANDS else f"register {register}"


def answer(c: Controller, request: Request, ctx: Context, unknown: set[int]) -> bytes:
    """The reply to ``request``, after applying it to ``c`` (the caller holds ``c.lock``)."""
    command = COMMANDS.get(request.register)
    if command is None:
        unknown.add(request.register)
        return reply(request, c.status() | Status.INVALID)
    try:
        data = command.handle(c, request, ctx)
    except Refused as refused:
        c.log.append(f"refused register {request.register}: {refused}")
        return reply(request, c.status() | Status.INVALID)
    return reply(request, c.status(), data)
