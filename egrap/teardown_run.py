"""One teardown run into its run folder: the run's config, the executor and scanner it names, the
loop with its journal, and the folder written at the end. ``egrap teardown`` and ``egrap bench``
both run through here.

A config is a plain dict (it is journaled as is, so ``--resume`` rebuilds the run from it): pack,
cell, device, seed, executor, faults, gui, scanner, coarse_only, recovery (False: no retries and no
re-scan recoveries, the bench's baseline; a config without it recovers), and for the detector scanner
detector (any registered one: ``torch``, ``onnx``, ``oracle``, a plugin), weights and labels (its
options, where given); align (``image``: fine alignment measured from the
micro-camera frame, the default; ``truth``: the sim's truth plus noise, labelled so in the header and
the report's ``fine_alignment``); record (the detector scanner only: a camera session folder that every
frame its scans take is saved into, ``egrap/perception/camera_session.py``; a resumed run goes on
adding to it).
"""
from __future__ import annotations

import json
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from egrap.journal_result import result_from_journal
from egrap.perception.backends import check_detector, make_detector
from egrap.perception.registry import DEFAULT_DETECTOR
from egrap.run_frames import FrameKeeper, KeepingCamera, KeepingLocator
from egrap.stop_signals import StopSignal
from egrap.teardown_progress import Progress
from egrap.teardown_report import (
    NOT_JUDGED,
    LayerStarts,
    layer_dot,
    run_stretches,
    summary,
    summary_table,
    verdict_from_report,
)
from engine.atomic_file import write_text_atomic
from engine.audit.time_use import SCANNING, WAITING
from engine.cell.loader import check_pack_against_cell, load_cell
from engine.cell.model import Cell
from engine.defaults import DEFAULT_CELL
from engine.errors import EgrapError, UsageError
from engine.loop.journal import JOURNAL_NAME, JOURNAL_VERSION, Journal, JournalState, cut_torn_tail, read_journal
from engine.loop.teardown import Listeners, Rebuilds, TeardownResult, run_teardown
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.camera import Camera
from engine.protocols.executor import Executor
from engine.protocols.plugins import options_for
from engine.protocols.scanner import RunListener, Scanner
from engine.records import save_timeline
from engine.scene.sides import sides_in_order
from engine.suggest import did_you_mean
from executors.kinematic import KinematicExecutor
from executors.kinematic.device import Fastening
from executors.kinematic.scanner import KinematicOracleScanner, TruthScanner
from executors.registry import load_registry
from executors.sim import SimExecutor
from sim.ground_truth import ground_truth_scene
from sim.model import available_models, draw_model, is_model_path, load_device_model
from sim.scanner import OracleScanner
from sim.world import SimSettings

SCANNERS = ("detector", "oracle")
FIRST_RUN = ("speed_scale", "step", "rehearse")  # a first run on a real cell: the xarm executor's options
ALIGNMENTS = ("image", "truth")  # fine alignment from the micro-camera frame, or the sim's truth plus noise
DEFAULT_ALIGNMENT = "image"
ALIGNMENT_SOURCES = {"image": "measured from the micro-camera frame (simulated)",
                     "truth": "the sim's truth plus noise (simulated ground truth, not measured)"}


