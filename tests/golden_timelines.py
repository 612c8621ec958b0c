"""Golden timelines: the scheduler's and the closed loop's runs on fixed inputs, recorded once.

A restructure of the scheduler or the loop must not change what they do: the same scene, cell,
faults and seed give the same intervals, to the microsecond. ``tests/test_golden_timelines.py``
re-runs every case here and compares it with ``tests/data/golden/timelines.json``. After a change
that is *meant* to change behaviour, re-record on purpose and say why in the commit:

    python -m tests.golden_timelines --write
"""
from __future__ import annotations

import argparse
import json
import random
from collections.abc import Callable, Iterator
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import Any

from egrap.scene_generators.random_hdd import random_scene
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.loop.teardown import run_teardown
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import Interval
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.pilot import plan_order
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from executors.kinematic.executor import KinematicSettings, parse_fault_rates
from executors.kinematic.scanner import KinematicOracleScanner
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model

GOLDEN = Path(__file__).parent / "data" / "golden" / "timelines.json"
REPO = Path(__file__).resolve().parent.parent
FAULTS = ("failed_engagement=0.2", "slip=0.1", "lost_suction=0.15", "resistance_stop=0.1")
LAPTOP_CELL = REPO / "device_packs" / "cells" / "laptop_cell.yaml"

Case = Callable[[], list[Interval]]


def _executor(cell: Cell, seed: int, faults: tuple[str, ...]) -> KinematicExecutor:
    executor = KinematicExecutor(KinematicSettings(seed=seed, faults=parse_fault_rates(faults)))
    executor.setup(cell)
    return executor


def _scheduled(pack: Pack, cell: Cell, scene: Scene, seed: int, faults: tuple[str, ...],
               planned: bool = False) -> list[Interval]:
    """``scene`` scheduled on the kinematic executor; ``planned``: following the rollout planner's order."""
    order = plan_order(pack, cell, scene, lambda: _executor(cell, 0, ())) if planned else None
    executor = _executor(cell, seed, faults)
    with executor:
        return list(Scheduler(pack, cell, executor, order=order.ranks if order else None).run(scene).intervals)


def _teardown(pack: Pack, cell: Cell, device: str, seed: int, faults: tuple[str, ...]) -> list[Interval]:
    truth = ground_truth_scene(load_device_model(device, pack), pack, cell)
    executor = _executor(cell, seed, faults)
    executor.load_device(pack, truth.instances)
    with executor:
        return list(run_teardown(pack, cell, executor, KinematicOracleScanner(executor)).intervals)


def cases() -> Iterator[tuple[str, Case]]:
    """Every golden case by name: shipped scenes of both packs, random HDD scenes, kinematic teardowns;
    each fault-free and with faults."""
    hdd, cell = load_pack("hdd_3_5"), load_cell()
    laptop, laptop_cell = load_pack("laptop_14"), load_cell(LAPTOP_CELL)
    for pack, pack_cell in ((hdd, cell), (laptop, laptop_cell)):
        for path in sorted((REPO / "device_packs" / pack.name / "scenes").glob("*.yaml")):
            scene = load_scene(path, pack)
            for seed, faults in ((0, ()), (3, FAULTS)):
                name = f"schedule/{pack.name}/{path.stem}/{'faults' if faults else 'clean'}"
                yield name, partial(_scheduled, pack, pack_cell, scene, seed, faults)
    for stem in ("l1_lid", "l3_bottom"):
        scene = load_scene(REPO / "device_packs" / "hdd_3_5" / "scenes" / f"{stem}.yaml", hdd)
        yield f"planned/hdd_3_5/{stem}/faults", partial(_scheduled, hdd, cell, scene, 4, FAULTS, planned=True)
    rng = random.Random(2512)
    for i, kind in enumerate(("stray", "two_actuators", "stacked", "missing", "shifted", "rotated", "mixed", "mixed")):
        scene = random_scene(rng, kind, rng.randint(4, 20))
        yield (f"schedule/hdd_3_5/random_{i}_{kind}/faults",
               partial(_scheduled, hdd, cell, scene, 10 + i, FAULTS))
    for device in ("seagate", "samsung", "western_digital"):
        for seed, faults in ((0, ()), (5, FAULTS)):
            yield (f"teardown/{device}/{'faults' if faults else 'clean'}",
                   partial(_teardown, hdd, cell, device, seed, faults))


def record(intervals: list[Interval]) -> list[dict[str, Any]]:
    """The intervals as JSON-ready dicts, times rounded to the microsecond, in start order."""
    rows = []
    for interval in sorted(intervals, key=lambda i: (i.start, i.arm, i.action)):
        row = asdict(interval)
        row["role"] = interval.role.value
        row["start"], row["end"] = round(interval.start, 6), round(interval.end, 6)
        if interval.stopped_at is not None:
            row["stopped_at"] = [round(v, 6) for v in interval.stopped_at]
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write", action="store_true", help=f"re-record {GOLDEN.relative_to(REPO)}")
    args = parser.parse_args()
    golden = {name: record(case()) for name, case in cases()}
    if args.write:
        GOLDEN.write_text(json.dumps(golden, indent=1) + "\n")
    print(f"{len(golden)} cases, {sum(map(len, golden.values()))} intervals"
          + (f", written to {GOLDEN}" if args.write else ""))


if __name__ == "__main__":
    main()
