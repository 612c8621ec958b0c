"""The parts of xarm-python-sdk the executor uses, imported in one place, on first use.

The SDK makes a log folder in the user's home (``~/.UFACTORY/log/xarm/sdk``) when it is imported,
so importing this module does not import it: the first name read here does (``sdk.APIState``), on
the paths that talk to a controller or read its codes. A home where that folder cannot be made is
an EgrapError naming it, not a traceback. The version line the SDK prints on import is kept out
of the CLI's output (which tools may parse) and logged instead.
"""
from __future__ import annotations

import contextlib
import functools
import io
import logging
import socket
import time
from typing import Any

from engine.errors import EgrapError

NAMES = ("APIState", "ControllerError", "ControllerWarn", "XArmAPI")


@functools.cache
def _names() -> dict[str, Any]:
    """The SDK's names this module offers, imported quietly."""
    try:
        with contextlib.redirect_stdout(io.StringIO()) as banner:
            from xarm.core.config.x_code import ControllerError, ControllerWarn
            from xarm.wrapper import XArmAPI
            from xarm.x3.code import APIState
    except ImportError as exc:
        raise EgrapError(f"the xarm executor needs xarm-python-sdk, which does not import: {exc}") from None
    except OSError as exc:
        raise EgrapError(f"xarm-python-sdk cannot start: on import it makes its log folder under the home "
                         f"folder (~/.UFACTORY), and that failed: {exc.strerror}: {exc.filename}") from None
    logging.getLogger(__name__).debug("xarm-python-sdk: %s", banner.getvalue().strip())
    return dict(zip(NAMES, (APIState, ControllerError, ControllerWarn, XArmAPI), strict=True))


def report_age(controller: Any) -> float | None:
    """Seconds since the SDK last read a report from ``controller`` (an XArmAPI); None for a stand-in
    without report stream. The SDK keeps this time privately (``_arm._last_report_time`` in 1.18.4,
    which its own waits read), so a version without it reads as None too."""
    last = getattr(getattr(controller, "_arm", None), "_last_report_time", None)
    return None if not isinstance(last, float) else time.monotonic() - last


def first_report_read(controller: Any) -> bool | None:
    """Whether the SDK has read a whole report from ``controller`` (an XArmAPI) since it connected;
    None for a stand-in without report stream. Kept privately by the SDK as ``report_age``'s time
    is (``_arm._first_report_over`` in 1.18.4)."""
    over = getattr(getattr(controller, "_arm", None), "_first_report_over", None)
    return over if isinstance(over, bool) else None


def reported_error(controller: Any) -> int:
    """The error code in the controller's last report as the SDK keeps it (``error_code``; read
    from the report, nothing sent); 0 for none, or for a stand-in without it."""
    code = getattr(controller, "error_code", 0)
    return code if isinstance(code, int) else 0


def link_closed(controller: Any) -> bool:
    """Whether the controller has closed the SDK's command or report connection, as a look at
    their sockets shows at once (the SDK itself marks ``connected`` false only after six empty
    reads 0.1 s apart). The sockets are the SDK's private ``_arm._stream.com`` and
    ``_arm._stream_report.com`` (1.18.4). False for a stand-in without them."""
    arm = getattr(controller, "_arm", None)
    return any(_peek(stream) == b"" for stream in (getattr(arm, "_stream", None), getattr(arm, "_stream_report", None)))


def report_waiting(controller: Any) -> bool:
    """Whether a report from the controller has come and the SDK has not read it yet: bytes on its
    report socket, or a report its socket thread queued (``_arm._stream_report.rx_que``, 1.18.4)
    that its report thread has not taken. Then a silence is this process's own slowness (its
    threads held up), not the link's. False for a stand-in without them."""
    stream = getattr(getattr(controller, "_arm", None), "_stream_report", None)
    queued = getattr(stream, "rx_que", None)
    return bool(queued is not None and not queued.empty()) or bool(_peek(stream))


def _peek(stream: Any) -> bytes | None:
    """What waits unread on ``stream``'s socket (``com``): some bytes, ``b""`` where the other end
    closed it (or it failed), None where nothing waits or there is no socket to look at. The
    socket is peeked through a duplicate of its descriptor, which reads nothing from it; a socket
    not in timeout mode (whose descriptor a non-blocking peek would change) is not looked at."""
    sock = getattr(stream, "com", None)
    if not isinstance(sock, socket.socket) or sock.fileno() < 0 or not sock.gettimeout():
        return None
    try:
        with socket.fromfd(sock.fileno(), sock.family, sock.type) as peek:
            peek.setblocking(False)
            return peek.recv(1, socket.MSG_PEEK)
    except BlockingIOError:
        return None
    except OSError:
        return b""


def require() -> None:
    """Import the SDK now: an EgrapError if it cannot start (see the module docstring)."""
    _names()


def __getattr__(name: str) -> Any:
    """One of ``NAMES``, the SDK imported first (any other name imports nothing)."""
    if name not in NAMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return _names()[name]
