"""The sim acts out a tool change at the cell's rack and spends every step's dwell at its nominal
time, as the kinematic executor does; it declares only the primitives it has a handler for, so a
pack that needs another is refused before anything moves."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import MappingProxyType

from engine.actions.factory import Action, ResolvedStep
from engine.cell.loader import load_cell
from engine.pack.model import Pack
from executors.sim import SimExecutor
from sim.defaults import ACTED_OUT
from sim.events import SimEvent
from sim.model import load_device_model
from sim.primitives.dispatch import HANDLERS
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import egrap

EXACT = SimSettings(coarse_error=0.0, render_frames=False)


def _finish(world: SimWorld, arm: str, action: Action, limit: float = 200.0) -> SimEvent:
    world.begin(arm, action)
    while world.time < limit:
        for event in world.step():
            return event
    raise AssertionError(f"{action.id} did not end within {limit} s")


def _one_step(world: SimWorld, arm: str, step: ResolvedStep, name: str) -> Action:
    home = world.home_action(arm)
    return dataclasses.replace(home, id=f"{arm}/{name}", steps=(step,))


def test_a_dwell_takes_its_nominal_time_on_a_step_that_does_not_spend_it_itself(hdd_pack: Pack) -> None:
    cell = load_cell()
    with SimWorld(cell, load_device_model("samsung", hdd_pack), seed=1, settings=EXACT) as world:
        x, y, z = (float(v) for v in world.tool_tip("tooling"))
        still = ResolvedStep("approach", (x, y, z), MappingProxyType({"dwell": 90.0, "upright": True}))
        event = _finish(world, "tooling", _one_step(world, "tooling", still, "soak"))
    assert event.success, event.detail
    assert 90.0 <= event.finished - event.started < 90.5


def test_a_tool_change_goes_to_the_racks_slot_and_spends_the_racks_change_time(hdd_pack: Pack) -> None:
    cell = load_cell("laptop_cell")
    assert cell.tool_rack is not None
    slot = cell.tool_rack.tools["torx_t5"].position
    with SimWorld(cell, load_device_model("samsung", hdd_pack), seed=1, settings=EXACT) as world:
        start = world.tool_tip("tooling")
        change = ResolvedStep("tool_change", slot, MappingProxyType({"tool": "torx_t5"}))
        event = _finish(world, "tooling", _one_step(world, "tooling", change, "tool_change:torx_t5"))
        assert event.success, event.detail
        assert math.dist(world.tool_tip("tooling"), slot) < 0.002
    assert event.finished - event.started > cell.tool_rack.change_time + math.dist(start, slot) / cell.arms[
        "tooling"].speed


def test_the_sim_declares_exactly_the_primitives_it_acts_out() -> None:
    assert set(HANDLERS) == ACTED_OUT == SimExecutor.primitives
    assert "tool_change" in ACTED_OUT


def test_a_pack_needing_a_primitive_the_sim_lacks_is_refused_before_anything_moves(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--pack", "laptop_14", "--scanner", "oracle", "--seed", "1",
                   "--run-dir", str(folder), "--no-live")
    assert result.returncode == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    assert "error: executor 'sim' cannot run pry (in pry_cover, pry_keyboard); it runs " in result.stderr
