"""One emulated controller on the network: the command port, the report ports, the clock, and
the link faults, each in a bounded background thread.

``ControllerEmulator(host)`` listens on ``host`` at the SDK's fixed ports (502; 30001, 30002,
30003) unless told other ones (port 0: chosen by the OS, read back from ``ports``). Reports go
out at ``REPORT_PERIODS``. Link faults act on the sockets: a dropped link closes every
connection and refuses new ones until restored; a stalled link keeps them open but neither
answers nor reports; a slow link delays every reply and report. Controller faults (an error or
warning code, a pause, a collision) may be given a delay, counted on the emulator's clock.

What the emulator received is in ``journal``; what it put on the wire, in ``wire``: every reply
and report sent, with the error and the state it told the SDK, and every report a link fault
held back at the moment it was due (``report withheld``: a stalled link; ``report delayed``: a
slow one). Both are timed on the emulator's clock, ``time.monotonic`` (a send, just before it
went out; ``wire`` is in the order its entries were written, which two threads may swap).
"""
from __future__ import annotations

import contextlib
import logging
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

from executors.xarm.emulator.commands import Context, answer, name_of
from executors.xarm.emulator.controller import EMERGENCY_STOP_ERROR, PAUSED, ArmModel, Controller
from executors.xarm.emulator.protocol import FEEDBACK_REGISTER, HEADER, Status, split_requests
from executors.xarm.emulator.report import NORMAL_SIZE, REAL_SIZE, RICH_SIZE, encode

log = logging.getLogger(__name__)
TICK = 0.005          # s between two steps of the controller's clock
POLL = 0.1            # s a blocked socket call waits before looking at the stop flag
REPORT_PERIODS = {NORMAL_SIZE: 0.2, RICH_SIZE: 0.2, REAL_SIZE: 0.01}
GET_STATE = 13  # the register whose reply carries the state


@dataclass(frozen=True)
class Ports:
    command: int = 502
    normal: int = 30001
    rich: int = 30002
    real: int = 30003

    def reports(self) -> dict[int, int]:
        """Report port -> frame size."""
        return {self.normal: NORMAL_SIZE, self.rich: RICH_SIZE, self.real: REAL_SIZE}


SDK_PORTS = Ports()
ANY_PORTS = Ports(0, 0, 0, 0)


@dataclass(frozen=True)
class Entry:
    """Something the emulator saw, on its clock (``time.monotonic``): a command received (the
    SDK's name for it, and its parameter bytes) or a fault injected (``fault: ...``)."""

    time: float
    what: str
    params: bytes = b""


@dataclass(frozen=True)
class Received:
    """What one emulated controller was sent, read off it (picklable: it crosses a process's
    pipe): its ``journal``, the ``unknown_registers`` it was sent and its ``state`` when read."""

    journal: tuple[Entry, ...]
    unknown_registers: frozenset[int]
    state: int

    def sent(self, what: str) -> list[Entry]:
        """The journal's entries for ``what`` (a command's name, or ``fault: ...``)."""
        return [entry for entry in self.journal if entry.what == what]


@dataclass(frozen=True)
class Outgoing:
    """Something the emulator put on the wire, or held back, at ``time`` (``time.monotonic``):
    ``reply`` (``error``: its status flag says the controller has an error; ``state``: the one
    a ``get_state`` reply carries, else None), ``report``
    (the error code and the state it carries), ``report withheld`` (a stalled link: due, not
    sent) or ``report delayed`` (a slow link: due now, sent after the delay)."""

    time: float
    what: str
    error: int = 0
    state: int | None = None


@dataclass
class Link:
    """The state of the emulated network link."""

    dropped: bool = False
    stalled: bool = False
    delay: float = 0.0
    clients: list[socket.socket] = field(default_factory=list)


