"""``egrap view``: the runs of a folder, or one run, or several side by side (``--run``), as a page
in the browser (served on 127.0.0.1), or one run or a comparison as a self-contained HTML file
(``--export``)."""
from __future__ import annotations

from pathlib import Path
from urllib.parse import quote

import typer

from engine.errors import UsageError

DEFAULT_PORT = 8765


def view(
    where: Path = typer.Argument(Path("runs"), help="A folder of run folders (default: runs, where egrap "
                                                    "teardown writes them) or one run folder."),
    port: int = typer.Option(DEFAULT_PORT, "--port", min=1, max=65535, help="The port on 127.0.0.1 to serve on."),
    export: Path | None = typer.Option(None, "--export", help="Write the run folder's page (or with --run, the "
                                                              "comparison) to this HTML file (self-contained: its "
                                                              "drawings inside) and exit."),
    runs: list[str] | None = typer.Option(None, "--run", help="A run folder of the folder given to compare, by "
                                                              "name (give --run once a run): serves, or with "
                                                              "--export writes, those runs side by side."),
) -> None:
    """Look at runs in the browser: the list, a run's Gantt chart, parts, events, audit and report, live
    while a run goes on (its journal is followed), and several runs side by side."""
    from engine.loop.journal import JOURNAL_NAME  # here, not at the top: egrap --help stays light

    if not where.is_dir():
        raise UsageError(f"{where}: no such folder (give a folder of run folders, or a run folder)")
    one_run = (where / JOURNAL_NAME).is_file()
    if runs and one_run:
        raise UsageError(f"--run names runs of a folder of run folders: {where} is a run folder; give the folder "
                         f"it is in ({where.resolve().parent})")
    folders = _run_folders(where, list(dict.fromkeys(runs))) if runs else []
    if export is not None:
        if not one_run and not folders:
            raise UsageError(f"--export writes one run's page: {where} is not a run folder (it has no {JOURNAL_NAME}); "
                             "give a run folder, or --run NAME for each run of it to compare")
        _export(export, folders or [where], compare=bool(folders))
        return
    from egrap.view.server import serve

    runs_dir = where.parent if one_run else where
    query = "&".join(f"run={quote(folder.name)}" for folder in folders)
    page = f"http://127.0.0.1:{port}/" + (f"run/{quote(where.name)}" if one_run else f"compare?{query}" if query
                                          else "")
    typer.echo(f"egrap view: serving {runs_dir} on {page} (Ctrl-C stops)", err=True)
    serve(runs_dir, port)


def _run_folders(runs_dir: Path, names: list[str]) -> list[Path]:
    """The run folders ``names`` name in ``runs_dir``; a usage error naming those that are none."""
    from egrap.view.model import NoSuchRuns, run_folders

    try:
        return run_folders(runs_dir, names)
    except NoSuchRuns as exc:
        raise UsageError(f"--run: {exc}") from None


def _export(export: Path, folders: list[Path], compare: bool) -> None:
    """Write the page of the run in ``folders`` (``compare``: of those runs side by side) to ``export``,
    never into a run folder (whose one writer is its teardown) nor over a journal."""
    from egrap.output_paths import check_outputs
    from egrap.view.model import read_run
    from egrap.view.page import export_page
    from engine.atomic_file import write_text_atomic
    from engine.loop.journal import JOURNAL_NAME

    for folder in folders:
        if export.resolve().is_relative_to(folder.resolve()):
            raise UsageError(f"--export {export}: is inside the run folder, whose one writer is its teardown "
                             f"({folder}); write the page somewhere else")
    check_outputs({"--export": export}, {f"{folder.name}'s journal": folder / JOURNAL_NAME for folder in folders})
    if compare:
        from egrap.view.compare import compare_page

        page = compare_page([read_run(folder) for folder in folders], links=False)
    else:
        page = export_page(read_run(folders[0]))
    write_text_atomic(export, page)
    typer.echo(f"wrote {export}")
