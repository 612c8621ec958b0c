"""``egrap xarm``: look at the real arms without moving them, rehearse a run without them (the
unmodified SDK against emulated controllers on loopback), or emulate them. Each command imports
the executor, the SDK and the engine when it runs."""
from __future__ import annotations

import contextlib
import io
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from engine.errors import EgrapError, UsageError
from executors.xarm.dry_run_faults import FAULTS

if TYPE_CHECKING:
    from engine.cell.model import Arm, Cell
    from executors.xarm.dry_run import Fault
    from executors.xarm.emulator import EmulatedCell

EXIT_OK, EXIT_FAILED = 0, 1
app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Real xArm controllers: check them (moves nothing), dry-run a teardown, or emulate them.")


@app.command()
def check(cell: str = typer.Option(..., "--cell", help="Cell file (or bundled cell name) with a "
                                                        "controller on every arm.")) -> None:
    """Connect to each arm's controller and report its state, version and error/warning codes.
    Sends no motion, enable or state command: nothing moves."""
    the_cell = _xarm_cell(cell)
    failed = False
    for arm in the_cell.arms.values():
        report, ok = _inspect(arm)
        failed |= not ok
        typer.echo(f"{arm.name} ({arm.model}, {arm.controller.ip}): {report}")  # type: ignore[union-attr]
    raise typer.Exit(EXIT_FAILED if failed else EXIT_OK)


def _inspect(arm: Arm) -> tuple[str, bool]:
    from executors.xarm import sdk
    from executors.xarm.codes import api_message, error_message, warning_message
    from executors.xarm.executor import sdk_controller

    controller = sdk_controller(arm)
    try:
        try:
            controller.connect()
        except Exception as exc:  # the SDK raises a bare Exception when no controller answers
            return f"not reachable ({exc})", False
        if not controller.connected:
            return "not reachable", False
        code, version = controller.get_version()
        code_state, state = controller.get_state()
        code_err, (error, warning) = controller.get_err_warn_code()
        code_pos, position = controller.get_position(is_radian=False)
        codes = [code, code_state, code_err, code_pos]
        answered = (0, sdk.APIState.HAS_ERROR, sdk.APIState.HAS_WARN)  # valid replies; the codes say the rest
        if any(c not in answered for c in codes):
            return f"answered with {', '.join(api_message(c) for c in codes if c not in answered)}", False
        lines = [f"connected, firmware {version}, state {state} ({_STATES.get(state, 'unknown')}), "
                 f"position {[round(v, 1) for v in position]} (mm, deg)"]
        lines.append(f"  error: {error_message(error)}" if error else "  error: none")
        lines.append(f"  warning: {warning_message(warning)}" if warning else "  warning: none")
        return "\n".join(lines), not error
    finally:
        if controller.connected:
            controller.disconnect()


_STATES = {1: "in motion", 2: "ready", 3: "paused", 4: "stopped"}


INJECT_HELP = (f"Rehearse a controller fault: ARM:FAULT[@SECONDS] (seconds of the controllers' clock after the "
               f"run starts; default 0), FAULT one of {', '.join(FAULTS)} (repeatable).")


@app.command("dry-run")
def dry_run(
    pack: str = typer.Option(..., "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    scene: Path = typer.Option(..., "--scene", exists=True, dir_okay=False,
                               help="Scene file (YAML or JSON) the run starts from."),
    cell: str = typer.Option(..., "--cell", help="Cell file with a controller on every arm."),
    inject: list[str] = typer.Option([], "--inject", help=INJECT_HELP),
    quiet: bool = typer.Option(False, "--quiet", help="Print the outcome only, not every command."),
) -> None:
    """Print every command a teardown of the scene sends the controllers, in order: the unmodified
    SDK against emulated controllers on loopback (their tools meeting the scene's parts); connects
    to no real controller, moves nothing."""
    from engine.cell.loader import check_pack_against_cell
    from engine.pack.loader import load_pack
    from engine.pack.yaml_source import display_path
    from engine.protocols.executor import ExecutorStopped
    from engine.scene.loader import load_scene
    from engine.scheduling.scheduler import Scheduler
    from executors.registry import load_registry
    from executors.xarm.dry_run import dry_run_cell, received
    from executors.xarm.dry_run import inject as inject_faults
    from executors.xarm.executor import XArmExecutor

    the_pack = load_pack(pack, load_registry().primitives())
    the_scene = load_scene(scene, the_pack, display_name=display_path(scene))
    the_cell = _xarm_cell(cell)
    misfits = check_pack_against_cell(the_pack, the_cell)
    if misfits:
        raise EgrapError(f"pack '{the_pack.name}' does not fit cell '{the_cell.name}':\n  "
                         + "\n  ".join(message for _, message in misfits))
    faults = _faults(inject, the_cell)
    stopped, run = None, None
    with dry_run_cell(the_cell, the_scene, faults) as (loop_cell, emulated), _sdk_banners_kept_out():
        executor = XArmExecutor(simulated=True)
        try:
            with executor:
                executor.setup(loop_cell)
                executor.load_device(the_pack, the_scene.instances)
                inject_faults(emulated, faults, _alarms(loop_cell))
                run = Scheduler(the_pack, loop_cell, executor).run(the_scene)
        except ExecutorStopped as exc:
            stopped = str(exc)
    commands = received(emulated)
    if not quiet:
        for command in commands:
            typer.echo(str(command))
    typer.echo(f"dry run (simulated: emulated controllers on loopback, clocks {emulated.time_scale:g}x the "
               f"wall's; no real controller connected): {len(commands)} commands received")
    typer.echo(f"stop: {executor.stop_reason}")
    for arm, how in executor.stops.items():
        typer.echo(f"  {arm} stopped by {how}")
    if stopped or run is None:
        typer.echo(f"stopped: {stopped}")
        raise typer.Exit(EXIT_FAILED)
    typer.echo(run.summary())
    raise typer.Exit(EXIT_OK if run.complete else EXIT_FAILED)


