"""The command port's framing, as the SDK's ``UxbusCmdTcp`` speaks it (learnt from its source).

A request is ``transaction id (u16) | protocol (u16) | length (u16) | register (u8) | params``,
big-endian, where length counts the register and the params. A reply repeats the transaction
id, the protocol and the register, then a status byte and the data. The status byte's flags
tell the SDK what it turns into codes: an uncleared error, an uncleared warning, an arm not
ready to move, an invalid command. A feedback frame (register 0xFF) tells the SDK that a queued
command it waits for was reached or finished. Floats travel little-endian, integers big-endian,
except the int32 lists (the TCP boundary), which are little-endian.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

HEADER = struct.Struct(">HHH")
FEEDBACK_REGISTER = 0xFF


class Status(IntFlag):
    """The flags of a reply's status byte."""

    OK = 0
    INVALID = 0x08
    NOT_READY = 0x10
    WARNING = 0x20
    ERROR = 0x40


class FeedbackKind(IntEnum):
    """When the controller reports on a queued command (the SDK's feedback types)."""

    STARTED = 1
    FINISHED = 2
    TRIGGERED = 4


@dataclass(frozen=True)
class Request:
    transaction: int
    protocol: int
    register: int
    params: bytes

    def floats(self, count: int, offset: int = 0) -> list[float]:
        return list(struct.unpack_from(f"<{count}f", self.params, offset))

    def byte(self, index: int, default: int = 0) -> int:
        return self.params[index] if len(self.params) > index else default


def split_requests(buffer: bytes) -> tuple[list[Request], bytes]:
    """The whole requests at the start of ``buffer``, and what is left of it."""
    requests = []
    while len(buffer) >= HEADER.size:
        transaction, protocol, length = HEADER.unpack_from(buffer)
        end = HEADER.size + length
        if len(buffer) < end or length == 0:
            break
        requests.append(Request(transaction, protocol, buffer[HEADER.size], bytes(buffer[HEADER.size + 1:end])))
        buffer = buffer[end:]
    return requests, buffer


def reply(request: Request, status: Status, data: bytes = b"") -> bytes:
    """The reply to ``request``."""
    return HEADER.pack(request.transaction, request.protocol, len(data) + 2) + bytes([request.register, status]) + data


def feedback(request: Request, kind: FeedbackKind, code: int = 0) -> bytes:
    """The feedback frame for the queued ``request``: the SDK reads its kind (byte 8) and its
    code (byte 12: 0 success, 1 failure, 2 discarded); the other bytes are the emulator's own."""
    body = bytes([FEEDBACK_REGISTER, 0, kind, request.register, 0, 0, code])
    return HEADER.pack(request.transaction, request.protocol, len(body)) + body


def floats(*values: float) -> bytes:
    return struct.pack(f"<{len(values)}f", *values)


def u16(*values: int) -> bytes:
    return struct.pack(f">{len(values)}H", *values)


def i32_big(value: int) -> bytes:
    return struct.pack(">i", value)
