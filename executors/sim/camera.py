"""The sim's eye-in-hand cameras behind the camera protocol: ``SimCamera`` renders the executor's
world (``sim/cameras.py``) where the arm's tool is now, the pose the tool's flange times the
camera's mount on it."""
from __future__ import annotations

from typing import TYPE_CHECKING

from engine.errors import EgrapError
from engine.protocols.camera import Camera
from executors.sim.executor import SimExecutor
from sim.cameras import Frame

if TYPE_CHECKING:
    from sim.testbed import SimWorld


class SimCamera(Camera):
    """Camera ``name`` of the cell, on the sim executor's world (the world is read at each use: it
    is made when the device is loaded)."""

    def __init__(self, executor: SimExecutor, name: str):
        self.executor, self._name = executor, name

    @property
    def name(self) -> str:
        return self._name

    @property
    def arm(self) -> str:
        return self._world().cameras[self._name].arm

    def capture(self) -> Frame:
        """The world's frame now, rendered with its sensor effects (a sim Frame: it carries the
        ground-truth segmentation too)."""
        return self._world().render(self._name)

    def describe(self) -> str:
        """The sim's camera, labelled simulated."""
        return "the sim's eye-in-hand camera, simulated"

    def _world(self) -> SimWorld:
        world = self.executor.world
        if world is None:
            raise EgrapError("sim camera: the sim has no world yet (the device is not loaded)")
        if self._name not in world.cameras:
            raise EgrapError(f"sim camera: no camera '{self._name}' on an arm of cell '{world.cell.name}' "
                             f"(cameras: {', '.join(world.cameras) or 'none'})")
        return world