def new_config(pack: str, device: str | None, seed: int | None, cell: str | None, executor: str, faults: list[str],
               gui: bool = False, scanner: str | None = None, coarse_only: bool = False,
               recovery: bool = True, detector: str | None = None, weights: str | None = None,
               align: str | None = None, labels: list[str] | None = None,
               record: str | None = None,
               first_run: dict[str, Any] | None = None) -> dict[str, Any]:
    """A checked config for a new run: a random seed and a device drawn by it where none is given; the
    executor and detector any registered one, the scanner by default the learned detector on a sim
    executor's camera and the oracle on any other, the detector by default the one the pack names
    (else the shipped one), the cell by default the one the pack names (else the paper's testbed).
    ``first_run``: the real cell's ``speed_scale``, ``step`` and ``rehearse`` where given (kept in the
    config only when set; refused by an executor that does not take them).
    See the module docstring for the fields."""
    kind = load_registry().get(executor)  # a usage error names the registered ones
    on_sim = issubclass(kind, SimExecutor)
    scanner = ("detector" if on_sim else "oracle") if scanner is None else scanner
    if scanner not in SCANNERS:
        raise UsageError(f"no scanner '{scanner}'{did_you_mean(scanner, list(SCANNERS))} (scanners: "
                         f"{', '.join(SCANNERS)})")
    if scanner == "detector" and not on_sim:
        raise UsageError("--scanner detector looks through the sim's RGB-D camera: it needs --executor sim")
    the_pack = load_pack(pack)
    if scanner == "detector":
        named = the_pack.detector if detector is None else None  # the pack's, unless --detector names one
        if named is not None:
            if weights is None and named.weights is not None and not Path(named.weights).is_file():
                raise UsageError(f"pack '{the_pack.name}' names its detector's weights {named.weights}: no such "
                                 f"file (the pack's 'detector: weights' is relative to its folder)")
            detector, weights, labels = named.backend, weights or named.weights, labels or list(named.labels) or None
        detector = detector or DEFAULT_DETECTOR
        check_detector(detector, {"weights": weights, "labels": labels})
    elif detector is not None or weights is not None or labels or record is not None:
        raise UsageError("--detector, --weights, --labels and --record are the detector scanner's (what it sees "
                         "with, where its frames are kept): they need --scanner detector")
    if record is not None and Path(record).exists() and (not Path(record).is_dir() or any(Path(record).iterdir())):
        raise UsageError(f"--record {record}: not an empty folder; a camera session is recorded into a new one")
    if align is not None and align not in ALIGNMENTS:
        raise UsageError(f"no fine alignment '{align}'{did_you_mean(align, list(ALIGNMENTS))} "
                         f"(alignments: {', '.join(ALIGNMENTS)})")
    for given, option in ((align is not None, "--align chooses how the sim measures fine alignment"),
                          (gui, "--gui opens the sim's window"),
                          (coarse_only, "--coarse-only skips the sim's fine alignment on the micro-camera")):
        if given and not on_sim:
            raise UsageError(f"{option}: it needs --executor sim")
    if weights is not None and not Path(weights).is_file():
        raise UsageError(f"--weights {weights}: no such file")
    seed = random.SystemRandom().randrange(2**31) if seed is None else seed
    cell = cell or the_pack.cell or DEFAULT_CELL
    device = _checked_device(device, the_pack) if device is not None else draw_model(the_pack, seed)
    config = {"pack": pack, "device": device, "seed": seed, "cell": cell, "executor": executor,
              "faults": list(faults), "gui": gui, "scanner": scanner, "coarse_only": coarse_only, "recovery": recovery,
              **({"align": align or DEFAULT_ALIGNMENT} if on_sim else {}),
              **({"detector": detector, "weights": weights} if scanner == "detector" else {}),
              **({"labels": list(labels)} if labels else {}),
              **({"record": str(Path(record).resolve())} if record is not None else {}),
              **{k: v for k, v in (first_run or {}).items() if v not in (None, False)}}
    kind.from_options(_executor_options(kind, config))  # a bad fault or an option it does not take: refused now
    return config


def _checked_device(device: str, pack: Pack) -> str:
    """``--device`` checked now: one of the pack's models by name, or a model file (kept as an absolute
    path, so a resumed run finds it from anywhere), validated against the pack."""
    if is_model_path(device):
        load_device_model(device, pack)  # a missing or invalid file is refused before the run
        return str(Path(device).resolve())
    models = available_models(pack)
    if device not in models:
        raise UsageError(f"pack '{pack.name}' has no device model '{device}'{did_you_mean(device, list(models))} "
                         f"(models: {', '.join(sorted(models)) or 'none'}; or give a model file's path)")
    return device


def device_name(config: dict[str, Any]) -> str:
    """The run's device as a short name: a model file's stem, else the model's name."""
    return Path(config["device"]).stem if is_model_path(config["device"]) else str(config["device"])


