"""Schedule quality on the second shipped pack: the laptop_14 full teardown on its cell.

Prints the simulated makespan, the lower bound (engine.audit.quality: travel no order can beat), their
ratio against the pack-format-2 target (within 1.10 of the bound), both arms' use and the
speed-up over one arm, for every scene of the pack. Checks (exit 1 when one fails): every run is
complete where the scene can be completed, the audit passes, and no makespan beats its bound.

Run from the repository root::

    .venv/bin/python benchmarks/bench_second_pack.py           # every scene of the pack
    .venv/bin/python benchmarks/bench_second_pack.py --smoke   # three of its scenes
"""
from __future__ import annotations

import argparse

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish
from engine.audit.checks import audit_run
from engine.audit.quality import measure_quality
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.scene.loader import load_scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor

PACK, CELL = "laptop_14", ROOT / "device_packs" / "cells" / "laptop_cell.yaml"
TARGET_RATIO = 1.10
STOPS_ON_PURPOSE = {"upside_down"}  # a safety rule ends this run by design
SMOKE_SCENES = ["full_teardown", "l1_base_cover", "l2_internals"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    args = parser.parse_args(argv)
    pack, cell = load_pack(PACK), load_cell(CELL)
    folder = ROOT / "device_packs" / PACK / "scenes"
    names = SMOKE_SCENES if args.smoke else sorted(p.stem for p in folder.glob("*.yaml"))
    print(f"eGRAP second pack: {PACK} on cell '{cell.name}', kinematic executor (makespans simulated)")
    print(f"{'scene':<16} {'makespan s':>10} {'bound s':>8} {'ratio':>6} {'target':>7} {'both %':>6} {'speed-up':>8}")
    failures: list[str] = []
    for name in names:
        scene = load_scene(folder / f"{name}.yaml", pack)
        executor = KinematicExecutor()
        executor.setup(cell)
        run = Scheduler(pack, cell, executor).run(scene)
        quality = measure_quality(run.intervals, run.edges, cell, run.moves)
        met = "met" if quality.ratio <= TARGET_RATIO else "MISSED"
        print(f"{name:<16} {quality.makespan:>10.1f} {quality.lower_bound:>8.1f} {quality.ratio:>6.3f} {met:>7} "
              f"{100 * quality.parallel_share:>6.0f} {quality.speedup:>7.2f}x")
        if not run.complete and name not in STOPS_ON_PURPOSE:
            failures.append(f"{name}: {run.summary()}")
        failures += [f"{name}: audit: {v.format()}" for v in audit_run(pack, scene, cell, run.intervals).violations]
        if quality.ratio < 1.0 - 1e-9:
            failures.append(f"{name}: makespan {quality.makespan:.1f} s beats the bound {quality.lower_bound:.1f} s")
    return finish(failures)


if __name__ == "__main__":
    raise SystemExit(main())
