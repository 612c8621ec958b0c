"""A dry run's emulated controllers served from a process of their own, as a real cell's
controllers are a box of their own: the SDK's threads and the controllers' then never wait on each
other for one interpreter's lock (in one process, a controller's report thread held up by the
SDK's could miss its period, which the link monitor rightly calls a stall).

``EmulatorProcess()`` forks the server process: make it before the caller starts any thread (a
fork copies the calling thread alone). ``with process.serving(cell, scene) as the_cell:`` serves
``dry_run.dry_run_cell(cell, scene)``'s controllers there and gives the cell as the run sees it
(its controllers at the loopback addresses served); ``with process.opened(opener, *args) as
value:`` serves those of ``opener(*args)``, a context manager there that gives ``(value,
emulated)``; ``process.call(fn, *args)`` runs
``fn(emulated, *args)`` there (``emulated``: the ``EmulatedCell``) and returns its result, so what
is read off the emulators (their journals and wires) is read where they are. ``fn`` and its
arguments go through a pipe: module-level functions and picklable values (the read-only mappings
the cell and scene models hold go as the dicts they wrap). An exception there is an EgrapError
here, with its text (an EgrapError there, as it was). The process ignores SIGINT and SIGHUP,
which a terminal sends the whole process group: a run stopped that way still reaches its
controllers to stop the arms, as on a real cell; it ends when told, or when the pipe's other end
is gone. Where it may (root), it raises its own scheduling priority by ``PRIORITY_BOOST``: a real
cell's controllers have CPUs of their own, and on a busy machine a controller whose report comes
late is one the link monitor rightly calls stalled.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterator
from multiprocessing.connection import Connection
from multiprocessing.reduction import ForkingPickler
from types import MappingProxyType
from typing import Any

from engine.cell.model import Cell
from engine.errors import EgrapError
from engine.scene.model import Scene
from executors.xarm.dry_run import dry_run_cell
from executors.xarm.emulator import EmulatedCell

CLOSE_WITHIN = 5.0  # s the server process is given to end
PRIORITY_BOOST = 10  # nice levels the server process takes off its own, where it may
Opener = Callable[..., contextlib.AbstractContextManager[tuple[Any, EmulatedCell]]]


def _read_only(wrapped: dict[Any, Any]) -> MappingProxyType[Any, Any]:
    return MappingProxyType(wrapped)


def _mapping_proxy(proxy: MappingProxyType[Any, Any]) -> tuple[Callable[..., Any], tuple[dict[Any, Any]]]:
    return _read_only, (dict(proxy),)


ForkingPickler.register(MappingProxyType, _mapping_proxy)  # the pipe's pickler only


class EmulatorProcess:
    """The server process and the pipe to it (a context manager: closed on exit)."""

    def __init__(self) -> None:
        context = multiprocessing.get_context("fork")
        self._pipe, theirs = context.Pipe()
        self._process = context.Process(target=_serve, args=(theirs,), name="xarm-emulators", daemon=True)
        self._process.start()
        theirs.close()

    @contextlib.contextmanager
    def serving(self, cell: Cell, scene: Scene) -> Iterator[Cell]:
        """While inside: ``cell``'s controllers emulated in the server process, feeling ``scene``."""
        with self.opened(dry_run_cell, cell, scene) as the_cell:
            yield the_cell

    @contextlib.contextmanager
    def opened(self, opener: Opener, *args: Any) -> Iterator[Any]:
        """While inside: the controllers of ``opener(*args)`` served in the server process; gives
        the value it gives with them."""
        value = self._ask(("serve", opener, args))
        try:
            yield value
        finally:
            self._ask(("end",))

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(emulated, *args)`` run in the server process, on the controllers it serves now."""
        return self._ask(("call", fn, args))

    def close(self) -> None:
        """End the server process (its controllers stopped first)."""
        if self._process.is_alive():
            with contextlib.suppress(OSError):
                self._pipe.send(None)
            self._process.join(CLOSE_WITHIN)
        if self._process.is_alive():
            self._process.kill()
        self._pipe.close()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _ask(self, request: tuple[Any, ...]) -> Any:
        try:
            self._pipe.send(request)
            done, value = self._pipe.recv()
        except (EOFError, OSError) as exc:
            raise EgrapError(f"the emulated controllers' process ended (exit code {self._process.exitcode}): "
                             f"{exc or type(exc).__name__}") from None
        if done is False:
            raise EgrapError(f"the emulated controllers' process: {value}")
        if done is None:
            raise EgrapError(value)
        return value


def _serve(pipe: Connection) -> None:
    """The server process: one cell's controllers at a time, each request answered with
    ``(True, result)``, ``(None, an EgrapError's text)`` or ``(False, another error's text)``;
    None, or the caller gone, ends it."""
    for name in (signal.SIGINT, signal.SIGHUP):
        signal.signal(name, signal.SIG_IGN)
    with contextlib.suppress(PermissionError):  # not root: the caller's priority
        os.nice(-PRIORITY_BOOST)
    served = contextlib.ExitStack()
    emulated: EmulatedCell | None = None
    with served:
        while (request := _next_request(pipe)) is not None:
            try:
                if request[0] == "serve":
                    value, emulated = served.enter_context(request[1](*request[2]))
                    pipe.send((True, value))
                elif request[0] == "end":
                    served.close()
                    emulated = None
                    pipe.send((True, None))
                elif emulated is None:
                    pipe.send((False, "no controllers are served: call within serving() or opened()"))
                else:
                    pipe.send((True, request[1](emulated, *request[2])))
            except EgrapError as exc:  # said as it is: the caller's to handle
                pipe.send((None, str(exc)))
            except Exception as exc:  # the caller's to handle: its text goes back through the pipe
                pipe.send((False, f"{type(exc).__name__}: {exc}"))


def _next_request(pipe: Connection) -> Any:
    """The next request, or None where the caller's end of the pipe is gone."""
    try:
        return pipe.recv()
    except (EOFError, OSError):
        return None
