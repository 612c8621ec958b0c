"""``egrap view``: the runs of a folder, or one run, as a page in the browser (served on
127.0.0.1), or one run as a self-contained HTML file (``--export``)."""
from __future__ import annotations

from pathlib import Path

import typer

from engine.errors import UsageError

DEFAULT_PORT = 8765


def view(
    where: Path = typer.Argument(Path("runs"), help="A folder of run folders (default: runs, where egrap "
                                                    "teardown writes them) or one run folder."),
    port: int = typer.Option(DEFAULT_PORT, "--port", min=1, max=65535, help="The port on 127.0.0.1 to serve on."),
    export: Path | None = typer.Option(None, "--export", help="Write the run folder's page to this HTML file "
                                                              "(self-contained: its drawings inside) and exit."),
) -> None:
    """Look at runs in the browser: the list, a run's Gantt chart, parts, events, audit and report, live
    while a run goes on (its journal is followed)."""
    from engine.loop.journal import JOURNAL_NAME  # here, not at the top: egrap --help stays light

    if not where.is_dir():
        raise UsageError(f"{where}: no such folder (give a folder of run folders, or a run folder)")
    one_run = (where / JOURNAL_NAME).is_file()
    if export is not None:
        if not one_run:
            raise UsageError(f"--export writes one run's page: {where} is not a run folder (it has no {JOURNAL_NAME})")
        from egrap.output_paths import check_outputs
        from egrap.view.model import read_run
        from egrap.view.page import export_page
        from engine.atomic_file import write_text_atomic

        if export.resolve().is_relative_to(where.resolve()):
            raise UsageError(f"--export {export}: is inside the run folder, whose one writer is its teardown; "
                             "write the page somewhere else")
        check_outputs({"--export": export}, {"the run's journal": where / JOURNAL_NAME})
        write_text_atomic(export, export_page(read_run(where)))
        typer.echo(f"wrote {export}")
        return
    from egrap.view.server import serve

    runs_dir = where.parent if one_run else where
    page = f"http://127.0.0.1:{port}/" + (f"run/{where.name}" if one_run else "")
    typer.echo(f"egrap view: serving {runs_dir} on {page} (Ctrl-C stops)", err=True)
    serve(runs_dir, port)
