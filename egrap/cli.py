"""The ``egrap`` command line."""
from __future__ import annotations

import logging
import sys
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from engine.errors import EgrapError, InvalidInputError, UsageError
from engine.folder_check import SCENES_DIR, check_pack_folder
from engine.pack_loader import PACK_FILE, display_path, load_pack, locate_pack, validate_pack_file
from engine.pack_tests import discover, run_pack_tests
from engine.planner import plan_scene
from engine.scene import load_scene
from engine.suggest import did_you_mean
from egrap.plan_report import plan_as_dot, plan_as_json, plan_as_text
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
    results = [(display_path(file), report.problems, "")]
    if report.pack is not None:
        p = report.pack
        results[0] = (display_path(file), report.problems,
                      f"pack '{p.name}': {len(p.labels)} labels, {len(p.rules)} rules, "
                      f"{len(p.templates)} templates, {len(p.layers)} layer{'s' * (len(p.layers) != 1)}")
        if file.name == PACK_FILE:
            results += check_pack_folder(p, file.parent, display_path)
    typer.echo(render(results, format.value))
    invalid = any(pr.severity == "error" for _, problems, _ in results for pr in problems)
    raise typer.Exit(EXIT_INVALID if invalid else EXIT_OK)


@app.command()
def plan(
    pack: str = typer.Option(..., "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    scene: str = typer.Option(..., "--scene", help="Scene file (YAML or JSON), or the name of one "
                                                    "of the pack's scenes (e.g. full_teardown)."),
    json_out: bool = typer.Option(False, "--json", help="Print the plan as JSON."),
    dot: Optional[Path] = typer.Option(None, "--dot", help="Also write the part graph as Graphviz DOT."),
) -> None:
    """Plan a scene offline: nodes, edges with their rules, ready set, order and actions."""
    loaded = _load_pack_or_exit(pack)
    scene_file = _locate_scene(pack, scene)
    result = plan_scene(loaded, load_scene(scene_file, loaded, display_name=display_path(scene_file)))
    typer.echo(plan_as_json(result, loaded) if json_out else plan_as_text(result, loaded))
    if dot is not None:
        dot.write_text(plan_as_dot(result, loaded))
        typer.echo(f"wrote {dot}", err=True)
    raise typer.Exit(EXIT_INVALID if result.unfinished else EXIT_OK)


@app.command("test")
def test_pack(
    pack: str = typer.Argument(..., help="Pack folder, pack.yaml or bundled pack name."),
) -> None:
    """Run the pack's own rule tests (its tests/*.yaml) and report them like a test runner."""
    loaded = _load_pack_or_exit(pack)
    files = discover(locate_pack(pack).parent)
    if not files:
        _fail_usage(f"pack '{loaded.name}' has no tests/*.yaml")
    results = run_pack_tests(loaded, [(f, display_path(f)) for f in files])
    for result in results:
        typer.echo(f"{'PASS' if result.passed else 'FAIL'}  {result.file}::{result.name}")
        for failure in result.failures:
            typer.echo(f"      {failure.where}\n        expected: {failure.expected}\n"
                       f"        engine:   {failure.got}")
    failed = sum(not r.passed for r in results)
    typer.echo(f"{len(results) - failed} passed, {failed} failed")
    raise typer.Exit(EXIT_INVALID if failed else EXIT_OK)


def _locate_scene(pack: str, scene: str) -> Path:
    """A scene path as given, or a scene shipped in the pack's scenes/ folder."""
    if Path(scene).is_file():
        return Path(scene)
    bundled = locate_pack(pack).parent / SCENES_DIR / f"{scene}.yaml"
    if bundled.is_file():
        return bundled
    names = sorted(p.stem for p in bundled.parent.glob("*.yaml"))
    _fail_usage(f"no such scene file or pack scene '{scene}'{did_you_mean(scene, names)} "
                f"(the pack's scenes: {', '.join(names) or 'none'})")
    raise AssertionError  # unreachable: _fail_usage exits


def _load_pack_or_exit(pack: str):  # noqa: ANN202 - returns Pack
    try:
        return load_pack(pack)
    except UsageError as exc:
        _fail_usage(str(exc))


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