def _executor_options(kind: type[Executor], config: dict[str, Any]) -> dict[str, Any]:
    """What a run gives its executor: the faults and --gui the user asked for (refused by one that
    does not take them), the run's seed and device to one that takes them."""
    first_run = {k: config[k] for k in FIRST_RUN if k in config}
    return options_for(kind.options, {"faults": config["faults"], "gui": config["gui"], **first_run},
                       {"seed": config["seed"], "device": config["device"]})


def alignment_source(config: dict[str, Any]) -> str | None:
    """What the run's fine alignment measured from, as its report and header say it (None: no sim)."""
    if not issubclass(load_registry().get(config["executor"]), SimExecutor):
        return None
    if config.get("coarse_only"):
        return "none (coarse only: the bit seats at the coarse pose)"
    return ALIGNMENT_SOURCES[str(config.get("align", "truth"))]


def default_run_folder(config: dict[str, Any]) -> Path:
    return Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{device_name(config)}-s{config['seed']}"


def build_executor(config: dict[str, Any], pack: Pack, cell: Cell, state: JournalState | None = None,
                   keeper: FrameKeeper | None = None) -> tuple[Executor, Scanner]:
    """The executor the run's config names, built through the registry and set up with the device
    loaded, and the scanner that sees it: on a sim, its camera through the detector (or the sim's
    truth); on any other executor, the device model's ground truth (the kinematic executor's own,
    which knows what is gone and what was undone in place, and holds parts by the model's relations).
    A resumed run's ``state`` gives the detector scanner the parts (and
    ids) its journal saw; ``keeper`` keeps the frames the sim's cameras take (scans, fine alignment)."""
    kind = load_registry().get(config["executor"])
    backend = kind.from_options(_executor_options(kind, config))
    try:
        if isinstance(backend, SimExecutor):
            return backend, _sim_scanner(backend, config, pack, cell, state, keeper)
        backend.setup(cell)
        model = load_device_model(config["device"], pack)
        truth = ground_truth_scene(model, pack, cell).instances
        if isinstance(backend, KinematicExecutor):  # the device's truth, held as the model's relations say
            backend.load_device(pack, truth, Fastening.of_model(model))
            return backend, KinematicOracleScanner(backend)
        backend.load_device(pack, truth)  # the device's truth
        return backend, TruthScanner(pack, truth, state.removed if state else ())
    except BaseException:
        backend.shutdown()
        raise


def _sim_scanner(sim: SimExecutor, config: dict[str, Any], pack: Pack, cell: Cell,
                 state: JournalState | None, keeper: FrameKeeper | None) -> Scanner:
    """Set the sim up with the device (the world is the whole model; the loop learns it by scanning)
    and fine alignment as the config asks; the scanner on its camera, through a detector that can
    report every label of the pack (one that cannot is refused here, before the run); ``keeper`` is
    handed every frame the camera and fine alignment take."""
    from egrap.perception.fine_align import MicroCameraLocator  # OpenCV (and the detector's torch): the sim's only
    from egrap.perception.loop_scanner import DetectorScanner
    from egrap.perception.pack_classes import for_pack
    from egrap.perception.session_camera import RecordingCamera
    from egrap.perception.sim_views import RGBD, label_map
    from executors.sim.camera import SimCamera

    sim.settings = SimSettings(coarse_only=bool(config.get("coarse_only", False)))
    locator = MicroCameraLocator() if config.get("align") == "image" else None
    sim.recess_locator = KeepingLocator(locator, keeper) if locator is not None and keeper is not None else locator
    sim.setup(cell)
    sim.load_device(pack, ())
    if config.get("scanner") != "detector":
        return OracleScanner(lambda: sim.world, pack)
    assert sim.world is not None
    weights = config.get("weights")
    detector = make_detector(str(config.get("detector", DEFAULT_DETECTOR)), weights=Path(weights) if weights else None,
                             labels=config.get("labels"), label_of_body=label_map(sim.world), seed=int(config["seed"]))
    camera: Camera = SimCamera(sim, RGBD)
    if keeper is not None:
        camera = KeepingCamera(camera, keeper)
    if config.get("record"):
        camera = RecordingCamera(camera, Path(config["record"]), resumed=state is not None)
    return DetectorScanner(sim, for_pack(detector, pack), pack, camera=camera, known=state.seen if state else None,
                           removed=state.removed if state else ())


