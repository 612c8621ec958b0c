"""``egrap teardown``: the closed loop on a whole device, with its run folder.

By default the sim executor, headless, the oracle scanner (simulated ground truth; the learned
detector plugs in as another Scanner), a random device family of the pack and a random seed, both
printed so the run can be repeated. A line per finished action goes to stderr as it runs. The run
folder holds the journal (appended and fsync'd line by line), and, written whole at the end,
report.json, timeline.json, gantt.png, one DOT graph per layer and teardown.log.
``--resume RUN_DIR`` continues a run that was killed, from its journal.
"""
from __future__ import annotations

import json
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

from egrap.teardown_report import layer_dot, summary, summary_table
from engine.actions import Action
from engine.atomic_file import write_text_atomic
from engine.cell import DEFAULT_CELL, check_pack_against_cell, load_cell
from engine.errors import EgrapError, UsageError
from engine.executor import Executor, Outcome
from engine.journal import JOURNAL_NAME, JOURNAL_VERSION, Journal, read_journal
from engine.loop import Listeners, TeardownResult, run_teardown
from engine.pack_loader import load_pack
from engine.pack_model import Pack
from engine.scanner import RunListener, Scanner
from engine.sides import sides_in_order
from engine.suggest import did_you_mean
from engine.timeline import save_timeline
from executors.kinematic import KinematicExecutor
from executors.kinematic.executor import KinematicSettings, parse_fault_rates
from executors.kinematic.scanner import KinematicOracleScanner
from executors.sim import SimExecutor
from sim.faults import SimFaults
from sim.ground_truth import ground_truth_scene
from sim.model import available_models, load_device_model
from sim.scanner import OracleScanner

EXECUTORS = ("sim", "kinematic")
SCANNERS = ("oracle",)


class Progress(RunListener):
    """A line per finished action (and per re-open, recovery, turn) on stderr, kept for the log."""

    def __init__(self, offset: float = 0.0, echo: Callable[[str], None] | None = None):
        self.offset = offset
        self.lines: list[str] = []
        self.echo = echo or (lambda line: print(line, file=sys.stderr, flush=True))
        self.done = 0

    def _say(self, at: float, text: str) -> None:
        line = f"[{at + self.offset:8.1f} s sim] {text}"
        self.lines.append(line)
        self.echo(line)

    def finished(self, action: Action, outcome: Outcome) -> None:
        result = "ok" if outcome.success else f"FAILED {outcome.reason.value}: {outcome.detail}"  # type: ignore[union-attr]
        self._say(outcome.finished_at, f"{outcome.arm:<13} {action.id:<40} {result}")

    def removed(self, part_id: str, at: float) -> None:
        self.done += 1

    def turned(self, side: str, at: float) -> None:
        self._say(at, f"device turned over: side '{side}' up")

    def seen(self, parts: Any, at: float) -> None:
        self._say(at, f"scan: {len(parts)} new part{'s' * (len(parts) != 1)}: {', '.join(p.id for p in parts)}")

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self._say(at, f"re-opened {part_id}: {why}")

    def recovered(self, part_id: str, how: str, at: float) -> None:
        self._say(at, f"recovery: {how}")

    def vanished(self, part_id: str, at: float) -> None:
        self._say(at, f"{part_id} is no longer seen: out of the graph")


def _executor(config: dict[str, Any], pack: Pack, cell: Any) -> tuple[Executor, Scanner]:
    """The executor and scanner a run's config names, set up with the device loaded."""
    model = load_device_model(config["device"], pack)
    if config["executor"] == "sim":
        sim = SimExecutor(config["device"], seed=config["seed"], faults=SimFaults.parse(config["faults"]),
                          gui=config["gui"])
        sim.setup(cell)
        sim.load_device(pack, ())  # the world is the whole model; the loop learns it by scanning
        return sim, OracleScanner(lambda: sim.world, pack)
    kinematic = KinematicExecutor(KinematicSettings(seed=config["seed"], faults=parse_fault_rates(config["faults"])))
    kinematic.setup(cell)
    kinematic.load_device(pack, ground_truth_scene(model, pack, cell).instances)  # the device's truth
    return kinematic, KinematicOracleScanner(kinematic)


