"""The kinematic oracle scanner: what a camera above would see of the kinematic executor's device.

It is **oracle (simulated ground truth)**: the executor's device is the truth it was loaded with
(a scene, or a device model's ground truth). A scan reports the parts of the side asked for that
are not gone at the executor's present time and that no other such part covers: one whose
footprint holds the part's point and that lies higher. No physics: a part never moves.
"""
from __future__ import annotations

from engine.errors import EgrapError
from engine.scene import PartInstance
from executors.kinematic.executor import KinematicExecutor

ORACLE = "oracle (simulated ground truth)"
_EPS = 1e-6


class KinematicOracleScanner:
    def __init__(self, executor: KinematicExecutor):
        self.executor = executor
        self.source = f"{ORACLE}: the kinematic executor's device, seen from above"

    def scan(self, side: str) -> list[PartInstance]:
        device = self.executor.kinematic_device
        if device is None:
            raise EgrapError("kinematic oracle scanner: the executor has no device loaded")
        now = self.executor.clock()
        there = [p for p_id, p in device.parts.items()
                 if device.side[p_id] == side and device.gone_at.get(p_id, now + 1.0) > now + _EPS]
        return [p for p in there
                if not any(q.id != p.id and q.position[2] > p.position[2] + _EPS
                           and q.footprint.area > 0 and q.footprint.distance_outside(p.xy) <= 0.0
                           for q in there)]
