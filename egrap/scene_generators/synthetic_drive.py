"""A synthetic drive of any size with the hdd_3_5 rule mix, for benchmarks and scale tests.

One lid and one case over a grid of L2 "modules" (platter holder, platter, actuator and their
screws) with PCBs underneath; every part is placed as in ``scenes/full_teardown.yaml``.
"""
from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass

from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.scene.model import PartInstance, Scene

PACK = "hdd_3_5"
SEED = 0

# Geometry of one L2 "module" (metres, relative to the module origin), taken from
# scenes/full_teardown.yaml: a platter holder with six screws over a larger platter, and an
# actuator with six screws. The pitch keeps whole modules apart, so every screw links to the
# hosts of its own module only (the nearest rule's max_distance is 0.08).
MODULE_PITCH = (0.16, 0.12)
HOLDER_AT, HOLDER_EXTENT, HOLDER_Z = (-0.035, 0.0), (0.032, 0.032), 0.021
HOLDER_SCREWS = ((0.011, 0.0), (0.0055, 0.0095), (-0.0055, 0.0095),
                 (-0.011, 0.0), (-0.0055, -0.0095), (0.0055, -0.0095))  # from the holder centre
HOLDER_SCREW_Z = 0.022
PLATTER_EXTENT, PLATTER_Z = (0.095, 0.095), 0.016  # centred under the holder
ACTUATOR_AT, ACTUATOR_EXTENT, ACTUATOR_Z = (0.04, 0.018), (0.06, 0.034), 0.018
ACTUATOR_SCREWS = ((-0.010, 0.002), (0.012, 0.012), (0.020, -0.014),
                   (0.018, 0.018), (-0.018, 0.016), (0.005, -0.020))  # from the actuator centre
ACTUATOR_SCREW_Z = 0.020
# L3 (the case bottom side): PCBs on the same grid, one for every MODULES_PER_PCB modules.
PCB_EXTENT, PCB_Z = (0.1, 0.07), 0.027
PCB_SCREWS = ((-0.045, -0.030), (0.045, -0.030), (0.045, 0.030), (-0.045, 0.030), (0.002, 0.001))
PCB_SCREW_Z = 0.028
MODULES_PER_PCB = 2
# L1: one lid (and one case) over the whole area; lid screws along the lid's edge.
LID_Z, LID_SCREW_Z, CASE_Z = 0.026, 0.027, 0.0
LID_BORDER = 0.01          # lid and case overhang the module area by this much on each side
LID_SCREW_INSET = 0.006    # lid screws sit this far inside the lid's edge
LID_SCREW_SPACING = 0.10   # at least one lid screw per this much lid edge
MIN_LID_SCREWS = 7
SCREW_EXTENT = (0.005, 0.005)
MODULE_JITTER, SCREW_JITTER = 0.002, 0.0005

PER_MODULE = 1 + len(HOLDER_SCREWS) + 1 + 1 + len(ACTUATOR_SCREWS)
PER_PCB = 1 + len(PCB_SCREWS)


@dataclass(frozen=True)
class Layout:
    """How many of each part a synthetic scene holds, and the module grid."""

    modules: int
    pcbs: int
    lid_screws: int
    columns: int
    rows: int

    @property
    def total(self) -> int:
        return 2 + self.modules * PER_MODULE + self.pcbs * PER_PCB + self.lid_screws

    @property
    def area(self) -> tuple[float, float]:
        return (self.columns * MODULE_PITCH[0], self.rows * MODULE_PITCH[1])


