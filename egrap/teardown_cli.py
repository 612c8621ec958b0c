"""``egrap teardown``: the closed loop on a whole device, with its run folder.

By default the sim executor, headless, the learned detector on the sim's RGB-D camera as the scanner
(``--scanner oracle``: the sim's ground truth, labelled so) with fine alignment measured from the
micro-camera frame (``--align truth``: the sim's truth plus noise, labelled so), a random device
family of the pack and a random seed, both printed so the run can be repeated. On a terminal a live
display (rich) shows the run; otherwise (a pipe, CI, ``--no-live``) a line per finished action goes
to stderr. The run folder holds the
journal (appended and fsync'd line by line), and, written whole at the end, report.json,
timeline.json, gantt.png, the part graph per layer (DOT and PNG) and teardown.log.
``--resume RUN_DIR`` continues a run that was killed or interrupted, from its journal (options that
contradict the journal refused), and writes the outputs a complete run lacks from it. A run holds
its folder's lock (``egrap.run_lock``) throughout; SIGTERM and SIGHUP stop it as Ctrl-C does.
With ``--executor xarm`` on an emulated cell (one with an ``emulation`` block, such as
``xarm_emulated``) the run serves the cell's emulated controllers itself, from a process of their
own, for as long as it runs, each arm's tool meeting the device model's parts (``egrap.xarm_emulated``).
"""
from __future__ import annotations

import json
import sys
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from egrap.perception_cli import comma_names
from engine.defaults import DEFAULT_CELL
from engine.errors import UsageError

if TYPE_CHECKING:
    from egrap.teardown_run import RunRecord
    from engine.loop.journal import JournalState