# told as the figures at a run's end are drawn: (drawn so far, how many in all, the file drawn now)
FigureProgress = Callable[[int, int, str], None]

# the report's figures kept in the journal's ``end`` record
ENDED = ("result", "makespan_s", "parts_removed", "scans", "faults_struck", "verdict")


@dataclass(frozen=True)
class RunRecord:
    """A finished run: the loop's result, the report's figures (``summary``) and the whole report
    (what report.json holds)."""

    result: TeardownResult
    data: dict[str, Any]
    folder: Path
    report: dict[str, Any]


def run_in_folder(config: dict[str, Any], folder: Path, progress: Progress, state: JournalState | None = None,
                  *extra: RunListener, drawings: bool = True, durable: bool = True, frames: bool = True,
                  figures: FigureProgress | None = None,
                  after_record: Callable[[int], None] | None = None) -> RunRecord:
    """Run the teardown ``config`` names (or resume the one ``state`` records) with its journal in
    ``folder``; write the folder's report, timeline, Gantt chart, graphs and log at the end, telling
    ``figures`` as each drawing is made. The journal's lines are synced each where the device
    outlives the process, else once at the end; ``durable=False``: at the end whatever the executor
    (a scratch folder: see Journal). A KeyboardInterrupt stops the run with the record kept
    (journal ``end``: interrupted, the log). ``frames``: keep the camera frames the run takes in
    ``folder``/frames (``egrap/run_frames.py``; a bench's scratch folder leaves them out).
    ``after_record`` is the journal's test-only hook (``engine.loop.journal.kill_after``)."""
    the_pack, the_cell = load_pack(config["pack"]), load_cell(config["cell"])
    misfits = check_pack_against_cell(the_pack, the_cell)
    if misfits:
        raise EgrapError(f"pack '{the_pack.name}' does not fit cell '{the_cell.name}':\n  "
                         + "\n  ".join(m for _, m in misfits))
    keeper = FrameKeeper(folder, load_registry().get(config["executor"]).simulated, state) if frames else None
    backend, scanner = build_executor(config, the_pack, the_cell, state, keeper)  # one that cannot serve: no record
    # a scanner told what is gone; the keeper after the journal, so its frames follow their scan's record
    listeners = (*extra, *([scanner] if isinstance(scanner, RunListener) else []), *([keeper] if keeper else []))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / JOURNAL_NAME
    if state is not None and state.torn_bytes:
        cut_torn_tail(path, state)  # before anything is appended: every line stays whole
    # each line synced where the device outlives the process (a real cell); one rebuilt from the
    # journal (the sim, the kinematic executor) dies with it: its lines are synced at the end
    journal = Journal(path, progress.offset, durable and not isinstance(backend, Rebuilds), after_record).open()
    if keeper is not None:
        keeper.journal = journal
    starts = LayerStarts(the_pack, list(state.seen.values()) if state else (), state.removed if state else ())
    earlier = _earlier_log(folder, state, f"resumed at {state.offset:.1f} s sim" if state else "")
    try:
        if state is None:
            journal.write("run", version=JOURNAL_VERSION, config=config, side=sides_in_order(the_pack)[0])
        elif state.torn_bytes:
            journal.write("cut", line=state.torn_line, bytes=state.torn_bytes)
        journal.write("session", offset=progress.offset, resumed=state is not None,
                      interrupted=sorted(state.in_flight.values()) if state else [])
        try:
            result = run_teardown(the_pack, the_cell, backend, scanner,
                                  listener=Listeners(journal, progress, starts, *listeners), resume=state,
                                  recovery=bool(config.get("recovery", True)), device=device_name(config))
            struck = list(backend.world.dice.struck) if isinstance(backend, SimExecutor) and backend.world else []
            record = read_journal(path)  # this session's record and every earlier one's
            data = summary(the_pack, list(the_cell.arms), result, struck, record)
        except KeyboardInterrupt as stop:
            _keep_interrupted(folder, journal, earlier, progress, backend, stop)
            raise
        journal.write("end", result={**{k: data[k] for k in ENDED}, "scanner": result.seen.source})
    finally:
        journal.close()
        backend.shutdown()
    report = _write_folder(folder, the_pack, the_cell, config, result, data, earlier, progress, starts, drawings,
                           record, figures)
    return RunRecord(result, data, folder, report)


