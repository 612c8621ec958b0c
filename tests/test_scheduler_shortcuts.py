"""The scheduler's shortcuts change no decision: with each one turned off, every run's timeline is
the same, interval for interval (arm, action, start, end, outcome)."""
from __future__ import annotations

import random
from pathlib import Path

import pytest

from egrap.scene_generators.random_hdd import KINDS, random_scene
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.model import Pack
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.doubles import ChecksInFull
from engine.scheduling.reservations import Reservations
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings

SCENES = Path(__file__).resolve().parents[1] / "device_packs" / "hdd_3_5" / "scenes"
FAULTY = KinematicSettings(seed=7, faults=FaultRates(0.25, 0.15, 0.2, 0.2))


def _timeline(pack: Pack, cell: Cell, scene: Scene, settings: KinematicSettings,
              reservations: type[Reservations] = Reservations) -> list[tuple[str, str, float, float, str]]:
    executor = KinematicExecutor(settings)
    executor.setup(cell)
    result = Scheduler(pack, cell, executor, reservations=reservations).run(scene)
    return [(i.arm, i.action, i.start, i.end, i.outcome) for i in result.intervals]


def _scenes(pack: Pack) -> list[Scene]:
    shipped = [load_scene(path, pack) for path in sorted(SCENES.glob("*.yaml"))]
    rng = random.Random(13)
    return shipped + [random_scene(rng, kind, rng.randint(8, 24)) for kind in KINDS for _ in range(2)]


@pytest.mark.parametrize("settings", [KinematicSettings(), FAULTY], ids=["no faults", "faults"])
def test_a_job_turned_down_again_without_its_full_test_is_decided_alike(hdd_pack: Pack,
                                                                       settings: KinematicSettings) -> None:
    cell = load_cell()
    scenes = _scenes(hdd_pack)
    looked_ahead = 0
    for scene in scenes:
        fast = _timeline(hdd_pack, cell, scene, settings)
        assert fast == _timeline(hdd_pack, cell, scene, settings, ChecksInFull), scene.source
        looked_ahead += len(fast)
    assert len(scenes) >= 4 + 2 * len(KINDS) and looked_ahead > 500
