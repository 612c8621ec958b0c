"""With no faults, each model comes apart in the sim in the planner's order, every part in its bin."""
from __future__ import annotations

import pytest

from engine.actions.factory import ActionFactory
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.order.planner import PlanStep, plan_scene
from engine.pack.model import Pack
from sim.ground_truth import GROUND_TRUTH, ground_truth_scene
from sim.model import load_device_model
from sim.script import PlanRunner
from sim.testbed import SimWorld
from sim.world import SimSettings

MODELS = ("samsung", "seagate", "western_digital")


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _bin_of_label(pack: Pack) -> dict[str, str]:
    """Each label's destination, read off the place steps of its templates."""
    found = {}
    for name, label in pack.labels.items():
        for template in label.actions:
            for step in pack.templates[template].steps:
                if step.primitive == "place" and "bin" in step.params:
                    found[name] = step.params["bin"]
    return found


def test_ground_truth_scene_is_labelled_and_plans_completely(hdd_pack: Pack, cell: Cell) -> None:
    model = load_device_model("seagate", hdd_pack)
    scene = ground_truth_scene(model, hdd_pack, cell)
    assert scene.source.startswith(GROUND_TRUTH) and "simulated" in scene.source
    assert len(scene.instances) == len(model.parts) == 30
    plan = plan_scene(hdd_pack, scene, cell.bins)
    assert not plan.unfinished
    assert [s.kind for s in plan.steps].count("reorient") == 1


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_each_model_comes_apart_layer_by_layer(hdd_pack: Pack, cell: Cell, name: str) -> None:
    model = load_device_model(name, hdd_pack)
    scene = ground_truth_scene(model, hdd_pack, cell)
    plan = plan_scene(hdd_pack, scene, cell.bins)
    destination = _bin_of_label(hdd_pack)
    layer_of = {p.id: hdd_pack.labels[p.label].layer for p in model.parts.values()}
    layers = [layer.name for layer in hdd_pack.layers]
    checked: list[str] = []
    world = SimWorld(cell, model, seed=3, settings=SimSettings(render_frames=False))
    remaining = [s.part for s in plan.steps if s.part]

    def after(step: PlanStep) -> None:
        if step.part is None:
            return
        remaining.remove(step.part)
        layer = layer_of[step.part]
        if any(layer_of[p] == layer for p in remaining):
            return  # the layer is not finished yet
        checked.append(layer)
        where = world.locations()
        done = layers[:layers.index(layer) + 1]
        for part_id, part in model.parts.items():
            expected = f"bin:{destination[part.label]}" if layer_of[part_id] in done else "device"
            assert where[part_id] == expected, f"after {layer}: {part_id} is {where[part_id]}"

    with world:
        log = PlanRunner(world, ActionFactory(hdd_pack, cell.bins), scene.instances).run_plan(plan, after)
        assert log.unfinished == []
        assert world.collisions == []
        assert world.side_up == "bottom"
    assert checked == ["L1", "L2", "L3"]
