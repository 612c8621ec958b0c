"""The oracle scanner: what a camera above the holder could see in the sim now, from the world's state.

It is **oracle (simulated ground truth)**: parts come straight from the world's bodies, not from
pixels, so it never misses, never mislabels and gives every part its model id. It reports the parts
still in the device, on the side that is up, whose visible point (the centre of the face the camera
sees, as ``sim.ground_truth`` defines it) no other part still in the device lies over; each at its
pose now (a part that slipped is reported where it came to rest). A screw the model lacks
(``missing_screw``) is never reported. The learned detector will be another ``engine.protocols.scanner.Scanner``.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from engine.errors import EgrapError
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from sim.ground_truth import visible_z
from sim.poses import matrix, transform, vec3
from sim.world import World

ORACLE = "oracle (simulated ground truth)"
_COVER_TOLERANCE = 1e-5  # m: a part whose underside is this close to a face lies on it


class OracleScanner:
    """A Scanner over the world ``world()`` returns (the executor builds the world when the device
    is loaded, so it is looked up at every scan)."""

    def __init__(self, world: Callable[[], World | None], pack: Pack):
        self._world, self.pack = world, pack
        self.source = f"{ORACLE}: the sim's world, seen from above"

    def scan(self, side: str) -> list[PartInstance]:
        world = self._world()
        if world is None:
            raise EgrapError("oracle scanner: the sim has no world yet (the device is not loaded)")
        if side != world.side_up:
            return []  # the camera sees the side that is up
        boxes = {p: self._box(world, p) for p, where in world.locations().items() if where == "device"}
        seen = []
        for part_id in boxes:
            part = world.model.parts[part_id]
            if part.side != side:
                continue
            pose = world.pose_of(part_id)
            offset = (0.0, 0.0, (visible_z(part, world.first_side_up) - part.center[2]))
            point = transform(pose, offset)
            if any(self._covers(box, point) for other, box in boxes.items() if other != part_id):
                continue
            seen.append(PartInstance.make(part_id, part.label, vec3(point), part.size[:2]))
        return seen

    @staticmethod
    def _box(world: World, part_id: str) -> tuple[np.ndarray, np.ndarray]:
        """The part's world-axis box from its model size and its body's pose now."""
        position, orientation = world.pose_of(part_id)
        half = np.abs(matrix(orientation)) @ (np.asarray(world.model.parts[part_id].size) / 2)
        return np.asarray(position) - half, np.asarray(position) + half

    @staticmethod
    def _covers(box: tuple[np.ndarray, np.ndarray], point: np.ndarray) -> bool:
        lo, hi = box
        return bool(lo[0] < point[0] < hi[0] and lo[1] < point[1] < hi[1] and lo[2] >= point[2] - _COVER_TOLERANCE)