def plan_layout(target: int) -> Layout:
    """The most modules that fit ``target`` instances; lid screws make up the exact count."""
    per_pair = MODULES_PER_PCB * PER_MODULE + PER_PCB
    modules = max(1, (target - 2 - MIN_LID_SCREWS) * MODULES_PER_PCB // per_pair)
    while True:
        columns = math.ceil(math.sqrt(modules))
        rows = math.ceil(modules / columns)
        width, height = columns * MODULE_PITCH[0], rows * MODULE_PITCH[1]
        lid_min = max(MIN_LID_SCREWS, math.ceil(2 * (width + height) / LID_SCREW_SPACING))
        layout = Layout(modules, modules // MODULES_PER_PCB, lid_min, columns, rows)
        if layout.total <= target or modules == 1:
            return Layout(modules, layout.pcbs, lid_min + max(0, target - layout.total), columns, rows)
        modules -= 1


def _perimeter_point(box: tuple[float, float, float, float], t: float) -> tuple[float, float]:
    """The point at arc length ``t`` along the edge of ``box``, counter-clockwise from its corner."""
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    t %= 2 * (w + h)
    if t < w:
        return (x0 + t, y0)
    if t < w + h:
        return (x1, y0 + t - w)
    if t < 2 * w + h:
        return (x1 - (t - w - h), y1)
    return (x0, y1 - (t - 2 * w - h))


def synthetic_scene(target: int) -> list[PartInstance]:
    """One large drive with the hdd_3_5 rule mix and about ``target`` instances (see module notes)."""
    layout = plan_layout(target)
    rng = random.Random(SEED)
    width, height = layout.area
    centre = (width / 2, height / 2)
    cover = (width + 2 * LID_BORDER, height + 2 * LID_BORDER)

    def jitter(x: float, y: float, amount: float) -> tuple[float, float]:
        return (x + rng.uniform(-amount, amount), y + rng.uniform(-amount, amount))

    def slot(k: int) -> tuple[float, float]:
        return ((k % layout.columns + 0.5) * MODULE_PITCH[0], (k // layout.columns + 0.5) * MODULE_PITCH[1])

    parts = [PartInstance.make("lid", "lid", (*centre, LID_Z), cover),
             PartInstance.make("case", "case", (*centre, CASE_Z), cover)]
    inset = LID_BORDER - LID_SCREW_INSET
    edge = (-inset, -inset, width + inset, height + inset)
    step = 2 * (edge[2] - edge[0] + edge[3] - edge[1]) / layout.lid_screws
    for i in range(layout.lid_screws):
        x, y = jitter(*_perimeter_point(edge, (i + 0.5) * step), SCREW_JITTER)
        parts.append(PartInstance.make(f"screw_{i + 1}", "screw", (x, y, LID_SCREW_Z), SCREW_EXTENT))
    for m in range(layout.modules):
        ox, oy = jitter(*slot(m), MODULE_JITTER)
        hx, hy = ox + HOLDER_AT[0], oy + HOLDER_AT[1]
        parts.append(PartInstance.make(f"holder_{m}", "platter_holder", (hx, hy, HOLDER_Z), HOLDER_EXTENT))
        parts.append(PartInstance.make(f"platter_{m}", "platter", (hx, hy, PLATTER_Z), PLATTER_EXTENT))
        for j, (dx, dy) in enumerate(HOLDER_SCREWS):
            x, y = jitter(hx + dx, hy + dy, SCREW_JITTER)
            parts.append(PartInstance.make(f"holder_screw_{m}_{j + 1}", "platter_holder_screw",
                                           (x, y, HOLDER_SCREW_Z), SCREW_EXTENT))
        ax, ay = ox + ACTUATOR_AT[0], oy + ACTUATOR_AT[1]
        parts.append(PartInstance.make(f"actuator_{m}", "actuator", (ax, ay, ACTUATOR_Z), ACTUATOR_EXTENT))
        for j, (dx, dy) in enumerate(ACTUATOR_SCREWS):
            x, y = jitter(ax + dx, ay + dy, SCREW_JITTER)
            parts.append(PartInstance.make(f"actuator_screw_{m}_{j + 1}", "actuator_screw",
                                           (x, y, ACTUATOR_SCREW_Z), SCREW_EXTENT))
    for p in range(layout.pcbs):
        px, py = jitter(*slot(p * MODULES_PER_PCB), MODULE_JITTER)
        parts.append(PartInstance.make(f"pcb_{p}", "pcb", (px, py, PCB_Z), PCB_EXTENT))
        for j, (dx, dy) in enumerate(PCB_SCREWS):
            x, y = jitter(px + dx, py + dy, SCREW_JITTER)
            parts.append(PartInstance.make(f"case_bottom_screw_{p}_{j + 1}", "case_bottom_screw",
                                           (x, y, PCB_SCREW_Z), SCREW_EXTENT))
    return parts


def reaching_cell(scene: Scene) -> Cell:
    """The default cell with every arm's reach widened to the farthest part (nothing else changed)."""
    cell = load_cell()
    arms = {}
    for name, arm in cell.arms.items():
        farthest = max(math.dist(arm.base, p.position) for p in scene.instances)
        arms[name] = dataclasses.replace(arm, reach=max(arm.reach, farthest + 0.5))
    return dataclasses.replace(cell, arms=arms)
