"""Perception in the sim: detection speed of the default detector, detection metrics per family on
freshly rendered images, and the poses a scan of each layer perceives against the model's truth.

Printed: median (and 90th percentile) ms per 640 x 640 frame for the default ``torch`` detector on
one thread; precision, recall, mAP@0.5 and localisation error (px) per family (and the AP of each
class) on teardown views the detector never saw (seeds it was not trained on; ``--weights`` scores
another weights file, e.g. one trained with a family held out); and per model and layer the parts
found, missed and spurious, and the median and worst distance of a perceived part to its true pose
(one-to-one, same label, within 1 cm). Everything is simulated; the ``oracle`` rows (the sim's
ground truth through the same lifting and tracking) are labelled so.
Checks: 25 ms median per frame, mAP@0.5 >= 0.95 and <= 3 px per family, every part of every layer
found, median pose error <= 2 mm.

Run from the repository root::

    .venv/bin/python benchmarks/bench_perception.py                 # everything, a few minutes
    .venv/bin/python benchmarks/bench_perception.py --smoke         # speed and an L1 scan, seconds
    .venv/bin/python benchmarks/bench_perception.py --weights held_out.pt --families western_digital
"""
from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)
import numpy as np

from egrap.benchmark_checks import SMOKE_HELP, finish, nearest_rank
from egrap.perception.evaluate import evaluate, metrics_table
from egrap.perception.oracle import OracleDetector
from egrap.perception.scan import advance_to_layer, scan_layer
from egrap.perception.sim_views import label_map, random_view
from egrap.perception.truth_match import match_parts
from egrap.perception.yolo_dataset import write_dataset
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.protocols.perception import Detector
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings

FAMILIES = ("samsung", "seagate", "western_digital")
SPEED_TARGET_MS, MAP_TARGET, LOC_TARGET_PX, POSE_TARGET_M = 25.0, 0.95, 3.0, 0.002


def speed(detector: Detector, frames: int) -> tuple[float, float]:
    pack, cell = load_pack("hdd_3_5"), load_cell()
    rng = np.random.default_rng(7)
    with SimWorld(cell, load_device_model("seagate", pack), seed=7) as world:
        images = [f for f in (random_view(world, rng) for _ in range(frames)) if f is not None]
    detector.detect(images[0])
    times = []
    for frame in images * 3:
        started = time.perf_counter()
        detector.detect(frame)
        times.append((time.perf_counter() - started) * 1000)
    return float(np.median(times)), nearest_rank(times, 0.9)


def scan_rows(detector_of: Callable[[SimWorld], Detector], families: list[str], layers: list[str],
              seed: int) -> list[dict[str, object]]:
    pack, cell = load_pack("hdd_3_5"), load_cell()
    rows = []
    for family in families:
        model = load_device_model(family, pack)
        truth = ground_truth_scene(model, pack, cell).instances
        with SimWorld(cell, model, seed=seed, settings=SimSettings(render_frames=False)) as world:
            detector: Detector = detector_of(world)
            for layer in layers:
                if layer != pack.layers[0].name:
                    advance_to_layer(world, pack, layer)
                scan = scan_layer(world, detector, pack, layer)
                want = [t for t in truth if pack.labels[t.label].layer == layer]
                matched = match_parts(scan.parts, want)
                errors = list(matched.error.values())
                rows.append({"family": family, "layer": layer, "parts": len(want), "found": len(errors),
                             "missed": matched.missed, "spurious": matched.spurious,
                             "median_mm": 1000 * float(np.median(errors)) if errors else float("nan"),
                             "max_mm": 1000 * max(errors) if errors else float("nan"),
                             "detector": detector.describe()})
    return rows


def print_scan(rows: list[dict[str, object]], title: str) -> None:
    print(f"\n{title}")
    print("| family | layer | parts | found | missed | spurious | median error (mm) | worst (mm) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        missed = ", ".join(r["missed"]) or "0"  # type: ignore[arg-type]
        print(f"| {r['family']} | {r['layer']} | {r['parts']} | {r['found']} | {missed} | "
              f"{r['spurious']} | {r['median_mm']:.2f} | {r['max_mm']:.2f} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--weights", type=Path, help="score this torch weights file (default: the shipped one)")
    parser.add_argument("--families", default=",".join(FAMILIES), help="families for the metrics and scans")
    parser.add_argument("--seed", type=int, default=100, help="first world seed of the unseen views and scans")
    args = parser.parse_args()
    import torch  # after the arguments: --help does not load it

    from egrap.perception.torch_detector import TorchDetector

    torch.set_num_threads(1)
    families = [f for f in args.families.split(",") if f]
    detector = TorchDetector(args.weights)
    missed: list[str] = []  # targets not met: printed, never an error (docs/benchmarks.md)
    print(f"perception benchmark on {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"1 thread; all figures simulated")
    median, p90 = speed(detector, 4 if args.smoke else 20)
    print(f"\ndetection ({detector.describe()}, 640 x 640 letterboxed frame): median {median:.1f} ms, "
          f"p90 {p90:.1f} ms a frame (target <= {SPEED_TARGET_MS:.0f} ms: "
          f"{'met' if median <= SPEED_TARGET_MS else 'MISSED'}; timing is informational, never a failure, "
          f"since it depends on the machine's load)")
    layers = ["L1"] if args.smoke else ["L1", "L2", "L3"]
    scan_families = families[:1] if args.smoke else families
    if not args.smoke:
        pack, cell = load_pack("hdd_3_5"), load_cell()
        with tempfile.TemporaryDirectory() as folder:
            data = Path(folder) / "unseen"
            write_dataset(data, pack, cell, families, [args.seed, args.seed + 1], 2, 0)
            metrics = evaluate(detector, [data])
        print("\n" + metrics_table(metrics, f"{detector.describe()} on unseen views, seeds {args.seed}-"
                                             f"{args.seed + 1} (simulated images)"))
        print("\nAP@0.5 per class, all families: " + ", ".join(
            f"{name} {ap:.3f}" for name, ap in sorted(metrics["all"].per_class_ap.items(), key=lambda kv: -kv[1])))
        for family, m in metrics.items():
            if m.map50 < MAP_TARGET or m.localisation_px > LOC_TARGET_PX:
                missed.append(f"{family}: mAP@0.5 {m.map50:.3f} (target {MAP_TARGET}), localisation "
                              f"{m.localisation_px:.2f} px (target {LOC_TARGET_PX})")
    rows = scan_rows(lambda world: detector, scan_families, layers, args.seed)
    print_scan(rows, f"scans, {detector.describe()} (simulated)")
    oracle = scan_rows(lambda world: OracleDetector(label_map(world)), scan_families, layers, args.seed)
    print_scan(oracle, "scans, ORACLE: the sim's ground-truth boxes through the same lifting and tracking (simulated)")
    for r in rows:
        if r["missed"] or r["median_mm"] > POSE_TARGET_M * 1000:  # type: ignore[operator]
            missed.append(f"{r['family']} {r['layer']}: missed {r['missed']} part(s), median {r['median_mm']:.2f} mm "
                          f"(target: none missed, median <= {POSE_TARGET_M * 1000:.0f} mm)")
    print("\nquality targets: " + ("all met" if not missed else "MISSED\n  " + "\n  ".join(missed)))
    # the ground truth through the same lifting and tracking misses nothing, or the pipeline is broken
    return finish([f"oracle {r['family']} {r['layer']}: {r['missed']} part(s) missed" for r in oracle if r["missed"]])


if __name__ == "__main__":
    sys.exit(main())
