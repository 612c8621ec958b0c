"""SIGTERM and SIGHUP take the Ctrl-C path: while ``stop_on_signals`` is active, either raises
``StopSignal`` (a KeyboardInterrupt) in the main thread, so a supervisor's stop or a closed terminal
stops the arms and keeps the record exactly as Ctrl-C does. A second signal while that path runs is
ignored, so the stop and the record it writes are not cut short."""
from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


class StopSignal(KeyboardInterrupt):
    """A stop asked for by a signal other than SIGINT; ``name`` is the signal's (``SIGTERM``)."""

    def __init__(self, signum: int):
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turn SIGTERM and SIGHUP into ``StopSignal`` until the block ends (the earlier handlers are put
    back); one the process ignores (SIGHUP under ``nohup``) stays ignored, and outside the main
    thread, where Python delivers no signals, it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, _frame: FrameType | None) -> None:
        for each in STOP_SIGNALS:
            signal.signal(each, signal.SIG_IGN)
        raise StopSignal(signum)

    earlier = {each: signal.signal(each, stop) for each in STOP_SIGNALS
               if signal.getsignal(each) is not signal.SIG_IGN}  # nohup's ignored SIGHUP stays ignored
    try:
        yield
    finally:
        for each, handler in earlier.items():
            signal.signal(each, handler)
