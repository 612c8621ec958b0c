"""The page's server: a Starlette app on uvicorn, bound to 127.0.0.1. ``/`` lists the runs of the
folder it serves, ``/run/NAME`` is a run's page, ``/run/NAME/body`` its body as it is now, and
``/run/NAME/events`` a server-sent event stream that says when the run's journal has grown (a run
in another process, or resumed, is followed the same way: only its journal is read)."""
from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, Response, StreamingResponse
from starlette.routing import Route

from egrap.view.model import list_runs, read_run
from egrap.view.page import run_body, run_page, runs_page
from engine.errors import EgrapError
from engine.loop.journal import JOURNAL_NAME

POLL_S = 0.1  # how often a live page's journal is looked at


def view_app(runs_dir: Path) -> Starlette:
    """The app serving the run folders directly under ``runs_dir``."""

    def folder_of(request: Request) -> Path:
        name = str(request.path_params["name"])
        folder = runs_dir / name
        if "/" in name or name in (".", "..") or not (folder / JOURNAL_NAME).is_file():
            raise _NotARun(name)
        return folder

    async def runs(request: Request) -> Response:
        found, unread = list_runs(runs_dir)
        return HTMLResponse(runs_page(found, unread, str(runs_dir)))

    async def run(request: Request) -> Response:
        return HTMLResponse(run_page(read_run(folder_of(request)), live=True))

    async def body(request: Request) -> Response:
        return HTMLResponse(run_body(read_run(folder_of(request))))

    async def events(request: Request) -> Response:
        journal = folder_of(request) / JOURNAL_NAME

        async def changes() -> AsyncIterator[str]:
            size = journal.stat().st_size
            while not await request.is_disconnected():
                await asyncio.sleep(POLL_S)
                now = journal.stat().st_size
                if now != size:
                    size = now
                    yield f"data: {size}\n\n"

        return StreamingResponse(changes(), media_type="text/event-stream")

    async def refused(request: Request, exc: Exception) -> Response:
        return HTMLResponse(f"<p>{exc}</p>", status_code=404 if isinstance(exc, _NotARun) else 500)

    routes = [Route("/", runs), Route("/run/{name}", run), Route("/run/{name}/body", body),
              Route("/run/{name}/events", events)]
    return Starlette(routes=routes, exception_handlers={_NotARun: refused, EgrapError: refused})


class _NotARun(EgrapError):
    def __init__(self, name: str):
        super().__init__(f"no run folder '{name}' here")


def serve(runs_dir: Path, port: int) -> None:
    """Serve ``runs_dir`` on 127.0.0.1:``port`` until Ctrl-C."""
    import uvicorn

    uvicorn.run(view_app(runs_dir), host="127.0.0.1", port=port, log_level="warning")


@contextmanager
def serving(runs_dir: Path) -> Iterator[int]:
    """``runs_dir`` served as ``egrap view`` serves it, on a free port of 127.0.0.1, from a thread
    of this process while the block runs (the benchmark's and the tests' page); yields the port."""
    import uvicorn

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    server = uvicorn.Server(uvicorn.Config(view_app(runs_dir), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise EgrapError(f"egrap view: the server on 127.0.0.1:{port} did not start")
        time.sleep(0.02)
    try:
        yield port
    finally:
        server.should_exit = True
        thread.join(10)
