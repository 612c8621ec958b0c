"""The sim acts out an active hold's take-hold: the cup seals on the part and lifts its edge, and a
part its screws still hold resists, so the take-hold ends in a resistance stop naming them; a
still hold (a press) on the same spot takes hold."""
from __future__ import annotations

from dataclasses import replace

from engine.actions.factory import ActionFactory
from engine.cell.loader import load_cell
from engine.pack.model import Hold, HoldMotion, Pack
from sim.events import SimEvent
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings

EXACT = SimSettings(coarse_error=0.0, render_frames=False)


def take_hold(hdd_pack: Pack, hold: Hold) -> SimEvent:
    """Run, in the sim, the take-hold of a held unscrew resolved on the lid (its hold replaced by ``hold``)."""
    cell = load_cell()
    model = load_device_model("samsung", hdd_pack)
    lid = next(p for p in ground_truth_scene(model, hdd_pack, cell).instances if p.label == "lid")
    template = replace(hdd_pack.templates["unscrew_held"], hold=hold)
    action = ActionFactory(hdd_pack).resolve(template, lid)
    take, _ = ActionFactory(hdd_pack).hold_pair(action)
    with SimWorld(cell, model, seed=1, settings=EXACT) as world:
        world.begin("manipulation", take)
        while world.time < 200.0:
            for event in world.step():
                return event
    raise AssertionError("the take-hold did not end within 200 s")


def test_an_active_hold_lifting_a_screwed_lid_meets_its_screws(hdd_pack: Pack) -> None:
    event = take_hold(hdd_pack, Hold("vacuum", (0.0, 0.0, 0.0), motion=HoldMotion(3.0, 5.0)))
    assert not event.success
    assert event.reason is not None and event.reason.value == "resistance_stop"
    assert "resistance above 5.0 N lifting 'lid': held by lid_screw_1" in event.detail


def test_a_still_hold_on_the_same_spot_takes_hold(hdd_pack: Pack) -> None:
    event = take_hold(hdd_pack, Hold("vacuum", (0.0, 0.0, 0.0)))
    assert event.success, event.detail