def teardown(
    pack: str = typer.Option("hdd_3_5", "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    device: str | None = typer.Option(None, "--device", help="Device model (family) of the pack; default: "
                                                             "one drawn at random by the seed."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the run (default: random, printed)."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name."),
    executor: str = typer.Option("sim", "--executor", help=f"One of {', '.join(EXECUTORS)}."),
    fault: list[str] = typer.Option([], "--fault", help="Simulated fault rate, e.g. vacuum_leak=0.2 (sim) "
                                                        "or failed_engagement=0.1 (kinematic); repeatable."),
    gui: bool = typer.Option(False, "--gui", help="Open the sim's window."),
    scanner: str = typer.Option("oracle", "--scanner", help="What sees the parts: oracle (simulated ground "
                                                            "truth); the learned detector comes later."),
    run_dir: Path | None = typer.Option(None, "--run-dir", help="Run folder to create (default: "
                                                                "runs/<time>-<device>-s<seed>)."),
    resume: Path | None = typer.Option(None, "--resume", help="Continue the killed run in this run folder."),
) -> None:
    """Take a device apart in the closed loop: scan, plan, run both arms, re-scan, until it is empty."""
    if resume is not None:
        run_folder, state = resume, read_journal(resume / JOURNAL_NAME)
        if state.ended is not None and state.ended.get("result") == "complete":
            raise UsageError(f"run {resume} is complete; nothing to resume")
        config = state.config
    else:
        state = None
        config = _new_config(pack, device, seed, cell, executor, fault, gui, scanner)
        run_folder = run_dir or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{config['device']}-s{config['seed']}"
        if run_folder.exists() and any(run_folder.iterdir()):
            raise UsageError(f"run folder {run_folder} is not empty; pick another --run-dir or --resume it")
        run_folder.mkdir(parents=True, exist_ok=True)
    typer.echo(f"teardown: pack {config['pack']}, device {config['device']}, seed {config['seed']}, "
               f"executor {config['executor']}, scanner {config['scanner']} (simulated)"
               f"{', resuming ' + str(run_folder) if state else ''}", err=True)
    the_pack, the_cell = load_pack(config["pack"]), load_cell(config["cell"])
    misfits = check_pack_against_cell(the_pack, the_cell)
    if misfits:
        raise EgrapError(f"pack '{the_pack.name}' does not fit cell '{the_cell.name}':\n  "
                         + "\n  ".join(m for _, m in misfits))
    offset = state.offset if state else 0.0
    journal = Journal(run_folder / JOURNAL_NAME, offset).open()
    progress = Progress(offset)
    backend, the_scanner = _executor(config, the_pack, the_cell)
    try:
        if state is None:
            journal.write("run", version=JOURNAL_VERSION, config=config, side=sides_in_order(the_pack)[0])
        journal.write("session", offset=offset, resumed=state is not None,
                      interrupted=sorted(state.in_flight.values()) if state else [])
        try:
            result = run_teardown(the_pack, the_cell, backend, the_scanner,
                                  listener=Listeners(journal, progress), resume=state)
        except KeyboardInterrupt:
            journal.write("end", result={"result": "interrupted"})
            write_text_atomic(run_folder / "teardown.log", "\n".join(progress.lines) + "\ninterrupted\n")
            typer.echo(f"interrupted: both arms stopped; the record is in {run_folder} "
                       f"(egrap teardown --resume {run_folder})", err=True)
            raise
        struck = list(backend.world.dice.struck) if isinstance(backend, SimExecutor) and backend.world else []
        data = summary(the_pack, result, struck)
        journal.write("end", result={k: data[k] for k in ("result", "makespan_s", "parts_removed")})
    finally:
        journal.close()
        backend.shutdown()
    _write_folder(run_folder, the_pack, the_cell, config, result, data, progress)
    typer.echo(summary_table(data, result.run.simulated))
    typer.echo(f"run folder: {run_folder}")
    raise typer.Exit(0 if result.complete else 1)


def _new_config(pack: str, device: str | None, seed: int | None, cell: str, executor: str, fault: list[str],
                gui: bool, scanner: str) -> dict[str, Any]:
    if executor not in EXECUTORS:
        raise UsageError(f"no executor '{executor}' for a teardown{did_you_mean(executor, list(EXECUTORS))} "
                         f"(executors: {', '.join(EXECUTORS)})")
    if scanner not in SCANNERS:
        raise UsageError(f"no scanner '{scanner}'{did_you_mean(scanner, list(SCANNERS))} (scanners: "
                         f"{', '.join(SCANNERS)}; the learned detector is not wired in yet)")
    if gui and executor != "sim":
        raise UsageError("--gui opens the sim's window: it needs --executor sim")
    the_pack = load_pack(pack)
    seed = random.SystemRandom().randrange(2**31) if seed is None else seed
    models = available_models(the_pack)
    if not models:
        raise UsageError(f"pack '{the_pack.name}' has no device models to take apart in simulation")
    device = device or random.Random(seed).choice(sorted(models))
    SimFaults.parse(fault) if executor == "sim" else parse_fault_rates(fault)  # a bad fault is refused now
    return {"pack": pack, "device": device, "seed": seed, "cell": cell, "executor": executor,
            "faults": list(fault), "gui": gui, "scanner": scanner}


def _write_folder(folder: Path, pack: Pack, cell: Any, config: dict[str, Any], result: TeardownResult,
                  data: dict[str, Any], progress: Progress) -> None:
    """report.json, timeline.json, gantt.png, graph_<layer>.dot and teardown.log, each written whole."""
    kind = "simulated" if result.run.simulated else "measured"
    report = {"simulated": result.run.simulated, "scanner": result.seen.source, "config": config, **data,
              "removed": list(result.removed)}
    write_text_atomic(folder / "report.json", json.dumps(report, indent=2))
    save_timeline(folder / "timeline.json", result.intervals,
                  {"pack": pack.name, "cell": cell.name, "scene": result.seen.source, "executor": config["executor"],
                   "simulated": result.run.simulated, "complete": result.complete, "audit": result.audit.summary()})
    from egrap.gantt import draw_gantt  # matplotlib loads only here

    draw_gantt(result.intervals, list(cell.arms), folder / "gantt.png",
               f"{pack.name}: teardown of {config['device']} (seed {config['seed']}), makespan "
               f"{result.makespan / 60:.1f} min ({kind})")
    removed = set(result.removed)
    for layer in pack.layers:
        write_text_atomic(folder / f"graph_{layer.name}.dot",
                          layer_dot(pack, layer.name, result.seen.instances, result.run.edges, removed))
    write_text_atomic(folder / "teardown.log", "\n".join(progress.lines) + "\n" + summary_table(data, True) + "\n")
