"""Look after every reveal: a removal the pack says may reveal others (a holder over a platter) is
followed by a scan before the next ready part goes, not only when the arms run out of ready work."""
from __future__ import annotations

from collections.abc import Sequence

from engine.actions.factory import Action
from engine.cell.loader import load_cell
from engine.loop.reveals import revealing_labels
from engine.loop.teardown import run_teardown
from engine.pack.loader import load_pack
from engine.protocols.scanner import RunListener
from engine.scene.model import PartInstance
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner
from tests.conftest import CELL, DRIVE

# the holder lies over the platter (it covers the platter's point: the camera cannot see it); the
# actuator, its neighbour, is ready beside them all along, farther from the vacuum arm than the holder
PARTS = (PartInstance.make("platter_holder", "platter_holder", (-0.035, 0.0, 0.021), (0.032, 0.032)),
         PartInstance.make("platter", "platter", (-0.035, 0.0, 0.016), (0.095, 0.095)),
         PartInstance.make("actuator", "actuator", (0.05, -0.06, 0.018), (0.06, 0.034)))


class Events(RunListener):
    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def started(self, arm: str, action: Action, at: float) -> None:
        self.events.append(("started", action.part or action.id))

    def removed(self, part_id: str, at: float) -> None:
        self.events.append(("removed", part_id))

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        self.events += [("seen", p.id) for p in parts]


def test_the_pack_s_access_and_covers_rules_say_what_reveals() -> None:
    assert revealing_labels(load_pack(DRIVE)) == {"lid", "platter_holder", "pcb"}


def test_the_part_under_a_holder_is_seen_before_the_holder_s_neighbour_goes() -> None:
    pack, cell = load_pack(DRIVE), load_cell(CELL)
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, PARTS)
    events = Events()
    result = run_teardown(pack, cell, executor, KinematicOracleScanner(executor), listener=events)
    assert result.complete, result.run.summary()
    order = events.events
    holder_out = order.index(("removed", "platter_holder"))
    assert holder_out < order.index(("started", "actuator"))  # the neighbour was ready, still to go
    assert order.index(("seen", "platter")) < order.index(("started", "actuator"))
    assert order.index(("seen", "platter")) > holder_out


class AreaOracle(KinematicOracleScanner):
    """The oracle, asked for part of the device as well: what it sees there only, each ask kept."""

    def __init__(self, executor: KinematicExecutor):
        super().__init__(executor)
        self.asked: list[str] = []

    def scan(self, side: str) -> list[PartInstance]:
        self.asked.append("whole")
        return super().scan(side)

    def scan_area(self, side: str, bbox: tuple[float, float, float, float], height: float) -> list[PartInstance]:
        self.asked.append(f"area {tuple(round(v, 3) for v in bbox)}")
        return [p for p in super().scan(side)
                if bbox[0] <= p.position[0] <= bbox[2] and bbox[1] <= p.position[1] <= bbox[3]]


def test_a_reveal_in_a_layer_already_seen_is_an_area_scan_that_drops_nothing_outside_it() -> None:
    pack, cell = load_pack(DRIVE), load_cell(CELL)
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, PARTS)
    events = Events()
    scanner = AreaOracle(executor)
    result = run_teardown(pack, cell, executor, scanner, listener=events)
    assert result.complete, result.run.summary()
    holder_out = events.events.index(("removed", "platter_holder"))
    assert events.events.index(("seen", "platter")) > holder_out  # the area scan found what lay under the holder
    # the first look is whole; the holder's removal (its layer seen) looks at its footprint only, and the
    # actuator beside it, ready and not in that area, stays in the graph (it is worked on, never dropped)
    assert scanner.asked[0] == "whole" and "area (-0.051, -0.016, -0.019, 0.016)" in scanner.asked
    assert not result.run.vanished and ("started", "actuator") in events.events
