"""The ``egrap`` command line."""
from __future__ import annotations

import logging
import sys
from dataclasses import fields
from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from engine.cell import DEFAULT_CELL, Cell, check_pack_against_cell, load_cell
from engine.errors import EgrapError, InvalidInputError, UsageError
from engine.folder_check import SCENES_DIR, check_pack_folder
from engine.pack_loader import PACK_FILE, display_path, load_pack, locate_pack, validate_pack_file
from engine.pack_tests import discover, run_pack_tests
from engine.pack_model import Pack
from engine.planner import plan_scene
from engine.quality import measure_quality
from engine.scene import Scene, load_scene
from engine.scheduler import Scheduler
from engine.suggest import did_you_mean
from engine.timeline import save_timeline
from egrap.gantt import draw_gantt
from egrap.plan_report import plan_as_dot, plan_as_json, plan_as_text
from egrap.problem_report import render
from egrap.schedule_report import schedule_as_text
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings
from executors.registry import load_registry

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
    cell: Optional[str] = typer.Option(None, "--cell", help="Also check the pack against this cell "
                                                            "(file or bundled name): capabilities, cameras, bins."),
) -> None:
    """Check a device pack: its shape against the schema, then its meaning."""
    try:
        file = locate_pack(pack)
    except UsageError as exc:
        _fail_usage(str(exc))
    registry = load_registry()
    for problem in registry.problems:
        log.warning(problem)
    report = validate_pack_file(file, registry.primitives())
    results = [(display_path(file), report.problems, "")]
    if report.pack is not None:
        p = report.pack
        results[0] = (display_path(file), report.problems,
                      f"pack '{p.name}': {len(p.labels)} labels, {len(p.rules)} rules, "
                      f"{len(p.templates)} templates, {len(p.layers)} layer{'s' * (len(p.layers) != 1)}")
        if cell is not None:
            the_cell = load_cell(cell)
            located = tuple(report.document.problem(path, message)  # type: ignore[union-attr]
                            for path, message in check_pack_against_cell(p, the_cell))
            results[0] = (results[0][0], report.problems + located, results[0][2] + f", fits cell '{the_cell.name}'")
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
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name (bin poses, arms)."),
    schedule: bool = typer.Option(False, "--schedule", help="Also schedule the scene on the cell's arms."),
    gantt: Optional[Path] = typer.Option(None, "--gantt", help="Draw the schedule's Gantt chart (PNG)."),
    timeline: Optional[Path] = typer.Option(None, "--timeline", help="Write every interval as JSON."),
    executor: str = typer.Option("kinematic", "--executor", help="Executor that runs the schedule."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated faults."),
    fault: list[str] = typer.Option([], "--fault", help="Simulated fault rate, e.g. "
                                                        "failed_engagement=0.1 (repeatable)."),
) -> None:
    """Plan a scene offline: nodes, edges with their rules, ready set, order and actions;
    with --schedule, run it on the cell's two arms and report the schedule's quality."""
    loaded = _load_pack_or_exit(pack)
    scene_file = _locate_scene(pack, scene)
    observed = load_scene(scene_file, loaded, display_name=display_path(scene_file))
    the_cell = load_cell(cell)
    result = plan_scene(loaded, observed, the_cell.bins)
    typer.echo(plan_as_json(result, loaded) if json_out else plan_as_text(result, loaded))
    if dot is not None:
        dot.write_text(plan_as_dot(result, loaded))
        typer.echo(f"wrote {dot}", err=True)
    failed = bool(result.unfinished)
    if schedule or gantt or timeline:
        failed |= _schedule(loaded, the_cell, observed, executor, seed, fault, gantt, timeline, json_out)
    raise typer.Exit(EXIT_INVALID if failed else EXIT_OK)


def _schedule(pack: Pack, cell: Cell, scene: Scene, executor_name: str, seed: int, faults: list[str],
              gantt: Optional[Path], timeline: Optional[Path], quiet: bool) -> bool:
    """Run the scene on the cell; returns True when work was left undone."""
    problems = check_pack_against_cell(pack, cell)
    if problems:
        raise EgrapError("the pack does not fit the cell:\n" + "\n".join(m for _, m in problems))
    registry = load_registry()
    for problem in registry.problems:
        log.warning(problem)
    executor_type = registry.get(executor_name)
    settings = KinematicSettings(seed=seed, faults=parse_fault_rates(faults))
    the_executor = executor_type(settings) if executor_type is KinematicExecutor else executor_type()
    the_executor.setup(cell)
    with the_executor:
        run = Scheduler(pack, cell, the_executor).run(scene)
    quality = measure_quality(run.intervals, run.edges, cell)
    if not quiet:
        typer.echo(schedule_as_text(run, quality, executor_name, cell.name))
    meta = {"pack": pack.name, "cell": cell.name, "scene": scene.source, "executor": executor_name,
            "simulated": run.simulated, "seed": seed, "faults": faults, "complete": run.complete,
            "blocked": dict(run.blocked), "waiting": dict(run.waiting)}
    if timeline is not None:
        save_timeline(timeline, run.intervals, meta)
        typer.echo(f"wrote {timeline}", err=True)
    if gantt is not None:
        kind = "simulated" if run.simulated else "measured"
        draw_gantt(run.intervals, list(cell.arms), gantt,
                   f"{pack.name} on {cell.name}: {Path(scene.source).name}, makespan {quality.makespan:.1f} s ({kind})")
        typer.echo(f"wrote {gantt}", err=True)
    return not run.complete


def parse_fault_rates(items: list[str]) -> FaultRates:
    """``["failed_engagement=0.1", ...]`` -> FaultRates; a usage error names the valid reasons."""
    names = [f.name for f in fields(FaultRates)]
    rates: dict[str, float] = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in names:
            raise UsageError(f"unknown fault '{name}'{did_you_mean(name, names)} (faults: {', '.join(names)})")
        try:
            rates[name] = float(value)
        except ValueError:
            raise UsageError(f"fault rate for '{name}' must be a number between 0 and 1, got '{value}'") from None
        if not 0 <= rates[name] <= 1:
            raise UsageError(f"fault rate for '{name}' must be between 0 and 1, got {rates[name]}")
    return FaultRates(**rates)


@app.command("executors")
def list_executors() -> None:
    """List the executors (built-in and plugins) and any plugin that could not be used."""
    registry = load_registry()
    for name, executor_type in sorted(registry.executors.items()):
        typer.echo(f"{name:<12} {registry.origins[name]:<28} primitives: {', '.join(sorted(executor_type.primitives))}")
    for problem in registry.problems:
        typer.echo(f"problem: {problem}")
    raise typer.Exit(EXIT_INVALID if registry.problems else EXIT_OK)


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
