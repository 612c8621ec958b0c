"""``egrap bench``: trials of the closed-loop teardown per device family, in parallel, summed up as
the analogues of the paper's Tables 1, 3, 4 and 5 plus the schedule quality (docs/bench.md).

Every figure is simulated. The output folder (``--out``, default ``bench/<time>``, new or empty)
holds ``bench.md``, ``bench.json`` and ``runs/<trial>/<condition>/``, each teardown's run folder.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import typer

from egrap.bench.default_faults import DEFAULT_FAULTS
from engine.defaults import DEFAULT_CELL
from engine.errors import UsageError

FAULT_HELP = f"Fault rate name=rate, repeatable; replaces the default set (sim: {' '.join(DEFAULT_FAULTS['sim'])})."


def bench(
    pack: str = typer.Option("hdd_3_5", "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    devices: list[str] = typer.Option([], "--devices", help="Device families (models of the pack), comma-separated "
                                                            "or repeated; default: every model of the pack."),
    trials: int = typer.Option(10, "--trials", help="Trials per family (the paper ran 10)."),
    seed: int = typer.Option(1, "--seed", help="Bench seed: every trial's seed is derived from it, so a bench "
                                               "repeats exactly."),
    fault: list[str] = typer.Option([], "--fault", help=FAULT_HELP),
    no_faults: bool = typer.Option(False, "--no-faults", help="Inject no faults at all."),
    executor: str = typer.Option("sim", "--executor", help="sim or kinematic (no physics: no coarse-only "
                                                           "runs and no detection pass)."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name."),
    views: int = typer.Option(2, "--views", help="Detection views per layer of each trial (0: no Table 1)."),
    detector: str = typer.Option("torch", "--detector", help="Detector scored for Table 1 (torch: the shipped "
                                                             "one; oracle: the sim's truth, labelled so)."),
    scanner: str = typer.Option("oracle", "--scanner", help="What the teardowns see through: oracle (the sim's "
                                                            "truth, labelled so; a tenth of the cost) or detector "
                                                            "(egrap teardown's default: the pack's learned one)."),
    align: str | None = typer.Option(None, "--align", help="How the sim measures the teardowns' fine alignment: "
                                                           "truth (the sim's truth plus noise, the bench's default) "
                                                           "or image (the micro-camera frame, egrap teardown's)."),
    workers: int = typer.Option(0, "--workers", help="Worker processes (default: the CPU count)."),
    out: Path | None = typer.Option(None, "--out", help="Output folder, new or empty (default: bench/<time>)."),
    ray: str | None = typer.Option(None, "--ray", help="Run the trials as Ray tasks on the cluster at this "
                                                       "address, or 'local' to start one in this process."),
) -> None:
    """Run trials of the teardown per device family and write the paper's tables (simulated)."""
    from egrap.bench.run import run_bench  # the teardown, the sim and perception load only here
    from egrap.bench.spec import make_spec

    if fault and no_faults:
        raise UsageError("--fault and --no-faults contradict each other: give one")
    families = [f.strip() for item in devices for f in item.split(",") if f.strip()]
    if devices and not families:
        raise UsageError("--devices names no family; give families of the pack (comma-separated), or leave "
                         "--devices out for every one")
    spec = make_spec(pack, families or None, trials, seed, [] if no_faults else (fault or None), executor, cell,
                     views, detector, scanner, align)
    count = workers or os.cpu_count() or 1
    if count < 1:
        raise UsageError(f"--workers must be at least 1, got {workers}")
    folder = out or Path("bench") / time.strftime("%Y%m%d-%H%M%S")
    typer.echo(f"bench: pack {spec.pack}, families {', '.join(spec.families)}, {spec.trials} trial(s) each, "
               f"seed {spec.seed}, faults {' '.join(spec.faults) or 'none'}, scanner {spec.scanner}"
               f"{', alignment ' + spec.align if spec.align else ''}, "
               f"{'Ray ' + ray if ray else f'{count} worker process(es)'} (simulated)", err=True)
    data = run_bench(spec, folder, count, ray)
    overall = data["tables"]["completion"]["overall"]
    typer.echo(f"complete with recovery: {overall['recovery']['successes']} of {overall['recovery']['trials']}; "
               f"without: {overall['no_recovery']['successes']} of {overall['no_recovery']['trials']} (simulated)")
    typer.echo(f"bench folder: {folder} (bench.md, bench.json)")
