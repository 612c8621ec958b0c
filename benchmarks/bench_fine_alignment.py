"""Fine alignment from the micro-camera frame: how far the head finder's correction lies from the truth,
where the alignment loop leaves the bit, per device family and screw label, and what a frame costs.

For every screw of every layer of each family (the world as a teardown finds the layer: earlier
layers' parts out, the layer's side up; ``egrap.perception.sim_views.exposed_layers``), the tool is
put 20 mm above the head, on the head's axis and ``--ring`` mm off it in eight directions, and the
locator ``egrap teardown --align image`` uses (``fine_align.MicroCameraLocator``) reads the frame the
world renders for it (its centre window). From each start, one measurement (its error against the
sim's truth) and then the alignment loop of the pack's unscrew (``fine_align.align`` with the pack's
align step: 0.3 mm tolerance, a correction of up to 1.2 mm trusted, 6 tries) from the same start
(where it leaves the bit against the screw's axis, and the frames it took). Printed per family and
label: starts, heads found at the start, median, p90 and worst error of that first measurement (mm);
worst offset after the loop (mm), the share of starts it leaves within the screw's capture
tolerance and its mean frames a start; then the render's and the finder's median time per frame
(ms, measured on this machine). Every image and offset is simulated.

Checks (exit status 1 if one fails): from every start the loop leaves the bit within the screw's
capture tolerance (the seat engages).

Run from the repository root::

    .venv/bin/python benchmarks/bench_fine_alignment.py                # 3 families, 1 and 2 mm rings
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

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)
import numpy as np

from egrap.benchmark_checks import SMOKE_HELP, finish, nearest_rank
from egrap.perception.fine_align import MicroCameraLocator, align
from egrap.perception.sim_views import exposed_layers
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from sim.cameras import Frame, Window
from sim.model import available_models, load_device_model
from sim.testbed import SimWorld

HEIGHT = 0.02   # m above the head top: where the pack's unscrew aligns
CAMERA = "micro_camera"


@dataclass
class Tally:
    """One family and label: per start, the first measurement's error (m; None: no head found) and the
    bit's offset from the axis after the alignment loop (m); and the screw's capture tolerance."""

    capture: float
    errors: list[float | None] = field(default_factory=list)
    aligned: list[float] = field(default_factory=list)
    frames: list[int] = field(default_factory=list)

    def row(self) -> str:
        found = [e for e in self.errors if e is not None]
        within = sum(a <= self.capture for a in self.aligned)
        figures = (f"{1000 * statistics.median(found):6.2f} {1000 * nearest_rank(found, 0.9):6.2f} "
                   f"{1000 * max(found):6.2f}") if found else "     -      -      -"
        return (f"{len(self.errors):6d} {len(found):5d}  {figures}       {1000 * max(self.aligned):6.2f}  "
                f"{100 * within / len(self.aligned):6.1f} %  {statistics.mean(self.frames):6.2f}  "
                f"(capture {1000 * self.capture:.2f} mm)")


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
    step = next(s for s in pack.templates["unscrew"].steps if s.primitive == "align")
    tolerance, trust = float(step.params["tolerance"]), float(step.params.get("trust_within", 0.0))
    locator = MicroCameraLocator()
    tallies: dict[str, Tally] = {}
    with SimWorld(load_cell(), load_device_model(family, pack), seed=0) as world:
        assert locator.window_side is not None
        window = Window.centred(world.cameras[CAMERA], locator.window_side)

        def frame_at() -> tuple[Frame, np.ndarray]:
            started = time.perf_counter()
            frame = world.render(CAMERA, window=window)
            timing["render"].append(time.perf_counter() - started)
            return frame, np.array(world.tool_tip("tooling"))

        def move(shift: np.ndarray) -> None:
            tip = world.tool_tip("tooling")
            world.move_tool("tooling", (tip[0] + shift[0], tip[1] + shift[1], tip[2]))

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
                    start = (centre[0] + dx, centre[1] + dy, top + HEIGHT)
                    world.move_tool("tooling", start)
                    frame, tip = frame_at()
                    started = time.perf_counter()
                    found = locator(frame, tip, top)
                    timing["finder"].append(time.perf_counter() - started)
                    truth = tip[:2] - centre[:2]
                    tally.errors.append(None if found is None else float(np.hypot(*(found - truth))))
                    world.move_tool("tooling", start)
                    alignment = align(frame_at, move, top, tolerance=tolerance,
                                      tries=int(step.params["max_iterations"]), trust_within=trust)
                    tally.frames.append(alignment.iterations)
                    tally.aligned.append(float(np.hypot(*(np.array(world.tool_tip("tooling"))[:2] - centre[:2]))))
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
    print(f"{'':39s}             first measurement (mm)   after the loop")
    print(f"{'family':16s} {'label':22s} starts found  median    p90  worst   worst (mm)  within capture  frames")
    for family in families:
        for label, tally in measure(family, rings, 1 if args.smoke else None, timing).items():
            print(f"{family:16s} {label:22s} {tally.row()}")
            beyond = sum(a > tally.capture for a in tally.aligned)
            if beyond:
                failures.append(f"{family} {label}: {beyond} start(s) of {len(tally.aligned)} left beyond the "
                                f"{1000 * tally.capture:.2f} mm capture tolerance by the alignment loop")
    print(f"per frame (measured, this machine): render of the {MicroCameraLocator.window_side} px window "
          f"{1000 * statistics.median(timing['render']):.1f} ms median, head finder "
          f"{1000 * statistics.median(timing['finder']):.1f} ms median")
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