def teardown(
    ctx: typer.Context,
    pack: str = typer.Option("hdd_3_5", "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    device: str | None = typer.Option(None, "--device", help="Device model of the pack by name (one in the "
                                                             "models/ folder beside its pack.yaml) or a model "
                                                             "file's path; default: one of the pack's models drawn "
                                                             "by the seed."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the run (default: random, printed)."),
    cell: str | None = typer.Option(None, "--cell", help="Cell file or bundled cell name (default: the cell the "
                                                          f"pack names, else {DEFAULT_CELL})."),
    executor: str = typer.Option("sim", "--executor", help="Any registered executor (egrap executors lists "
                                                           "them, plugins included)."),
    fault: list[str] = typer.Option([], "--fault", help="Simulated fault rate, e.g. vacuum_leak=0.2 (sim) "
                                                        "or failed_engagement=0.1 (kinematic); repeatable."),
    gui: bool = typer.Option(False, "--gui", help="Open the sim's window."),
    scanner: str | None = typer.Option(None, "--scanner", help="What sees the parts: detector (the RGB-D camera "
                                                               "through --detector; the default with --executor "
                                                               "sim) or oracle (simulated ground truth; the "
                                                               "default on any other executor)."),
    detector: str | None = typer.Option(None, "--detector", help="With --scanner detector: any registered "
                                                                    "detector: torch (the learned one), onnx "
                                                                    "(--weights and --labels), oracle (the sim's "
                                                                    "ground truth boxes, labelled so) or a plugin; "
                                                                    "default: the one the pack names, else torch."),
    weights: Path | None = typer.Option(None, "--weights", help="The detector's weights (torch: other than the "
                                                                "shipped ones) or model file (onnx)."),
    labels: str | None = typer.Option(None, "--labels", help="The onnx model's class names in its order, "
                                                             "comma-separated (screw,lid,...)."),
    align: str | None = typer.Option(None, "--align", help="Fine alignment measured from the micro-camera "
                                                           "frame (image, the default) or the sim's truth plus "
                                                           "noise (truth; labelled so)."),
    coarse_only: bool = typer.Option(False, "--coarse-only", help="Skip fine alignment on the micro-camera: "
                                                                  "the bit seats at the coarse pose (the paper's "
                                                                  "ablation; sim only)."),
    record: Path | None = typer.Option(None, "--record", help="With --scanner detector: save every frame the scans "
                                                              "take into this new camera session folder (RGB and "
                                                              "depth PNGs, an index of intrinsics, poses and "
                                                              "times), to replay them later."),
    run_dir: Path | None = typer.Option(None, "--run-dir", help="Run folder to create (default: "
                                                                "runs/<time>-<device>-s<seed>)."),
    resume: Path | None = typer.Option(None, "--resume", help="Continue the killed run in this run folder."),
    live: bool | None = typer.Option(None, "--live/--no-live", help="The live display on stderr (default: when "
                                                                    "stderr is a terminal; else a line per action)."),
    json_out: bool = typer.Option(False, "--json", help="Print the run's report (what report.json holds) on "
                                                        "stdout as JSON; the summary table goes to stderr then."),
    speed_scale: float | None = typer.Option(None, "--speed-scale", help="xarm: every motion's speed and "
                                                                         "acceleration times this (above 0, at most "
                                                                         "1: never above the cell's limits)."),
    step: bool = typer.Option(False, "--step", help="xarm: before each motion ask on the terminal: Enter goes "
                                                    "on, s skips the rest of the questions, q stops every arm "
                                                    "(no live display)."),
    rehearse: bool = typer.Option(False, "--rehearse", help="xarm: every motion at the cell's "
                                                            "safety.rehearsal_height above the device holder, "
                                                            "no contact, no vacuum."),
) -> None:
    """Take a device apart in the closed loop: scan, plan, run both arms, re-scan, until it is empty."""
    from egrap.stop_signals import stop_on_signals
    from egrap.teardown_run import new_config

    with stop_on_signals():
        if resume is not None:
            _resume_run(ctx, resume, live, json_out)
            return
        config = new_config(pack, device, seed, cell, executor, fault, gui, scanner, coarse_only,
                            detector=detector, weights=str(weights) if weights else None, align=align,
                            labels=comma_names(labels) if labels else None,
                            record=str(record) if record else None,
                            first_run={"speed_scale": speed_scale, "step": step, "rehearse": rehearse})
        _new_run(config, run_dir, live, json_out)


def _new_run(config: dict[str, Any], run_dir: Path | None, live: bool | None, json_out: bool) -> None:
    """A new run of ``config`` into ``run_dir`` (default: a new folder under runs/), locked first."""
    from egrap.run_lock import run_folder_lock
    from egrap.teardown_run import default_run_folder

    run_folder = run_dir or default_run_folder(config)
    if run_folder.exists() and not run_folder.is_dir():
        raise UsageError(f"--run-dir {run_folder}: is not a folder; give a folder to create or an empty one")
    with run_folder_lock(run_folder) as lock:
        _claim_new_folder(run_folder, lock)
        _run(config, run_folder, None, live, json_out)


def _claim_new_folder(folder: Path, lock: Path) -> None:
    """Refuse a folder that holds anything but the lock, or a journal whose run never started
    (killed before its first record was on disk: that journal is removed, nothing of a run is lost)."""
    from engine.loop.journal import JOURNAL_NAME

    journal = folder / JOURNAL_NAME
    others = {p.name for p in folder.iterdir()} - {lock.name, JOURNAL_NAME}
    if not others and journal.exists() and _never_started(journal):
        journal.unlink()
    elif others or journal.exists():
        raise UsageError(f"run folder {folder} is not empty; pick another --run-dir or --resume it")


def _never_started(journal: Path) -> bool:
    """True for a journal that holds no whole record."""
    from engine.loop.journal import JournalError, NeverStarted, read_journal

    try:
        read_journal(journal)
    except JournalError as exc:  # a damaged journal of a run is not ours to remove
        return isinstance(exc, NeverStarted)
    return False


def _resume_run(ctx: typer.Context, folder: Path, live: bool | None, json_out: bool) -> None:
    """Go on with the run in ``folder`` (locked first, then its journal read); a run that ended
    complete gets the outputs it lacks written from its journal."""
    from egrap.resume_options import check_resume_options
    from egrap.run_lock import run_folder_lock
    from engine.loop.journal import JOURNAL_NAME, JournalError, read_journal
    from engine.loop.journal_schema import wrong_config

    if not folder.is_dir():
        raise UsageError(f"--resume {folder}: no such run folder")
    with run_folder_lock(folder):
        path = folder / JOURNAL_NAME
        state = read_journal(path)
        wrong = wrong_config(state.config)
        if wrong:
            raise JournalError(f"{path}:1:1: run.{wrong}")
        given = {name: value for name, value in ctx.params.items() if _given(ctx, name)}
        check_resume_options(given, state.config, folder, path)
        if state.ended is not None and state.ended.get("result") == "complete":
            _complete_run(state, folder, json_out)
        else:
            _run(state.config, folder, state, live, json_out)


def _given(ctx: typer.Context, name: str) -> bool:
    """True for an option the command line (or its environment variable) gave, not its default."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name in ("COMMANDLINE", "ENVIRONMENT")


def _complete_run(state: JournalState, folder: Path, json_out: bool) -> None:
    """A run whose journal ends complete: its outputs written from the journal where any is missing."""
    from egrap.teardown_progress import Progress
    from egrap.teardown_run import missing_outputs, rebuild_in_folder

    missing = missing_outputs(folder, state.config)
    if not missing:
        raise UsageError(f"run {folder} is complete and its outputs are in place; nothing to resume")
    typer.echo(f"teardown: run {folder} is complete; writing what it lacks ({', '.join(missing)}) from its "
               f"journal", err=True)
    _finish(rebuild_in_folder(state, folder, Progress(state.offset)), folder, json_out)


def _run(config: dict[str, Any], run_folder: Path, state: JournalState | None, live: bool | None,
         json_out: bool) -> None:
    """Run (or go on with) the teardown ``config`` names in ``run_folder``, its header and display."""
    from egrap.live_display import display_for  # the run's modules (the sim, perception) load only here
    from egrap.stop_signals import StopSignal
    from egrap.teardown_progress import Progress
    from egrap.teardown_run import alignment_source, run_in_folder
    from egrap.xarm_emulated import serving
    from executors.registry import load_registry

    aligned = alignment_source(config)
    simulated = load_registry().get(config["executor"]).simulated
    typer.echo(f"teardown: pack {config['pack']}, device {config['device']}, seed {config['seed']}, "
               f"executor {config['executor']}, scanner {_scanner_name(config)}"
               f"{', fine alignment ' + aligned if aligned else ' (simulated)' if simulated else ''}"
               f"{', resuming ' + str(run_folder) if state else ''}", err=True)
    if config.get("step") and live:
        raise UsageError("--live with --step: the step mode asks on the terminal the live display would take; "
                         "leave --live out")
    shown = sys.stderr.isatty() if live is None else live
    display = display_for(config, state) if shown and not config.get("step") else None
    progress = Progress(state.offset if state else 0.0, echo=display.line if display else None)
    try:
        with serving(config) as emulated:
            if emulated is not None:  # said before the live display takes the terminal
                typer.echo(f"teardown: emulated controllers served from a process of their own for arms "
                           f"{', '.join(emulated.arms)} "
                           f"(clocks {emulated.time_scale:g}x the wall's; simulated)", err=True)
            with display or nullcontext():
                record = run_in_folder(config, run_folder, progress, state, *([display] if display else []),
                                       figures=display.writing if display else None)
    except KeyboardInterrupt as stop:
        by = f" ({stop.name})" if isinstance(stop, StopSignal) else ""
        typer.echo(f"interrupted{by}: both arms stopped; the record is in {run_folder} "
                   f"(egrap teardown --resume {run_folder})", err=True)
        raise
    _finish(record, run_folder, json_out)


def _finish(record: RunRecord, run_folder: Path, json_out: bool) -> None:
    """The summary table and the folder (on stderr with ``json_out``, the report on stdout then),
    and the exit code: 0 for a complete, audited teardown."""
    from egrap.teardown_report import summary_table

    typer.echo(summary_table(record.data, record.result.run.simulated), err=json_out)
    typer.echo(f"run folder: {run_folder}", err=json_out)
    if json_out:
        typer.echo(json.dumps(record.report, indent=2))
    raise typer.Exit(0 if record.result.complete else 1)


def _scanner_name(config: dict[str, object]) -> str:
    if config["scanner"] == "oracle":
        return "oracle (simulated ground truth)"
    return f"detector '{config.get('detector', 'torch')}'" + (" (the sim's ground truth boxes)"
                                                               if config.get("detector") == "oracle" else "")
