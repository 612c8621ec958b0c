"""The ``egrap`` command line.

A command imports what it runs when it runs (the engine, the executors, the sim, perception), so
declaring the commands, and ``egrap --help``, loads none of it."""
from __future__ import annotations

import json
import logging
import os
import sys
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from egrap.bench_cli import bench
from egrap.calibrate_cli import calibrate
from egrap.perception_cli import register as register_perception
from egrap.teardown_cli import teardown
from egrap.view_cli import view
from egrap.xarm_cli import app as xarm_app
from engine.defaults import DEFAULT_CELL
from engine.errors import EgrapError, InvalidInputError, UsageError

if TYPE_CHECKING:
    from executors.registry import ExecutorRegistry

EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_UNEXPECTED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
DEFAULT_EXECUTOR = "kinematic"

COMPLETE_VAR = "_EGRAP_COMPLETE"  # set by the script `egrap --show-completion` prints: the shell asks for words
app = typer.Typer(add_completion=True, no_args_is_help=True,
                  help="eGRAP: graph-based adaptive planning for dual-arm robotic disassembly.")
log = logging.getLogger("egrap")
app.add_typer(xarm_app, name="xarm")
app.command("teardown")(teardown)
app.command("calibrate")(calibrate)
app.command("bench")(bench)
app.command("view")(view)


def _print_version(value: bool) -> None:
    """``--version``: the installed package's version (its metadata), then exit."""
    if value:
        from egrap import package_version

        typer.echo(f"egrap {package_version()}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                 help="Print the installed egrap's version and exit."),
) -> None:
    """eGRAP: graph-based adaptive planning for dual-arm robotic disassembly."""


class Format(str, Enum):
    text = "text"
    json = "json"


@app.command()
def validate(
    pack: str = typer.Argument(..., help="A pack folder, a pack.yaml, or the name of a bundled pack."),
    format: Format = typer.Option(Format.text, "--format", help="text for people, json for tools."),
    cell: str | None = typer.Option(None, "--cell", help="Also check the pack against this cell "
                                                            "(file or bundled name): capabilities, cameras, bins."),
) -> None:
    """Check a device pack: its shape against the schema, then its meaning."""
    from egrap.problem_report import render
    from egrap.validation import validate_target
    from engine.pack.loader import locate_pack

    results = validate_target(locate_pack(pack), _registry().primitives(), cell)
    typer.echo(render(results, format.value))
    invalid = any(p.severity == "error" for _, problems, _ in results for p in problems)
    raise typer.Exit(EXIT_INVALID if invalid else EXIT_OK)


