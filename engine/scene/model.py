"""Observed part instances (pose, footprint, orientation) and the scenes that hold them."""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from engine.errors import InvalidPartError
from engine.geometry import IDENTITY, Footprint, Quat, Vec3, yaw_of

QUATERNION_TOLERANCE = 0.01  # a quaternion this close to length 1 is normalised; others are refused


def unit_quaternion(values: Iterable[float]) -> Quat | None:
    """``values`` (x, y, z, w) scaled to length 1, or None when its length is not within
    QUATERNION_TOLERANCE of 1 (a zero quaternion, or numbers that are no rotation)."""
    quat = tuple(float(v) for v in values)
    length = math.sqrt(sum(v * v for v in quat))
    if len(quat) != 4 or abs(length - 1) > QUATERNION_TOLERANCE:
        return None
    return quat if length == 1 else tuple(v / length for v in quat)  # type: ignore[return-value]


def quaternion_fault(values: Iterable[float]) -> str:
    quat = [float(v) for v in values]
    length = math.sqrt(sum(v * v for v in quat))
    return (f"orientation [{', '.join(f'{v:g}' for v in quat)}] is no rotation: a quaternion (x, y, z, w) "
            f"has length 1 (within {QUATERNION_TOLERANCE:g}, then it is normalised); this one has "
            f"length {length:.3g}")


@dataclass(frozen=True, slots=True)
class PartInstance:
    """One detected part: the unit the graph, sequencer and scheduler reason about."""

    id: str
    label: str
    position: Vec3
    footprint: Footprint
    orientation: Quat = IDENTITY
    confidence: float = 1.0
    sequence: int | None = None  # its number in a documented order (a 'sequence' rule by: sequence)
    state: str | None = None  # what an operation left it as in place ('unplugged', 'loosened'); None: as it came

    @property
    def xy(self) -> tuple[float, float]:
        return (self.position[0], self.position[1])

    @staticmethod
    def make(id: str, label: str, position: Iterable[float], extent: Iterable[float] | None = None,
             *, polygon: Iterable[Iterable[float]] | None = None, orientation: Iterable[float] = IDENTITY,
             confidence: float = 1.0, sequence: int | None = None) -> PartInstance:
        """Build an instance from plain numbers (the shape a scene file or a detector gives); the
        orientation is normalised, or refused with InvalidPartError when it is far from unit length.

        ``id``, ``label``: the part's id and the pack's label for it; ``position``: its x, y, z in the
        world frame; its footprint is the ``polygon`` given (x, y corners), else a box of ``extent``
        (x and y sizes, none: a point) round the position, turned by the yaw of ``orientation`` (a
        quaternion x, y, z, w); ``confidence``: the detector's; ``sequence``: its number in a
        documented order (a ``sequence`` rule's ``by: sequence``)."""
        pos = tuple(float(v) for v in position)
        quat = unit_quaternion(orientation)
        if quat is None:
            raise InvalidPartError(f"part '{id}' ({label}): {quaternion_fault(orientation)}")
        if polygon is not None:
            footprint = Footprint.polygon([(float(x), float(y)) for x, y in polygon])
        else:
            ex, ey = (float(v) for v in (extent or (0.0, 0.0)))
            footprint = Footprint.box((pos[0], pos[1]), (ex, ey), yaw_of(quat))
        return PartInstance(id, label, pos, footprint, quat, float(confidence), sequence)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Scene:
    instances: tuple[PartInstance, ...]
    side: str | None = None
    start: Vec3 = (0.0, 0.0, 0.0)
    source: str = ""
