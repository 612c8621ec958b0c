"""``egrap teardown``: the closed loop on a whole device, with its run folder.

By default the sim executor, headless, the learned detector on the sim's RGB-D camera as the scanner
(``--scanner oracle``: the sim's ground truth, labelled so) with fine alignment measured from the
micro-camera frame (``--align truth``: the sim's truth plus noise, labelled so), a random device
family of the pack and a random seed, both printed so the run can be repeated. On a terminal a live
display (rich) shows the run; otherwise (a pipe, CI, ``--no-live``) a line per finished action goes
to stderr. The run folder holds the
journal (appended and fsync'd line by line), and, written whole at the end, report.json,
timeline.json, gantt.png, the part graph per layer (DOT and PNG) and teardown.log.
``--resume RUN_DIR`` continues a run that was killed or interrupted, from its journal.
"""
from __future__ import annotations

import sys
from contextlib import nullcontext
from pathlib import Path

import typer

from egrap.perception_cli import comma_names
from engine.defaults import DEFAULT_CELL
from engine.errors import UsageError


def teardown(
    pack: str = typer.Option("hdd_3_5", "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    device: str | None = typer.Option(None, "--device", help="Device model (family) of the pack; default: "
                                                             "one drawn at random by the seed."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the run (default: random, printed)."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name."),
    executor: str = typer.Option("sim", "--executor", help="Any registered executor (egrap executors lists "
                                                           "them, plugins included)."),
    fault: list[str] = typer.Option([], "--fault", help="Simulated fault rate, e.g. vacuum_leak=0.2 (sim) "
                                                        "or failed_engagement=0.1 (kinematic); repeatable."),
    gui: bool = typer.Option(False, "--gui", help="Open the sim's window."),
    scanner: str | None = typer.Option(None, "--scanner", help="What sees the parts: detector (the RGB-D camera "
                                                               "through --detector; the default with --executor "
                                                               "sim) or oracle (simulated ground truth; the "
                                                               "default on any other executor)."),
    detector: str = typer.Option("torch", "--detector", help="With --scanner detector: any registered detector: "
                                                             "torch (the learned one), onnx (--weights and "
                                                             "--labels), oracle (the sim's ground truth boxes, "
                                                             "labelled so) or a plugin."),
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
    run_dir: Path | None = typer.Option(None, "--run-dir", help="Run folder to create (default: "
                                                                "runs/<time>-<device>-s<seed>)."),
    resume: Path | None = typer.Option(None, "--resume", help="Continue the killed run in this run folder."),
    live: bool | None = typer.Option(None, "--live/--no-live", help="The live display on stderr (default: when "
                                                                    "stderr is a terminal; else a line per action)."),
) -> None:
    """Take a device apart in the closed loop: scan, plan, run both arms, re-scan, until it is empty."""
    from egrap.live_display import display_for  # the run's modules (the sim, perception) load only here
    from egrap.teardown_progress import Progress
    from egrap.teardown_report import summary_table
    from egrap.teardown_run import alignment_source, default_run_folder, new_config, run_in_folder
    from engine.loop.journal import JOURNAL_NAME, read_journal
    from executors.registry import load_registry

    if resume is not None:
        run_folder, state = resume, read_journal(resume / JOURNAL_NAME)
        if state.ended is not None and state.ended.get("result") == "complete":
            raise UsageError(f"run {resume} is complete; nothing to resume")
        config = state.config
    else:
        state = None
        config = new_config(pack, device, seed, cell, executor, fault, gui, scanner, coarse_only,
                            detector=detector, weights=str(weights) if weights else None, align=align,
                            labels=comma_names(labels) if labels else None)
        run_folder = run_dir or default_run_folder(config)
        if run_folder.exists() and any(run_folder.iterdir()):
            raise UsageError(f"run folder {run_folder} is not empty; pick another --run-dir or --resume it")
    aligned = alignment_source(config)
    simulated = load_registry().get(config["executor"]).simulated
    typer.echo(f"teardown: pack {config['pack']}, device {config['device']}, seed {config['seed']}, "
               f"executor {config['executor']}, scanner {_scanner_name(config)}"
               f"{', fine alignment ' + aligned if aligned else ' (simulated)' if simulated else ''}"
               f"{', resuming ' + str(run_folder) if state else ''}", err=True)
    display = display_for(config, state) if (sys.stderr.isatty() if live is None else live) else None
    progress = Progress(state.offset if state else 0.0, echo=display.line if display else None)
    try:
        with display or nullcontext():
            record = run_in_folder(config, run_folder, progress, state, *([display] if display else []))
    except KeyboardInterrupt:
        typer.echo(f"interrupted: both arms stopped; the record is in {run_folder} "
                   f"(egrap teardown --resume {run_folder})", err=True)
        raise
    typer.echo(summary_table(record.data, record.result.run.simulated))
    typer.echo(f"run folder: {run_folder}")
    raise typer.Exit(0 if record.result.complete else 1)


def _scanner_name(config: dict[str, object]) -> str:
    if config["scanner"] == "oracle":
        return "oracle (simulated ground truth)"
    return f"detector '{config.get('detector', 'torch')}'" + (" (the sim's ground truth boxes)"
                                                               if config.get("detector") == "oracle" else "")