def _rollout_progress(done: int, budget: int) -> None:
    """A line on stderr at every tenth of the rollout budget."""
    if done % max(1, budget // 10) == 0:
        typer.echo(f"planning the order: {done} of at most {budget} rollouts", err=True)


@app.command()
def plan(
    pack: str = typer.Option(..., "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    scene: str | None = typer.Option(None, "--scene", help="Scene file (YAML or JSON), or the name of one "
                                                           "of the pack's scenes (e.g. full_teardown); with "
                                                           "--executor sim, leave it out to plan the device "
                                                           "model's ground truth."),
    json_out: bool = typer.Option(False, "--json", help="Print the plan as JSON."),
    dot: Path | None = typer.Option(None, "--dot", help="Also write the part graph as Graphviz DOT."),
    cell: str | None = typer.Option(None, "--cell", help="Cell file or bundled cell name (bin poses, arms; "
                                                          f"default: the cell the pack names, else {DEFAULT_CELL})."),
    schedule: bool = typer.Option(False, "--schedule", help="Also schedule the scene on the cell's arms "
                                                            "(--gantt and --timeline imply it)."),
    gantt: Path | None = typer.Option(None, "--gantt", help="Draw the schedule's Gantt chart (PNG)."),
    timeline: Path | None = typer.Option(None, "--timeline", help="Write every interval as JSON."),
    executor: str | None = typer.Option(None, "--executor", help="Executor that runs the schedule "
                                                                   f"(default: {DEFAULT_EXECUTOR})."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the simulated faults (kinematic)."),
    fault: list[str] = typer.Option([], "--fault", help="Simulated fault rate, e.g. failed_engagement=0.1 "
                                                        "(kinematic) or vacuum_leak=0.2 (sim); repeatable."),
    device: str | None = typer.Option(None, "--device", help="Device model the sim builds (sim executor; "
                                                               "default: one of the pack's models, drawn by "
                                                               "--seed, printed)."),
    gui: bool = typer.Option(False, "--gui", help="Open the sim's window (sim executor)."),
    rollouts: int = typer.Option(0, "--rollouts", min=0, help="Plan the order first by at most this many "
                                 "rollouts on the motion model, each a whole run of the scene (0: none; 400 "
                                 "plan the 89-action HDD scene in about 6 s for a 0.1 % shorter schedule)."),
) -> None:
    """Plan a scene offline: nodes, edges with their rules, ready set, order and actions;
    with --schedule, run it on the cell's two arms (with --rollouts, in the order rollouts on the
    motion model planned) and report the schedule's quality."""
    from egrap.output_paths import check_outputs, pack_folders
    from egrap.plan_report import plan_as_dict, plan_as_dot, plan_as_text
    from egrap.schedule_report import schedule_as_dict, schedule_as_text
    from engine.atomic_file import write_text_atomic
    from engine.cell.loader import load_cell, locate_cell
    from engine.order.planner import plan_scene
    from engine.pack.loader import load_pack, locate_pack
    from engine.pack.yaml_source import display_path
    from engine.scene.loader import load_scene
    from executors.sim import SimExecutor

    scheduling = schedule or gantt is not None or timeline is not None
    _refuse_unscheduled_options(scheduling, {"--executor": executor is not None, "--seed": seed is not None,
                                             "--fault": bool(fault), "--device": device is not None,
                                             "--gui": gui, "--rollouts": rollouts > 0})
    registry = _registry()
    backend = executor or DEFAULT_EXECUTOR
    options: dict[str, object] = {"seed": seed, "faults": fault}
    options.update({"device": device} if device is not None else {})
    options.update({"gui": gui} if gui else {})
    if scheduling:  # an unknown executor or a bad option is refused before any work, like bad paths
        registry.get(backend).from_options(options)
    if scene is None and not issubclass(registry.get(backend), SimExecutor):  # a sim plans its own model
        raise UsageError("--scene is needed (a scene file or one of the pack's scenes), unless the sim "
                         "executor plans its device model's ground truth (--schedule --executor sim)")
    pack_file = locate_pack(pack)
    the_pack = load_pack(pack, registry.primitives()) if cell is None else None  # the cell it names
    cell = cell or (the_pack.cell if the_pack else None) or DEFAULT_CELL
    scene_file = locate_scene(pack, scene) if scene is not None else None
    check_outputs({"--dot": dot, "--gantt": gantt, "--timeline": timeline},
                  {"pack": pack_file, "cell": locate_cell(cell), **({"scene": scene_file} if scene_file else {})},
                  pack_folders(pack_file))
    the_pack = the_pack or load_pack(pack, registry.primitives())
    the_cell = load_cell(cell)
    if device is None and scheduling and issubclass(registry.get(backend), SimExecutor):
        from sim.model import draw_model

        device = options["device"] = draw_model(the_pack, seed or 0)
        typer.echo(f"device: {device} (drawn by seed {seed or 0} from the models of pack '{the_pack.name}'; "
                   f"--device names one)", err=True)
    if scene_file is not None:
        observed = load_scene(scene_file, the_pack, display_name=display_path(scene_file))
    else:
        from sim.ground_truth import ground_truth_scene
        from sim.model import load_device_model

        assert device is not None  # a sim executor's run, its model drawn above
        observed = ground_truth_scene(load_device_model(device, the_pack), the_pack, the_cell)
        typer.echo(f"scene: {observed.source}", err=True)
    result = plan_scene(the_pack, observed, the_cell.bins)
    if not json_out:  # the plan shows while the schedule runs
        typer.echo(plan_as_text(result, the_pack))
    scheduled = None
    if scheduling:
        from egrap.scheduling import schedule_scene, write_outputs  # the rollouts, the audit, the charts: here only

        scheduled = schedule_scene(the_pack, the_cell, observed, registry, executor or DEFAULT_EXECUTOR,
                                   options, rollouts, _rollout_progress)
    if json_out:
        document = plan_as_dict(result, the_pack)
        if scheduled is not None:
            document["schedule"] = schedule_as_dict(scheduled.run, scheduled.quality, scheduled.meta)
        typer.echo(json.dumps(document, indent=2))
    elif scheduled is not None:
        typer.echo(schedule_as_text(scheduled.run, scheduled.quality, scheduled.meta["executor"], the_cell.name,
                                    scheduled.meta["order"]))
    if dot is not None:
        write_text_atomic(dot, plan_as_dot(result, the_pack))
        typer.echo(f"wrote {dot}", err=True)
    if scheduled is not None:
        for written in write_outputs(scheduled, the_cell, timeline, gantt):
            typer.echo(f"wrote {written}", err=True)
    incomplete = bool(result.unfinished) or (scheduled is not None and not scheduled.run.complete)
    raise typer.Exit(EXIT_INVALID if incomplete else EXIT_OK)


def _refuse_unscheduled_options(scheduling: bool, given: dict[str, bool]) -> None:
    """Options that only a scheduled run reads are a usage error without one, never ignored."""
    unused = [option for option, present in given.items() if present]
    if unused and not scheduling:
        raise UsageError(f"{' and '.join(unused)} only {'apply' if len(unused) > 1 else 'applies'} to a "
                         f"scheduled run; add --schedule (or --gantt/--timeline, which schedule too)")


@app.command("executors")
def list_executors() -> None:
    """List the executors (built-in and plugins) and any plugin that could not be used."""
    registry = _registry()
    for name, backend in sorted(registry.executors.items()):
        typer.echo(f"{name:<12} {registry.origins[name]:<28} primitives: {', '.join(sorted(backend.primitives))}")
    for problem in registry.problems:
        typer.echo(f"problem: {problem}")
    raise typer.Exit(EXIT_INVALID if registry.problems else EXIT_OK)


@app.command("test")
def test_pack(
    pack: str = typer.Argument(..., help="Pack folder, pack.yaml or bundled pack name."),
) -> None:
    """Run the pack's own rule tests (its tests/*.yaml) and report them like a test runner."""
    from engine.pack.loader import load_pack, locate_pack
    from engine.pack.yaml_source import display_path
    from engine.validation.pack_tests import discover, run_pack_tests

    the_pack = load_pack(pack, _registry().primitives())
    files = discover(locate_pack(pack).parent)
    if not files:
        raise UsageError(f"pack '{the_pack.name}' has no tests/*.yaml")
    results = run_pack_tests(the_pack, [(f, display_path(f)) for f in files])
    for result in results:
        typer.echo(f"{'PASS' if result.passed else 'FAIL'}  {result.file}::{result.name}")
        for failure in result.failures:
            typer.echo(f"      {failure.where}\n        expected: {failure.expected}\n"
                       f"        engine:   {failure.got}")
    failed = sum(not r.passed for r in results)
    typer.echo(f"{len(results) - failed} passed, {failed} failed")
    raise typer.Exit(EXIT_INVALID if failed else EXIT_OK)


@app.command("show")
def show(
    run_dir: Path = typer.Argument(..., help="A run folder of egrap teardown (its --run-dir, or runs/<...>)."),
    json_out: bool = typer.Option(False, "--json", help="Print the run as JSON: its folder, where it was read "
                                                        "from, its state and the report."),
) -> None:
    """Show a run again, finished or interrupted: its state and summary, from its report or its journal."""
    from egrap.run_show import show_run

    shown = show_run(run_dir)
    typer.echo(json.dumps(shown.as_dict(), indent=2) if json_out else shown.as_text())


def locate_scene(pack: str, scene: str) -> Path:
    """A scene path as given, or a scene shipped in the pack's scenes/ folder."""
    from engine.pack.loader import locate_pack
    from engine.suggest import did_you_mean
    from engine.validation.folder_check import SCENES_DIR

    if Path(scene).is_file():
        return Path(scene)
    folder = locate_pack(pack).parent / SCENES_DIR
    for suffix in (".yaml", ".json"):
        if (folder / f"{scene}{suffix}").is_file():
            return folder / f"{scene}{suffix}"
    names = sorted({p.stem for p in folder.glob("*.yaml")} | {p.stem for p in folder.glob("*.json")})
    raise UsageError(f"no such scene file or pack scene '{scene}'{did_you_mean(scene, names)} "
                     f"(the pack's scenes: {', '.join(names) or 'none'})")


register_perception(app)  # dataset, train-detector, eval-detector, scan (egrap/perception_cli.py)


def _registry() -> ExecutorRegistry:
    """The executor registry; plugin problems are logged, never dropped."""
    from executors.registry import load_registry

    registry = load_registry()
    for problem in registry.problems:
        log.warning(problem)
    return registry


def main(argv: list[str] | None = None) -> int:
    """Run the command line (``argv``, or the process's arguments) and return its exit code:
    failures map to the documented codes; Ctrl-C at any point is 130 with no traceback."""
    from egrap.interrupt_guard import interrupts_kept

    try:
        with interrupts_kept():  # Ctrl-C inside a finalizer (while a chart is drawn) too
            return _run(sys.argv[1:] if argv is None else list(argv))
    except KeyboardInterrupt:  # also one raised while reporting another failure
        typer.echo("interrupted", err=True)
        return EXIT_INTERRUPTED


def _run(args: list[str]) -> int:
    """One invocation, its log lines on the stderr of the moment (captured streams too)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        return _invoke(args)
    finally:
        log.removeHandler(handler)


def _invoke(args: list[str]) -> int:
    command = typer.main.get_command(app)
    try:  # parsed and invoked here, not by typer's own main, so that Ctrl-C reaches main()
        if os.environ.get(COMPLETE_VAR):  # the shell's completion script asks what may come next
            command._main_shell_completion({}, "egrap", COMPLETE_VAR)
        with command.make_context("egrap", args) as context:
            command.invoke(context)
    except typer.Exit as exc:
        return exc.exit_code
    except SystemExit as exc:  # typer's completion options and the completion answer end so
        return exc.code if isinstance(exc.code, int) else EXIT_OK if exc.code is None else EXIT_INVALID
    except InvalidInputError as exc:
        typer.echo(str(exc), err=True)
        return EXIT_INVALID
    except UsageError as exc:
        typer.echo(f"error: {exc}", err=True)
        return EXIT_USAGE
    except EgrapError as exc:
        typer.echo(f"error: {exc}", err=True)
        return EXIT_INVALID
    except OSError as exc:  # an output file that cannot be written after all (disk full, ...)
        typer.echo(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), err=True)
        return EXIT_INVALID
    except typer.TyperException as exc:  # bad options or arguments, reported by typer
        exc.show()  # type: ignore[attr-defined]
        return int(getattr(exc, "exit_code", EXIT_USAGE))
    except Exception:
        log.exception("unexpected error")
        return EXIT_UNEXPECTED
    return EXIT_OK
