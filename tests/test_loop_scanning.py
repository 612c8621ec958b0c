"""The closed loop: parts enter the graph from scans only; late parts, re-opened and slipped parts."""
from __future__ import annotations

from collections.abc import Sequence

import pytest

from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.loop.teardown import run_teardown
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.scene.model import PartInstance, Scene
from engine.scene.sides import sides_in_order
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner
from executors.sim import SimExecutor
from sim.faults import SimFaults
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.scanner import OracleScanner


class Record(RunListener):
    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        self.events += [("seen", p.id) for p in parts]

    def removed(self, part_id: str, at: float) -> None:
        self.events.append(("removed", part_id))

    def turned(self, side: str, at: float) -> None:
        self.events.append(("turned", side))

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self.events.append(("reopened", part_id))

    def index(self, kind: str, what: str) -> int:
        return self.events.index((kind, what))


@pytest.fixture(scope="module")
def hdd() -> tuple[Pack, Cell]:
    return load_pack("hdd_3_5"), load_cell()


def _kinematic(pack: Pack, cell: Cell, device: str = "seagate") -> tuple[KinematicExecutor, Scene]:
    truth = ground_truth_scene(load_device_model(device, pack), pack, cell)
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, truth.instances)
    return executor, truth


def test_parts_enter_only_from_scans_lid_first_then_internals_then_bottom(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor, truth = _kinematic(pack, cell)
    record = Record()
    result = run_teardown(pack, cell, executor, KinematicOracleScanner(executor), listener=record)
    assert result.complete and result.audit.passed
    assert sorted(result.removed) == sorted(p.id for p in truth.instances)
    _, bottom = sides_in_order(pack)
    lid_off = record.index("removed", "lid")
    for part in truth.instances:
        seen_at = record.index("seen", part.id)
        if pack.side_of(part.label) == bottom:
            assert seen_at > record.index("turned", bottom), part.id
        elif pack.labels[part.label].layer != "L1":
            assert seen_at > lid_off, f"{part.id} seen before the lid was off"
    assert result.seen.source.startswith("oracle (simulated ground truth)")


class MissesAtFirst:
    """A perception that misses one screw until the device has been looked at ``misses`` times
    (the camera's boundary: what a real detector does with a glint)."""

    def __init__(self, inner: KinematicOracleScanner, hidden: str, misses: int):
        self.inner, self.hidden, self.misses = inner, hidden, misses
        self.source = inner.source

    def scan(self, side: str) -> list[PartInstance]:
        self.misses -= 1
        return [p for p in self.inner.scan(side) if not (self.misses >= 0 and p.id == self.hidden)]


def test_a_screw_found_late_is_inserted_before_what_it_holds_and_the_lift_recovers(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor, _ = _kinematic(pack, cell)
    scanner = MissesAtFirst(KinematicOracleScanner(executor), "lid_screw_5", misses=1)
    record = Record()
    result = run_teardown(pack, cell, executor, scanner, listener=record)
    assert result.run.complete, result.run.summary()
    # the audit, which knows every part the scans saw, calls the guarded try before the screw unsafe
    assert [v.rule for v in result.audit.violations] == ["lid_screws_hold_lid"]
    assert "lid is worked on" in result.audit.violations[0].message and not result.complete
    # the lid met resistance from the screw nobody had seen; the re-scan found it, the lid waited for it
    lid_lifts = [i for i in result.intervals if i.part == "lid" and i.template == "lift_cover"]
    assert [i.outcome for i in lid_lifts] == ["resistance_stop", "success"]
    assert any(p == "lid" and "lid_screw_5" in how for p, how in result.run.recoveries)
    screw_out = next(i.end for i in result.intervals if i.part == "lid_screw_5" and i.template == "drop_screw")
    assert screw_out <= lid_lifts[1].start


def test_without_a_rescan_explanation_the_lift_stays_blocked_and_the_arms_stop(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor, _ = _kinematic(pack, cell)
    scanner = MissesAtFirst(KinematicOracleScanner(executor), "lid_screw_5", misses=10**6)
    result = run_teardown(pack, cell, executor, scanner)
    assert not result.complete
    assert "lid" in result.run.blocked and "resistance_stop" in result.run.blocked["lid"]
    assert result.stopped and executor.stopped and "no recovery left" in executor.stop_reason


def test_the_sim_oracle_sees_what_is_uncovered_on_the_side_up_and_never_a_missing_screw(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor = SimExecutor("seagate", seed=0, faults=SimFaults.parse(["missing_screw=0.5"]))
    with executor:
        executor.setup(cell)
        executor.load_device(pack, ())
        world = executor.world
        assert world is not None
        top, bottom = sides_in_order(pack)
        seen = {p.id: p for p in OracleScanner(lambda: world, pack).scan(top)}
        truth = {p.id: p for p in ground_truth_scene(world.model, pack, cell).instances}
        missing = world.missing
        assert missing and not missing & set(seen)
        on_lid = {p for p, part in world.model.parts.items() if part.host == "lid"}
        assert set(seen) == {"lid"} | (on_lid - missing)
        for part_id, part in seen.items():
            assert part.position == pytest.approx(truth[part_id].position, abs=1e-9)
        assert OracleScanner(lambda: world, pack).scan(bottom) == []  # that side is down


@pytest.mark.slow
def test_a_sim_teardown_with_stuck_screws_and_leaks_recovers_and_matches_the_world(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor = SimExecutor("western_digital", seed=11,
                           faults=SimFaults.parse(["screw_not_out=0.2", "vacuum_leak=0.2"]))
    with executor:
        executor.setup(cell)
        executor.load_device(pack, ())
        result = run_teardown(pack, cell, executor, OracleScanner(lambda: executor.world, pack))
        world = executor.world
        assert world is not None
        struck = {f for f, _ in world.dice.struck}
        assert {"screw_not_out", "vacuum_leak"} <= struck
        assert result.run.reopened and result.run.recoveries
        assert result.complete and result.audit.passed, result.run.summary()
        where = world.locations()
        assert all(where[p].startswith("bin:") for p in result.removed)
        assert set(result.removed) == set(where) - world.missing


class StopsInTheRescan:
    """A perception whose look after the first stops the cell (its camera move met an arm) and, like
    the detector scanner then, reports the last whole view it had: not what the device holds now."""

    def __init__(self, inner: MissesAtFirst, executor: KinematicExecutor):
        self.inner, self.executor, self.source = inner, executor, inner.source
        self.last: list[PartInstance] | None = None

    def scan(self, side: str) -> list[PartInstance]:
        if self.last is None:
            self.last = self.inner.scan(side)
            return self.last
        self.executor.stop_all("collision: the camera's move met the other arm")
        return self.last


def test_a_scan_cut_short_by_a_stop_reopens_nothing_and_the_run_stops(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor, _ = _kinematic(pack, cell)
    scanner = StopsInTheRescan(MissesAtFirst(KinematicOracleScanner(executor), "lid_screw_5", misses=1), executor)
    result = run_teardown(pack, cell, executor, scanner)
    # the lid's lift met the missed screw; the re-scan for it stopped the cell: the screws taken out
    # before are not back in the device, and nothing starts after the stop
    assert any(i.part == "lid" and i.outcome == "resistance_stop" for i in result.intervals)
    assert not result.run.reopened and not result.complete
    assert executor.stopped and result.stopped
    lid_failed = max(i.end for i in result.intervals if i.part == "lid")
    assert all(i.start < lid_failed for i in result.intervals)
