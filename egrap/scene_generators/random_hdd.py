"""Seeded random HDD scenes of the kinds a detector produces, for the benchmarks and tests.

Every scene is two-sided like ``full_teardown``: a lid with its screws; under it a platter
holder with its screws over a platter and an actuator with its screws; on the case bottom side a
PCB with its screws and the case. On top of that each kind adds what the shipped scenes lack:

* ``stray``: screws outside every host's footprint (beside the drive, on the fixture);
* ``two_actuators``: a second actuator with screws of its own (the nearest rule splits them);
* ``stacked``: a second platter under the first (the upper one must come off first);
* ``missing``: some parts are not there (a missing lid, holder or screws);
* ``shifted`` / ``rotated``: the whole device moved on the holder, or turned about it;
* ``mixed``: two or three of the kinds above at once.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

from engine.geometry import Vec3
from engine.scene.model import PartInstance, Scene

START = (0.0, -0.25, 0.20)  # the HDD scenes' start pose
KINDS = ("stray", "two_actuators", "stacked", "missing", "shifted", "rotated", "mixed")

LID = ((0.0, 0.0, 0.026), (0.147, 0.1016))
HOLDER = ((-0.035, 0.0, 0.021), (0.032, 0.032))
PLATTER = ((-0.035, 0.0, 0.016), (0.095, 0.095))
LOWER_PLATTER = ((-0.035, 0.0, 0.012), (0.095, 0.095))
ACTUATOR = ((0.04, 0.018, 0.018), (0.06, 0.034))
SECOND_ACTUATOR = ((0.045, -0.03, 0.018), (0.04, 0.02))
PCB = ((0.01, -0.005, 0.027), (0.1, 0.07))
CASE = ((0.0, 0.0, 0.0), (0.147, 0.1016))
SCREW_INSET = 0.003
SCREW_GAP = 0.006
PLACEMENT_TRIES = 40


@dataclass(frozen=True)
class _Host:
    label: str
    at: tuple[Vec3, tuple[float, float]]
    screw: str | None        # the label of the screws that hold it
    screw_z: float
    screw_size: float


def _hosts(kinds: set[str]) -> list[tuple[str, _Host]]:
    hosts = [("lid", _Host("lid", LID, "screw", 0.027, 0.006)),
             ("platter_holder", _Host("platter_holder", HOLDER, "platter_holder_screw", 0.022, 0.005)),
             ("platter", _Host("platter", PLATTER, None, 0.0, 0.0)),
             ("actuator", _Host("actuator", ACTUATOR, "actuator_screw", 0.020, 0.005)),
             ("pcb", _Host("pcb", PCB, "case_bottom_screw", 0.028, 0.006)),
             ("case", _Host("case", CASE, None, 0.0, 0.0))]
    if "two_actuators" in kinds:
        hosts.append(("actuator_b", _Host("actuator", SECOND_ACTUATOR, "actuator_screw", 0.020, 0.005)))
    if "stacked" in kinds:
        hosts.append(("platter_lower", _Host("platter", LOWER_PLATTER, None, 0.0, 0.0)))
    return hosts


def _place(rng: random.Random, host: tuple[Vec3, tuple[float, float]],
           taken: list[tuple[float, float]]) -> tuple[float, float]:
    """A point inside the host's footprint, SCREW_GAP from the others if one is found."""
    (cx, cy, _), (ex, ey) = host
    hx, hy = ex / 2 - SCREW_INSET, ey / 2 - SCREW_INSET
    best, best_gap = (cx, cy), -1.0
    for _ in range(PLACEMENT_TRIES):
        p = (cx + rng.uniform(-hx, hx), cy + rng.uniform(-hy, hy))
        gap = min((math.dist(p, q) for q in taken), default=math.inf)
        if gap >= SCREW_GAP:
            return p
        if gap > best_gap:
            best, best_gap = p, gap
    return best


def _stray_point(rng: random.Random) -> tuple[float, float]:
    """Beside the drive: outside the lid's footprint (and every other host's), on the fixture."""
    (_, _, _), (ex, ey) = LID
    if rng.random() < 0.5:
        return (rng.choice((-1, 1)) * rng.uniform(ex / 2 + 0.012, ex / 2 + 0.04), rng.uniform(-ey / 2, ey / 2))
    return (rng.uniform(-ex / 2, ex / 2), rng.choice((-1, 1)) * rng.uniform(ey / 2 + 0.012, ey / 2 + 0.035))


def _moved(part: PartInstance, extent: tuple[float, float], shift: tuple[float, float],
           yaw: float) -> PartInstance:
    """The part with the whole device turned by ``yaw`` about the holder, then shifted."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = part.position
    position = (c * x - s * y + shift[0], s * x + c * y + shift[1], z)
    quat = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    return PartInstance.make(part.id, part.label, position, extent, orientation=quat)


def random_scene(rng: random.Random, kind: str, screws: int) -> Scene:
    """One scene of ``kind`` with about ``screws`` screws over the hosts (at least one each)."""
    kinds = set(rng.sample(KINDS[:-1], rng.randint(2, 3))) if kind == "mixed" else {kind}
    hosts = _hosts(kinds)
    fastened = [(name, h) for name, h in hosts if h.screw is not None]
    counts = [1] * len(fastened)
    for _ in range(max(screws - len(fastened), 0)):
        counts[rng.randrange(len(fastened))] += 1
    parts: list[tuple[PartInstance, tuple[float, float]]] = []
    for name, host in hosts:
        parts.append((PartInstance.make(name, host.label, host.at[0], host.at[1]), host.at[1]))
    for (name, host), count in zip(fastened, counts, strict=True):
        taken: list[tuple[float, float]] = []
        for k in range(count):
            x, y = _place(rng, host.at, taken)
            taken.append((x, y))
            size = (host.screw_size, host.screw_size)
            parts.append((PartInstance.make(f"{name}_screw_{k + 1}", host.screw, (x, y, host.screw_z), size),  # type: ignore[arg-type]
                          size))
    if "stray" in kinds:
        for k in range(rng.randint(1, 4)):
            size = (0.006, 0.006)
            parts.append((PartInstance.make(f"stray_screw_{k + 1}", "screw", (*_stray_point(rng), 0.027), size),
                          size))
    if "missing" in kinds:
        gone = {p.id for p, _ in parts if rng.random() < 0.15}
        if rng.random() < 0.3:
            gone.add(rng.choice(("lid", "platter_holder", "actuator", "pcb")))
        parts = [(p, e) for p, e in parts if p.id not in gone] or parts[:1]
    shift = (rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)) if "shifted" in kinds else (0.0, 0.0)
    yaw = rng.choice((rng.uniform(-0.5, 0.5), math.pi / 2, math.pi)) if "rotated" in kinds else 0.0
    if shift != (0.0, 0.0) or yaw:
        parts = [(_moved(p, e, shift, yaw), e) for p, e in parts]
    return Scene(tuple(p for p, _ in parts), side="top", start=START, source=kind)


def instances(count: int, seed: int, min_screws: int, max_screws: int) -> list[tuple[str, Scene]]:
    """``count`` scenes from one seeded generator, the kinds in turn."""
    rng = random.Random(seed)
    return [(f"{KINDS[k % len(KINDS)]}_{k:03d}", random_scene(rng, KINDS[k % len(KINDS)],
                                                             rng.randint(min_screws, max_screws)))
            for k in range(count)]