@app.command()
def emulate(
    cell: str = typer.Option(..., "--cell", help="Cell file (or bundled cell name) whose controller addresses "
                                                 "are loopback addresses, e.g. xarm_emulated."),
    any_ports: bool = typer.Option(False, "--any-ports", help="Listen at ports the OS chooses, not the SDK's "
                                                              "(502 needs root); the SDK cannot find these: "
                                                              "for tests of the command itself."),
) -> None:
    """Serve one emulated xArm controller per arm of the cell, at its controller address, in the
    foreground until Ctrl-C or SIGTERM. The unmodified SDK (egrap xarm check, the executor)
    connects to them as to real control boxes; see docs/real-cell.md."""
    import signal
    import threading

    from executors.xarm.emulator import ANY_PORTS, SDK_PORTS, serve

    the_cell = _xarm_cell(cell)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        serve(the_cell, stop.is_set, ports=ANY_PORTS if any_ports else SDK_PORTS, started=_print_listening)
    except PermissionError as exc:
        raise EgrapError(f"cannot listen at the SDK's ports ({exc.strerror}): port 502 needs root, or a "
                         f"lower net.ipv4.ip_unprivileged_port_start") from None
    except OSError as exc:
        raise EgrapError(f"cannot listen at a controller address of cell '{the_cell.name}': {exc.strerror}") from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    typer.echo("stopped: every emulated controller closed")


def _print_listening(emulated: EmulatedCell) -> None:
    for name, emulator in emulated.arms.items():
        ports = emulator.ports
        typer.echo(f"{name}: emulated controller at {emulator.host}, commands on port {ports.command}, "
                   f"reports on {ports.normal}, {ports.rich}, {ports.real}")
    typer.echo("serving until Ctrl-C or SIGTERM")


def _xarm_cell(name: str) -> Cell:
    from engine.cell.loader import load_cell
    from executors.xarm.executor import xarm_cell_problems

    the_cell = load_cell(name)
    problems = xarm_cell_problems(the_cell)
    if problems:
        raise EgrapError("cell not fit for the xarm executor:\n  " + "\n  ".join(problems))
    return the_cell


@contextlib.contextmanager
def _sdk_banners_kept_out() -> Iterator[None]:
    """The lines the SDK prints as it connects (its version banner) logged, not printed among the
    commands."""
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        yield
    logging.getLogger(__name__).debug("xarm-python-sdk printed: %s", printed.getvalue().strip())


def _faults(items: list[str], cell: Cell) -> list[Fault]:
    """``ARM:FAULT[@SECONDS]`` -> the fault to rehearse."""
    from executors.xarm.dry_run import Fault

    faults = []
    for item in items:
        arm, _, tail = item.partition(":")
        kind, _, at = tail.partition("@")
        if arm not in cell.arms or kind not in FAULTS:
            raise UsageError(f"--inject '{item}': expected ARM:FAULT[@SECONDS] with ARM one of "
                             f"{', '.join(cell.arms)} and FAULT one of {', '.join(FAULTS)}")
        try:
            seconds = float(at or 0)
        except ValueError:
            raise UsageError(f"--inject '{item}': SECONDS must be a number, got '{at}'") from None
        faults.append(Fault(arm, kind, seconds))
    return faults


def _alarms(cell: Cell) -> dict[str, tuple[str, int]]:
    """Each arm's driver alarm input (bus, line), where it has one."""
    return {name: (driver.alarm.bus, driver.alarm.ionum) for name, arm in cell.arms.items()
            if arm.controller is not None and (driver := arm.controller.screwdriver) is not None
            and driver.alarm is not None}