def rebuild_in_folder(state: JournalState, folder: Path, progress: Progress) -> RunRecord:
    """Write the outputs of the ended run ``state`` records (its journal in ``folder``) from the
    journal alone: report, timeline, Gantt chart, graphs and log, as the run's end would have."""
    the_pack, the_cell = load_pack(state.config["pack"]), load_cell(state.config["cell"])
    result, data = journal_summary(state, the_pack, the_cell)
    earlier = _earlier_log(folder, state, "outputs rebuilt from the journal")
    report = _write_folder(folder, the_pack, the_cell, state.config, result, data, earlier, progress,
                           LayerStarts(the_pack, (), ()), drawings=True, record=state)
    return RunRecord(result, data, folder, report)


def journal_summary(state: JournalState, pack: Pack, cell: Cell) -> tuple[TeardownResult, dict[str, Any]]:
    """The result of the run ``state`` records and its report's figures, from the journal alone; the
    scanner, scans, faults and verdict are its ``end`` record's where it has one (a run killed before
    it ended has none: its verdict is the pack's expected counts against the parts it saw)."""
    config, ended = state.config, state.ended or {}
    simulated = load_registry().get(config["executor"]).simulated
    verdict = verdict_from_report(ended["verdict"]) if "verdict" in ended \
        else NOT_JUDGED if ended.get("result") in (None, "interrupted") else None
    result = result_from_journal(state, pack, cell, simulated, str(ended.get("scanner", config["scanner"])),
                                 int(ended.get("scans", 0)), verdict, device_name(config))
    struck = [(f["fault"], f["where"]) for f in ended.get("faults_struck", [])]
    return result, summary(pack, list(cell.arms), result, struck, state)


def run_report(config: dict[str, Any], result: TeardownResult, data: dict[str, Any]) -> dict[str, Any]:
    """What report.json holds: what was simulated, what saw, how fine alignment measured, the
    config, the summary's figures and the parts removed in order."""
    return {"simulated": result.run.simulated, "scanner": result.seen.source,
            "fine_alignment": alignment_source(config), "config": config, **data, "removed": list(result.removed)}


LOG_NAME = "teardown.log"


def _earlier_log(folder: Path, state: JournalState | None, taking_up: str) -> str:
    """What the log of a resumed run starts with: the earlier sessions' log (none after a SIGKILL)
    and the line ``taking_up`` saying where this session takes up; nothing for a new run."""
    if state is None:
        return ""
    log = folder / LOG_NAME
    before = log.read_text(encoding="utf-8") if log.is_file() else ""
    return f"{before}{taking_up}\n"


def _write_log(folder: Path, earlier: str, progress: Progress, ending: str) -> None:
    write_text_atomic(folder / LOG_NAME, earlier + "".join(f"{line}\n" for line in progress.lines) + ending + "\n")


def _keep_interrupted(folder: Path, journal: Journal, earlier: str, progress: Progress, backend: Executor,
                      stop: KeyboardInterrupt) -> None:
    """After Ctrl-C (or SIGTERM, SIGHUP): the journal's ``end`` record (interrupted, by which signal,
    and why the arms stopped) and the log."""
    journal.write("end", result={"result": "interrupted", "arms_stopped": backend.stop_reason,
                                 "signal": stop.name if isinstance(stop, StopSignal) else "SIGINT"})
    _write_log(folder, earlier, progress, "interrupted")


