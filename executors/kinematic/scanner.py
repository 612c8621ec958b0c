"""Oracle scanners over a device's ground truth: what a camera above would see of it.

Both are **oracle (simulated ground truth)**: the parts are the truth a device was loaded with (a
scene, or a device model's ground truth), and a part never moves. A scan reports the parts of the
side asked for that are still in the device and that no other such part covers: one whose footprint
holds the part's point and that lies higher. ``KinematicOracleScanner`` reports a part undone in place
in its state (``loosened``, ``unplugged``). ``KinematicOracleScanner`` reads the kinematic
executor's device (a part is gone when the executor removed it); ``TruthScanner`` serves an executor
with no truth of its own, and learns what is gone from the run (a RunListener).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace

from engine.errors import EgrapError
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.scene.model import PartInstance
from executors.kinematic.executor import KinematicExecutor

ORACLE = "oracle (simulated ground truth)"
_EPS = 1e-6


def uncovered(there: Sequence[PartInstance]) -> list[PartInstance]:
    """The parts of ``there`` that no other part of it lies over."""
    return [p for p in there
            if not any(q.id != p.id and q.position[2] > p.position[2] + _EPS
                       and q.footprint.area > 0 and q.footprint.distance_outside(p.xy) <= 0.0
                       for q in there)]


class KinematicOracleScanner:
    def __init__(self, executor: KinematicExecutor):
        self.executor = executor
        self.source = f"{ORACLE}: the kinematic executor's device, seen from above"

    def scan(self, side: str) -> list[PartInstance]:
        device = self.executor.kinematic_device
        if device is None:
            raise EgrapError("kinematic oracle scanner: the executor has no device loaded")
        now = self.executor.clock()
        there = uncovered([p for p_id, p in device.parts.items()
                           if device.side[p_id] == side and device.gone_at.get(p_id, now + 1.0) > now + _EPS])
        return [replace(p, state=state) if (state := device.state_at(p.id, now)) else p for p in there]


class TruthScanner(RunListener):
    """The device's ``parts`` less those the run reports removed (and those ``removed`` already)."""

    def __init__(self, pack: Pack, parts: Sequence[PartInstance], removed: Iterable[str] = ()):
        self.pack, self.parts, self.gone = pack, tuple(parts), set(removed)
        self.source = f"{ORACLE}: the device model's parts, less those the run removed"

    def removed(self, part_id: str, at: float) -> None:
        self.gone.add(part_id)

    def scan(self, side: str) -> list[PartInstance]:
        return uncovered([p for p in self.parts if p.id not in self.gone and self.pack.side_of(p.label) == side])