class ControllerEmulator:
    """An emulated xArm control box at ``host``: start(), the fault API, stop()."""

    def __init__(self, host: str = "127.0.0.1", model: ArmModel | None = None, ports: Ports = SDK_PORTS,
                 name: str = "arm", time_scale: float = 1.0):
        self.host, self.name, self.ports, self.time_scale = host, name, ports, time_scale
        self.controller = Controller(model or ArmModel())
        self.link = Link()
        self.unknown_registers: set[int] = set()
        self.journal: list[Entry] = []
        self.wire: list[Outgoing] = []
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[socket.socket] = []

    # -- life ------------------------------------------------------------------------------------
    def start(self) -> ControllerEmulator:
        """Bind every port and start serving (raises OSError if a port cannot be bound)."""
        self._listen()
        self._spawn(self._clock, "clock")
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Close every socket and end every thread (each within ``timeout``)."""
        self._stop.set()
        self._drop_clients()
        self._close_listeners()
        for thread in self._threads:
            thread.join(timeout)
        self._threads = []

    def __enter__(self) -> ControllerEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- faults ----------------------------------------------------------------------------------
    def inject_error(self, code: int, after: float = 0.0) -> None:
        """Controller error ``code`` (the SDK's tables) ``after`` seconds from now."""
        self._later(after, f"error C{code}", lambda: self.controller.fault(code))

    def inject_warning(self, code: int, after: float = 0.0) -> None:
        self._later(after, f"warning W{code}", lambda: setattr(self.controller, "warning", code))

    def inject_pause(self, after: float = 0.0) -> None:
        """The arm pauses (state 3) as if its pause input were pressed."""
        self._later(after, "pause", lambda: self.controller.set_state(PAUSED))

    def inject_collision(self, after: float = 0.0) -> None:
        self._later(after, "collision", self.controller.collide)

    def press_emergency_stop(self) -> None:
        """The control box's emergency stop button pressed and held: error C1, which clean_error
        does not clear (the button stays in for the rest of the emulator's life)."""
        def press() -> None:
            self.controller.estop_pressed = True
            self.controller.fault(EMERGENCY_STOP_ERROR)
        self._later(0.0, "emergency stop button held", press)

    def set_input(self, bus: str, line: int, value: int, after: float = 0.0) -> None:
        """Digital input ``line`` of ``bus`` (``tool`` or ``controller``) reads ``value`` from
        ``after`` seconds on (a driver's alarm, say)."""
        self._later(after, f"{bus} input {line} = {value}",
                    lambda: self.controller.tooling.inputs.__setitem__((bus, line), value))

    def drop_link(self, after: float = 0.0) -> None:
        self._later(after, "dropped link", self._drop)

    def stall_link(self, after: float = 0.0) -> None:
        self._later(after, "stalled link", lambda: setattr(self.link, "stalled", True))

    def slow_link(self, delay: float, after: float = 0.0) -> None:
        self._later(after, f"slow link ({delay:g} s)", lambda: setattr(self.link, "delay", delay))

    def restore_link(self) -> None:
        """End every link fault: after a drop, the ports listen again (the same ports)."""
        with self.controller.lock:
            was_dropped = self.link.dropped
            self.link.dropped, self.link.stalled, self.link.delay = False, False, 0.0
            if was_dropped:
                self._listen()

    def sent(self, what: str) -> list[Entry]:
        """The journal's entries for ``what`` (a command's name, or ``fault: ...``)."""
        return self.received().sent(what)

    def received(self) -> Received:
        """What this controller was sent until now."""
        with self.controller.lock:
            return Received(tuple(self.journal), frozenset(self.unknown_registers), self.controller.state)

    def _later(self, after: float, what: str, action: Callable[[], None]) -> None:
        def fire() -> None:
            self.journal.append(Entry(time.monotonic(), f"fault: {what}"))
            action()

        with self.controller.lock:
            if after <= 0:
                fire()
            else:
                self.controller.at(time.monotonic() + after, fire)

    def _drop(self) -> None:
        """Close every connection and stop listening: the SDK's connect is refused at once."""
        self.link.dropped = True
        self._drop_clients()
        self._close_listeners()

    # -- threads ---------------------------------------------------------------------------------
    def _spawn(self, target: Callable[[], None], role: str) -> None:
        thread = threading.Thread(target=target, name=f"xarm-emulator-{self.name}-{role}", daemon=True)
        self._threads.append(thread)
        thread.start()

    def _listen(self) -> None:
        listeners: list[socket.socket] = []
        try:
            for port in (self.ports.command, self.ports.normal, self.ports.rich, self.ports.real):
                listeners.append(socket.create_server((self.host, port)))
                listeners[-1].settimeout(POLL)
        except OSError:
            for listener in listeners:
                listener.close()
            raise
        self._listeners = listeners
        self.ports = Ports(*(listener.getsockname()[1] for listener in listeners))
        serving = [self._serve_commands] + [partial(self._serve_reports, size=size)
                                            for size in (NORMAL_SIZE, RICH_SIZE, REAL_SIZE)]
        for listener, serve in zip(listeners, serving, strict=True):
            self._spawn(partial(self._accept, listener, serve), f"port-{listener.getsockname()[1]}")

    def _clock(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(TICK):
            now = time.monotonic()
            with self.controller.lock:
                self.controller.advance(now, (now - last) * self.time_scale)
            last = now

    def _accept(self, listener: socket.socket, serve: Callable[[socket.socket], None]) -> None:
        while not self._stop.is_set():
            try:
                client, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if self.link.dropped:
                client.close()
                continue
            client.settimeout(POLL)
            self.link.clients.append(client)
            self._spawn(partial(self._guarded, client, serve), "client")

    def _guarded(self, client: socket.socket, serve: Callable[[socket.socket], None]) -> None:
        try:
            serve(client)
        except OSError as exc:
            log.debug("%s: a connection ended: %s", self.name, exc)
        finally:
            client.close()
            with contextlib.suppress(ValueError):
                self.link.clients.remove(client)

    def _serve_commands(self, client: socket.socket) -> None:
        buffer = b""
        write_lock = threading.Lock()

        def send(data: bytes) -> None:
            if not self.link.stalled and not self.link.dropped:
                with write_lock:
                    sent = time.monotonic()  # taken before the send: the SDK may act on it before this thread runs on
                    client.sendall(data)
                    register = data[HEADER.size]
                    if register != FEEDBACK_REGISTER:
                        state = data[HEADER.size + 2] if register == GET_STATE and len(data) > HEADER.size + 2 else None
                        error = int(bool(data[HEADER.size + 1] & Status.ERROR))
                        self.wire.append(Outgoing(sent, "reply", error, state))

        while not self._stop.is_set() and not self.link.dropped:
            try:
                data = client.recv(4096)
            except TimeoutError:
                continue
            if not data:
                return
            if self.link.stalled:
                continue
            requests, buffer = split_requests(buffer + data)
            for request in requests:
                self.journal.append(Entry(time.monotonic(), name_of(request.register), request.params))
                with self.controller.lock:
                    reply = answer(self.controller, request, Context(send),
                                   self.unknown_registers)
                if self.link.delay:
                    time.sleep(self.link.delay)
                send(reply)

    def _serve_reports(self, client: socket.socket, size: int) -> None:
        period = REPORT_PERIODS[size]
        while not self._stop.wait(period) and not self.link.dropped:
            if self.link.stalled:
                self.wire.append(Outgoing(time.monotonic(), "report withheld"))
                continue
            if self.link.delay:
                self.wire.append(Outgoing(time.monotonic(), "report delayed"))
                if self._stop.wait(self.link.delay):
                    return
            with self.controller.lock:
                frame = encode(self.controller, size)
                error, state = self.controller.error, self.controller.state
            sent = time.monotonic()
            client.sendall(frame)
            self.wire.append(Outgoing(sent, "report", error, state))

    def _drop_clients(self) -> None:
        for client in list(self.link.clients):
            with contextlib.suppress(OSError):
                client.shutdown(socket.SHUT_RDWR)
        self.link.clients = []

    def _close_listeners(self) -> None:
        """Stop listening at once (a shutdown also wakes a thread waiting in accept)."""
        for listener in self._listeners:
            with contextlib.suppress(OSError):
                listener.shutdown(socket.SHUT_RDWR)
            listener.close()
        self._listeners = []
