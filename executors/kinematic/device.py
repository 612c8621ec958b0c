"""The kinematic executor's device: the parts as ground truth, which are gone, and what still holds.

A part is gone once an action that carries it to a bin succeeds (from that
action's end on). A fastener (a part whose label is of a fastener category)
holds a part while it is not gone, lies on the same side of the device, its
position is inside the part's footprint and it sits at or above the part.
This is geometry only, decided apart from the pack's rules.
"""
from __future__ import annotations

from collections.abc import Iterable

from engine.errors import EgrapError
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from engine.spatial import GridIndex

_EPS = 1e-9


class KinematicDevice:
    """Every part physically in the device, on every side, and when each left it."""

    def __init__(self, pack: Pack, parts: Iterable[PartInstance], fastener_categories: frozenset[str]):
        undeclared = sorted(fastener_categories - set(pack.categories))
        if undeclared:
            raise EgrapError(
                f"executor 'kinematic' takes parts of categor{'ies' if len(undeclared) > 1 else 'y'} "
                f"{', '.join(undeclared)} as fasteners, but pack '{pack.name}' declares no such category "
                f"(categories: {', '.join(pack.categories)}); set KinematicSettings.fastener_categories "
                f"to the pack's fastener categories (empty for a device held by none)")
        self.parts: dict[str, PartInstance] = {}
        self.side: dict[str, str] = {}
        self.gone_at: dict[str, float] = {}
        self._fasteners: dict[str, GridIndex] = {}  # side -> fastener positions
        fastener_labels = {name for name, label in pack.labels.items() if label.category in fastener_categories}
        for part in parts:
            if part.id in self.parts:
                continue  # seen again (a reveal of a part the scene already has)
            self.parts[part.id] = part
            side = self.side[part.id] = pack.side_of(part.label)
            if part.label in fastener_labels:
                x, y = part.xy
                self._fasteners.setdefault(side, GridIndex()).insert(part.id, (x, y, x, y))

    def require(self, part_id: str, action: str, at: float) -> PartInstance:
        """The part an action works on; an action on a part that is not (or no longer) there is a
        fault of whoever sent it, never a silent success."""
        part = self.parts.get(part_id)
        if part is None:
            raise EgrapError(f"executor 'kinematic': {action} works on '{part_id}', which is not in the "
                             f"device it was given (load_device)")
        gone = self.gone_at.get(part_id)
        if gone is not None and gone < at - _EPS:  # at the instant it left, a holding arm may let go
            raise EgrapError(f"executor 'kinematic': {action} at {at:.2f} s works on '{part_id}', which "
                             f"left the device at {gone:.2f} s")
        return part

    def holding(self, part: PartInstance, at: float) -> list[str]:
        """The fasteners still in place at time ``at`` that hold ``part`` down."""
        grid = self._fasteners.get(self.side[part.id])
        if grid is None:
            return []
        found = []
        for fastener_id in grid.overlapping(part.footprint.bbox):
            fastener = self.parts[fastener_id]
            gone = self.gone_at.get(fastener_id)
            if (fastener_id != part.id and (gone is None or gone > at + _EPS)
                    and fastener.position[2] >= part.position[2] - _EPS
                    and part.footprint.distance_outside(fastener.xy) <= _EPS):
                found.append(fastener_id)
        return sorted(found)

    def gone_by(self, part_id: str, at: float) -> bool:
        """Whether the part has left the device by time ``at``."""
        gone = self.gone_at.get(part_id)
        return gone is not None and gone <= at + _EPS

    def remove(self, part_id: str, at: float) -> None:
        self.gone_at[part_id] = at
