"""What an emulated arm's tools meet: a device's parts where its ground truth puts them.

``DeviceSurroundings`` stands in for the world around one arm of a cell: every part of the device
is a surface at its point (the height a camera above sees), and a tool tip pressed below a surface
inside the part's footprint feels a spring force along z (``STIFFNESS``), up to ``CONTACT_DEPTH``
below it; the vacuum cup catches a part whose footprint lies under it and whose surface is within
``CUP_REACH`` of the cup. Poses come in the arm's base frame (mm, as on the wire) and are turned
into the world frame with the arm's base and ``base_yaw``. Parts do not move or go: a removed part
is still felt where it was, and what the cup holds is the controller's to track (it stays held
until the pump stops).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from engine.cell.model import Arm, Cell
from engine.scene.model import PartInstance
from executors.xarm.emulator.controller import Pose, Surroundings
from executors.xarm.frames import to_world

STIFFNESS = 5000.0     # N/m: a pressed surface's spring
CONTACT_DEPTH = 0.01   # m below a surface past which it pushes no more (the tip went past its edge)
CUP_REACH = 0.005      # m: how far from a part's surface (above or into it) the cup catches it
CUP_MARGIN = 0.005     # m outside a part's footprint that the cup still catches it


@dataclass(frozen=True)
class DeviceSurroundings:
    """``parts`` (world frame) as ``arm``'s tool meets them."""

    arm: Arm
    parts: tuple[PartInstance, ...]

    def _tip(self, pose: Pose) -> tuple[float, float, float]:
        return to_world(self.arm, (pose[0], pose[1], pose[2]))

    def force(self, pose: Pose) -> tuple[float, ...]:
        """The F/T reading: the deepest press into a surface under the tip, pushing the tool up."""
        x, y, z = self._tip(pose)
        depths = [p.position[2] - z for p in self.parts if p.footprint.distance_outside((x, y)) <= 0.0]
        pressed = max((d for d in depths if 0.0 < d <= CONTACT_DEPTH), default=0.0)
        return (0.0, 0.0, STIFFNESS * pressed, 0.0, 0.0, 0.0)

    def under_cup(self, pose: Pose) -> bool:
        x, y, z = self._tip(pose)
        return any(p.footprint.distance_outside((x, y)) <= CUP_MARGIN and -CUP_REACH <= z - p.position[2] <= CUP_REACH
                   for p in self.parts)


def device_surroundings(cell: Cell, parts: Iterable[PartInstance]) -> Mapping[str, Surroundings]:
    """Per arm of ``cell``, the device ``parts`` as its tool meets them."""
    parts = tuple(parts)
    return {name: DeviceSurroundings(arm, parts) for name, arm in cell.arms.items()}
