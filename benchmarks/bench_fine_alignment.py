"""Fine alignment from the micro-camera frame: how far the head finder's correction lies from the truth,
per device family and screw label, and what a measurement costs.

For every screw of every layer of each family (the world as a teardown finds the layer: earlier
layers' parts out, the layer's side up; ``egrap.perception.sim_views.exposed_layers``), the tool is
put 20 mm above the head, at the head's axis and ``--ring`` mm off it in eight directions, and the
locator ``egrap teardown --align image`` uses (``fine_align.MicroCameraLocator``) reads the frame the
world renders for it (its centre window). Printed per family and label: views, heads found, median,
p90 and worst error of the measured offset against the sim's truth (mm), and the share within the
screw's capture tolerance; then the finder's and the render's median time per frame (ms, measured on
this machine). Every image and error is simulated.

Checks (exit status 1 if one fails): a head is found in every view and every measurement lies within
the screw's capture tolerance.

Run from the repository root::

    .venv/bin/python benchmarks/bench_fine_alignment.py                # 3 families, 0/1/2 mm rings
    .venv/bin/python benchmarks/bench_fine_alignment.py --ring 1 --ring 2.5 --family samsung
    .venv/bin/python benchmarks/bench_fine_alignment.py --smoke        # one family, one screw a label
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from _shared import SMOKE_HELP, finish, nearest_rank
from egrap.perception.fine_align import MicroCameraLocator
from egrap.perception.sim_views import exposed_layers
from engine.cell import load_cell
from engine.pack_loader import load_pack
from sim.cameras import Window
from sim.model import available_models, load_device_model
from sim.world import SimWorld

HEIGHT = 0.02   # m above the head top: where the pack's unscrew aligns
CAMERA = "micro_camera"


@dataclass
class Tally:
    """One family and label: the error (m) of each view (None: no head found) and its tolerance."""

    capture: float
    errors: list[float | None] = field(default_factory=list)

    def row(self) -> str:
        found = [e for e in self.errors if e is not None]
        within = sum(e <= self.capture for e in found)
        figures = (f"{1000 * statistics.median(found):6.2f} {1000 * nearest_rank(found, 0.9):6.2f} "
                   f"{1000 * max(found):6.2f}") if found else "     -      -      -"
        return (f"{len(self.errors):5d} {len(found):5d}  {figures}  {100 * within / len(self.errors):6.1f} %"
                f"  (capture {1000 * self.capture:.2f} mm)")


def offsets(rings: list[float]) -> list[tuple[float, float]]:
    """The tool's offsets from the head (m): on the axis, and eight directions on each ring (mm)."""
    out = [(0.0, 0.0)]
    for ring in rings:
        out += [(ring / 1000 * math.cos(a), ring / 1000 * math.sin(a)) for a in np.radians(np.arange(0, 360, 45))]
    return out


def measure(family: str, rings: list[float], per_label: int | None,
            timing: dict[str, list[float]]) -> dict[str, Tally]:
    """Per label of ``family``: the locator's error from every offset over every screw (or the first
    ``per_label`` of each label)."""
    pack = load_pack("hdd_3_5")
    locator = MicroCameraLocator()
    tallies: dict[str, Tally] = {}
    with SimWorld(load_cell(), load_device_model(family, pack), seed=0) as world:
        assert locator.window_side is not None
        window = Window.centred(world.cameras[CAMERA], locator.window_side)
        for layer in exposed_layers(world, pack):
            screws = sorted(p for p, part in world.model.parts.items()
                            if part.is_screw and pack.labels[part.label].layer == layer.name
                            and world.location(p) == "device")
            taken: dict[str, int] = {}
            for screw in screws:
                part = world.model.parts[screw]
                if per_label is not None and taken.get(part.label, 0) >= per_label:
                    continue
                taken[part.label] = taken.get(part.label, 0) + 1
                assert part.variant is not None
                tally = tallies.setdefault(part.label, Tally(part.variant.capture_tolerance))
                centre = np.array(world.part_position(screw))
                top = float(centre[2] + part.size[2] / 2)
                for dx, dy in offsets(rings):
                    world.move_tool("tooling", (centre[0] + dx, centre[1] + dy, top + HEIGHT))
                    tip = np.array(world.tool_tip("tooling"))
                    started = time.perf_counter()
                    frame = world.render(CAMERA, window=window)
                    rendered = time.perf_counter()
                    found = locator(frame, tip, top)
                    timing["render"].append(rendered - started)
                    timing["finder"].append(time.perf_counter() - rendered)
                    truth = tip[:2] - centre[:2]
                    tally.errors.append(None if found is None else float(np.hypot(*(found - truth))))
    return tallies


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", action="append", help="device family (repeatable; default: all)")
    parser.add_argument("--ring", action="append", type=float, help="tool offset ring in mm (repeatable; default 1, 2)")
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    args = parser.parse_args(argv)
    families = args.family or (["seagate"] if args.smoke else available_models(load_pack("hdd_3_5")))
    rings = args.ring or ([2.0] if args.smoke else [1.0, 2.0])
    timing: dict[str, list[float]] = {"render": [], "finder": []}
    failures: list[str] = []
    print(f"fine alignment from the micro-camera frame (simulated): tool {1000 * HEIGHT:.0f} mm above the head, "
          f"on the axis and {', '.join(f'{r:g}' for r in rings)} mm off in 8 directions")
    print(f"{'family':16s} {'label':22s} views found  median    p90  worst (mm)  within capture")
    for family in families:
        for label, tally in measure(family, rings, 1 if args.smoke else None, timing).items():
            print(f"{family:16s} {label:22s} {tally.row()}")
            missed = sum(e is None for e in tally.errors)
            beyond = sum(e is not None and e > tally.capture for e in tally.errors)
            if missed or beyond:
                failures.append(f"{family} {label}: {missed} view(s) with no head found, {beyond} beyond the "
                                f"{1000 * tally.capture:.2f} mm capture tolerance")
    print(f"per frame (measured, this machine): render of the {MicroCameraLocator.window_side} px window "
          f"{1000 * statistics.median(timing['render']):.1f} ms median, head finder "
          f"{1000 * statistics.median(timing['finder']):.1f} ms median")
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