def missing_outputs(folder: Path, config: dict[str, Any]) -> list[str]:
    """The outputs of a run's end (``_write_folder``, drawings included) that ``folder`` lacks."""
    layers = [layer.name for layer in load_pack(config["pack"]).layers]
    names = ["report.json", "timeline.json", "gantt.png", *(f"graph_{name}.{ext}" for name in layers
                                                             for ext in ("dot", "png")), LOG_NAME]
    return [name for name in names if not (folder / name).is_file()]


def _write_folder(folder: Path, pack: Pack, cell: Cell, config: dict[str, Any], result: TeardownResult,
                  data: dict[str, Any], earlier: str, progress: Progress, starts: LayerStarts,
                  drawings: bool, record: JournalState, figures: FigureProgress | None = None) -> dict[str, Any]:
    """report.json, timeline.json, graph_<layer>.dot and teardown.log, each written whole; with
    ``drawings`` also gantt.png (its scans and waits from the journal ``record``) and
    graph_<layer>.png (and _start.png for a layer begun in this session): about a second each,
    which a bench of many runs leaves out. Returns the report."""
    simulated = result.run.simulated
    kind = "simulated" if simulated else "measured"
    report = run_report(config, result, data)
    write_text_atomic(folder / "report.json", json.dumps(report, indent=2))
    save_timeline(folder / "timeline.json", result.intervals,
                  {"pack": pack.name, "cell": cell.name, "scene": result.seen.source, "executor": config["executor"],
                   "simulated": simulated, "complete": result.complete, "audit": result.audit.summary()})
    removed = set(result.removed)
    edges = result.run.edges
    for layer in pack.layers:
        write_text_atomic(folder / f"graph_{layer.name}.dot",
                          layer_dot(pack, layer.name, result.seen.instances, edges, removed))
    if drawings:
        _draw(folder, pack, cell, config, result, starts, kind, record,
              figures or (lambda done, total, name: None))
    _write_log(folder, earlier, progress, summary_table(data, simulated))
    return report


def _draw(folder: Path, pack: Pack, cell: Cell, config: dict[str, Any], result: TeardownResult,
          starts: LayerStarts, kind: str, record: JournalState, figures: FigureProgress) -> None:
    """gantt.png (with the scans and waits ``record`` shows) and each layer's graph PNGs (at the end,
    and as the layer began), telling ``figures`` before each and once all are drawn."""
    from egrap.gantt import draw_gantt  # matplotlib loads only here
    from egrap.graph_png import draw_layer_graph, layer_graph

    run_name = f"{device_name(config)} (seed {config['seed']})"
    stretches = run_stretches(list(cell.arms), result.intervals, record)
    marks = [s for arm in stretches.values() for s in arm if s.kind in (SCANNING, WAITING)]
    removed, edges = set(result.removed), result.run.edges
    drawings: list[tuple[str, Callable[[], None]]] = [("gantt.png", partial(
        draw_gantt, result.intervals, list(cell.arms), folder / "gantt.png",
        f"{pack.name}: teardown of {run_name}, makespan {result.makespan / 60:.1f} min ({kind})", marks))]
    for layer in pack.layers:
        name = layer.name
        drawings.append((f"graph_{name}.png", partial(
            draw_layer_graph, layer_graph(pack, name, result.seen.instances, edges, removed),
            folder / f"graph_{name}.png", f"{pack.name}: layer {name} of {run_name} at the end ({kind})")))
        if name in starts.starts:
            parts, removed_then = starts.starts[name]
            drawings.append((f"graph_{name}_start.png", partial(
                draw_layer_graph, layer_graph(pack, name, parts, edges, set(removed_then)),
                folder / f"graph_{name}_start.png", f"{pack.name}: layer {name} of {run_name} as it began ({kind})")))
    for done, (file_name, draw) in enumerate(drawings):
        figures(done, len(drawings), file_name)
        draw()
    figures(len(drawings), len(drawings), "")
