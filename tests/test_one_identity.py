"""One identity per physical part: across scans (``KnownParts``) a fastener seen again where it was,
backed out with its last thread still in (the sim's ``screw_not_out``), keeps its id, and another
part of its label stays a new one; the loop re-opens such a screw under its id, as often as its
unscrew's retry policy allows tries."""
from __future__ import annotations

import pytest

from egrap.perception.loop_scanner import KnownParts
from engine.cell.loader import load_cell
from engine.loop.teardown import TeardownResult, run_teardown
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.perception import TrackedPart
from engine.scene.model import PartInstance
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model

SCREW_AT = (0.031, 0.025, 0.0203)  # an actuator screw's head, seated (world frame, m)


@pytest.fixture(scope="module")
def pack() -> Pack:
    return load_pack("hdd_3_5")


def _seen(label: str, position: tuple[float, float, float], extent: float = 0.006) -> TrackedPart:
    return TrackedPart(1, label, position, (extent, extent), 0.9, 3, 0.0)


def _known(pack: Pack, label: str, position: tuple[float, float, float], extent: float = 0.006) -> KnownParts:
    known = KnownParts(pack)
    [first] = known.update([_seen(label, position, extent)])
    assert first.id == f"{label}#1"
    return known


@pytest.mark.parametrize("rise", [0.0, 0.00265, 0.0055, 0.011])  # seated; backed out by one clamp, pivot, two tries
def test_a_fastener_seen_higher_where_it_was_keeps_its_id(pack: Pack, rise: float) -> None:
    known = _known(pack, "actuator_screw", SCREW_AT)
    [again] = known.update([_seen("actuator_screw", (SCREW_AT[0], SCREW_AT[1], SCREW_AT[2] + rise))])
    assert again.id == "actuator_screw#1"
    assert again.position[2] == pytest.approx(SCREW_AT[2] + rise, abs=1e-4)  # where it stands now
    assert set(known.parts) == {"actuator_screw#1"}


def test_a_fastener_seen_lower_or_beside_is_another(pack: Pack) -> None:
    known = _known(pack, "actuator_screw", SCREW_AT)
    lower = (SCREW_AT[0], SCREW_AT[1], SCREW_AT[2] - 0.004)  # a layer down
    beside = (SCREW_AT[0], SCREW_AT[1] + 0.012, SCREW_AT[2])  # the next screw along
    assert [k.id for k in known.update([_seen("actuator_screw", lower)])] == ["actuator_screw#2"]
    assert [k.id for k in known.update([_seen("actuator_screw", beside)])] == ["actuator_screw#3"]


def test_a_part_that_is_no_fastener_seen_higher_is_another(pack: Pack) -> None:
    board = (0.008, -0.004, 0.0022)
    known = _known(pack, "pcb", board, extent=0.07)
    [higher] = known.update([_seen("pcb", (board[0], board[1], board[2] + 0.004), extent=0.07)])
    assert higher.id == "pcb#2"


def test_a_piece_of_a_board_seen_before_its_plate_came_off_is_the_board_seen_whole(pack: Pack) -> None:
    """The phone's main board: at first only its edge beside the midframe shows (a 45 x 0.9 mm
    sliver, reported as a board); seen whole after the midframe is out, it is that board, under its
    id, at the whole board's pose. A board of its size beside it is another."""
    known = KnownParts(pack)
    [edge] = known.update([TrackedPart(1, "pcb", (0.0449, -0.0310, 0.0043), (0.045, 0.0009), 0.9, 3, 0.0)])
    whole = TrackedPart(2, "pcb", (0.0459, -0.0003, 0.0047), (0.0469, 0.0606), 0.9, 3, 0.0)
    [board] = known.update([whole])
    assert board.id == edge.id == "pcb#1" and set(known.parts) == {"pcb#1"}
    assert board.position[1] == pytest.approx(-0.0003) and board.extent[1] == pytest.approx(0.0606)
    beside = TrackedPart(3, "pcb", (0.0459, 0.0630, 0.0047), (0.0469, 0.0606), 0.9, 3, 0.0)
    assert [k.id for k in known.update([whole, beside])] == ["pcb#1", "pcb#2"]


class StuckScrew:
    """The kinematic device as the sim's ``screw_not_out`` leaves it: the screw's removal is reported
    but, the first ``times`` times, the world still has it in place (and the oracle sees it there)."""

    def __init__(self, executor: KinematicExecutor, screw: str, times: int):
        self.inner, self.executor, self.screw, self.left = KinematicOracleScanner(executor), executor, screw, times
        self.source = self.inner.source

    def scan(self, side: str) -> list[PartInstance]:
        device = self.executor.kinematic_device
        assert device is not None
        if self.left and device.gone_by(self.screw, self.executor.clock()):
            self.left -= 1
            del device.gone_at[self.screw]
        return self.inner.scan(side)


def _stuck_run(pack: Pack, times: int) -> TeardownResult:
    cell = load_cell()
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, ground_truth_scene(load_device_model("seagate", pack), pack, cell).instances)
    return run_teardown(pack, cell, executor, StuckScrew(executor, "lid_screw_1", times))


def test_a_screw_still_in_is_reopened_under_its_id_and_the_record_counts_the_device(pack: Pack) -> None:
    result = _stuck_run(pack, 2)
    assert result.run.reopened == (("lid_screw_1", "still in the device after its removal was reported"),) * 2
    assert result.complete and result.audit.passed
    assert len(result.removed) == len(result.seen.instances) == 30 and result.removed.count("lid_screw_1") == 1


def test_a_screw_still_in_after_every_try_of_its_unscrew_blocks_it(pack: Pack) -> None:
    tries = pack.templates[pack.labels["screw"].actions[0]].retry.tries
    result = _stuck_run(pack, tries)
    assert len(result.run.reopened) == tries and not result.complete
    assert result.run.blocked["lid_screw_1"] == (f"unscrew: still in the device after its removal was reported, "
                                                 f"{tries} times")
    assert result.verdict.truth is not None and "lid_screw_1" in {p.part for p in result.verdict.truth.left}
