"""The page's server: a Starlette app on uvicorn, bound to 127.0.0.1. ``/`` lists the runs of the
folder it serves, ``/run/NAME`` is a run's page, ``/run/NAME/body`` its body as it is now, and
``/run/NAME/frames/FILE`` a camera frame the run kept, ``/run/NAME/events`` a server-sent event
stream that says when the run's journal has grown (a run in another process, or resumed, is
followed the same way: only its journal is read), and ``/compare?run=A&run=B...`` those runs side
by side."""
from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from html import escape
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, Response, StreamingResponse
from starlette.routing import Route

from egrap.view.compare import NO_RUNS_PICKED, compare_page
from egrap.view.frames import NoSuchFrame, frame_file
from egrap.view.model import NoSuchRuns, list_runs, read_run, run_folders
from egrap.view.page import run_body, run_page, runs_page
from engine.errors import EgrapError
from engine.loop.journal import JOURNAL_NAME

POLL_S = 0.1  # how often a live page's journal is looked at


def view_app(runs_dir: Path) -> Starlette:
    """The app serving the run folders directly under ``runs_dir``."""

    def folder_of(request: Request) -> Path:
        return run_folders(runs_dir, [str(request.path_params["name"])])[0]

    async def runs(request: Request) -> Response:
        found, unread = list_runs(runs_dir)
        return HTMLResponse(runs_page(found, unread, str(runs_dir)))

    async def run(request: Request) -> Response:
        return HTMLResponse(run_page(read_run(folder_of(request)), live=True))

    async def body(request: Request) -> Response:
        return HTMLResponse(run_body(read_run(folder_of(request))))

    async def frame(request: Request) -> Response:
        return FileResponse(frame_file(folder_of(request), str(request.path_params["file"])), media_type="image/jpeg")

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

    async def compared(request: Request) -> Response:
        names = list(dict.fromkeys(request.query_params.getlist("run")))
        if not names:
            return HTMLResponse(f"<p>{escape(NO_RUNS_PICKED)}</p><p><a href='/'>the runs</a></p>", status_code=400)
        return HTMLResponse(compare_page([read_run(folder) for folder in run_folders(runs_dir, names)], links=True))

    async def refused(request: Request, exc: Exception) -> Response:
        return HTMLResponse(f"<p>{escape(str(exc))}</p><p><a href='/'>the runs</a></p>",
                            status_code=404 if isinstance(exc, NoSuchRuns | NoSuchFrame) else 500)

    routes = [Route("/", runs), Route("/run/{name}", run), Route("/run/{name}/body", body),
              Route("/run/{name}/events", events), Route("/run/{name}/frames/{file}", frame),
              Route("/compare", compared)]
    return Starlette(routes=routes, exception_handlers={EgrapError: refused})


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
