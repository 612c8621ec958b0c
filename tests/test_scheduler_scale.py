"""At a few thousand parts the schedule still takes the whole device apart (benchmarks/bench_scale.py
gives the figures up to 10,000)."""
from __future__ import annotations

import pytest

from egrap.scene_generators.synthetic_drive import PACK, reaching_cell, synthetic_scene
from engine.pack.loader import load_pack
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic.executor import KinematicExecutor


@pytest.mark.slow
def test_a_synthetic_drive_of_4000_parts_is_scheduled_to_the_end() -> None:
    # 4,000 parts: where an arm whose nearest jobs all lay behind the other, idle arm once waited for
    # ever with nothing running (1,807 of 4,000 removed)
    scene = Scene(tuple(synthetic_scene(4000)), "top", (0.0, -0.25, 0.20))
    cell = reaching_cell(scene)
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(load_pack(PACK), cell, executor).run(scene)
    assert run.complete, run.summary()[:500]
    assert sorted(run.removed) == sorted(p.id for p in scene.instances)
