"""The ``egrap`` command line."""
from __future__ import annotations

import logging
import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from engine.errors import EgrapError, InvalidInputError, UsageError
from engine.pack_loader import display_path, locate_pack, validate_pack_file
from egrap.problem_report import render

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_UNEXPECTED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="eGRAP: graph-based adaptive planning for dual-arm robotic disassembly.")
log = logging.getLogger("egrap")


@app.callback()
def _root() -> None:
    """eGRAP: graph-based adaptive planning for dual-arm robotic disassembly."""


class Format(str, Enum):
    text = "text"
    json = "json"


def _fail_usage(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_USAGE)


@app.command()
def validate(
    pack: str = typer.Argument(..., help="A pack folder, a pack.yaml, or the name of a bundled pack."),
    format: Format = typer.Option(Format.text, "--format", help="text for people, json for tools."),
) -> None:
    """Check a device pack: its shape against the schema, then its meaning."""
    try:
        file = locate_pack(pack)
    except UsageError as exc:
        _fail_usage(str(exc))
    report = validate_pack_file(file)
    what = ""
    if report.pack is not None:
        p = report.pack
        what = (f"pack '{p.name}': {len(p.labels)} labels, {len(p.rules)} rules, "
                f"{len(p.templates)} templates, {len(p.layers)} layers")
    typer.echo(render([(display_path(file), report.problems, what)], format.value))
    raise typer.Exit(EXIT_INVALID if report.errors else EXIT_OK)


def main() -> None:
    """Console entry point: maps failures to the documented exit codes."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        code = app(standalone_mode=False)  # returns the code of a typer.Exit
    except typer.Exit as exc:
        code = exc.exit_code
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except InvalidInputError as exc:
        typer.echo(str(exc), err=True)
        sys.exit(EXIT_INVALID)
    except UsageError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_USAGE)
    except EgrapError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    except typer.Abort:
        sys.exit(EXIT_INTERRUPTED)
    except typer.TyperException as exc:  # bad options or arguments, reported by typer
        exc.show()  # type: ignore[attr-defined]
        sys.exit(getattr(exc, "exit_code", EXIT_USAGE))
    except Exception:  # noqa: BLE001 - the last line of defence: log and exit 3
        log.exception("unexpected error")
        sys.exit(EXIT_UNEXPECTED)
    sys.exit(code or EXIT_OK)
