"""A dry run: the xarm executor against recording fake controllers, connecting to nothing.

The fakes touch a world built from the scene (each observed part a surface at its height), so
the guarded moves and the tools behave as they would on the real cell, and every SDK call the
run would make is kept in order in ``FakeWorld.calls``. Faults can be injected to rehearse a stop.
"""
from __future__ import annotations

from collections.abc import Iterable

from engine.cell.model import Arm
from engine.pack.model import Pack
from engine.scene.model import Scene
from executors.xarm.executor import XArmExecutor
from executors.xarm.fake import FakeWorld, FakeXArm


def dry_run_executor(pack: Pack, scene: Scene, *, time_scale: float = 0.0,
                     injections: Iterable[tuple[str, str, int]] = ()) -> tuple[XArmExecutor, FakeWorld]:
    """An executor whose controllers are fakes in the scene's world; ``injections`` are
    (arm, fault, after how many moves)."""
    world = FakeWorld.from_scene(scene, pack)
    planned = list(injections)

    def controller(arm: Arm) -> FakeXArm:
        fake = FakeXArm(arm.controller.ip if arm.controller else None, do_not_open=True, world=world, arm=arm,
                        time_scale=time_scale)
        for name, fault, after in planned:
            if name == arm.name:
                fake.inject(fault, after)
        return fake

    return XArmExecutor(controller, simulated=True, pause_scale=time_scale), world
