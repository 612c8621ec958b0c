"""The pack's expectations gate the work: a part that expected fasteners would hold (by the pack's
precedence rules) is not lifted until they are all seen or re-scans looked for them; still missing,
the run stops with the reason and every arm home, the part never lifted."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from egrap import teardown_run
from egrap.teardown_run import RunRecord, new_config
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.defaults import DEFAULT_CELL
from engine.loop.expectations import held_by
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.loop.teardown import LOOKS_AGAIN, run_perceived, run_teardown
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.scanner import Scanner
from engine.records import Interval
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from engine.scheduling.state import AT_HOME
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner
from executors.sim import SimExecutor
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.scanner import OracleScanner
from tests.conftest import REPO, egrap, uncounted_hdd
from tests.test_resume_state import run_session

MISSED = "lid_screw_3"


class Misses:
    """A perception that misses one part in its first ``looks`` scans (every scan: None), and sees
    as the oracle it wraps otherwise: the perception boundary, nothing else faked."""

    def __init__(self, inner: Scanner, part_id: str, looks: int | None = None):
        self.inner, self.part_id, self.looks, self.scans = inner, part_id, looks, 0
        self.source = inner.source

    def scan(self, side: str) -> list[PartInstance]:
        self.scans += 1
        parts = list(self.inner.scan(side))
        missing = self.looks is None or self.scans <= self.looks
        return [p for p in parts if p.id != self.part_id] if missing else parts


class MissesFromAbove(Misses):
    """Misses the part in every scan; a look from its other viewpoints (``LooksAgain``) sees it
    where ``found`` (else misses it there too)."""

    def __init__(self, inner: Scanner, part_id: str, found: bool):
        super().__init__(inner, part_id)
        self.found, self.looked_again = found, 0

    def look_again(self, side: str) -> list[PartInstance]:
        self.looked_again += 1
        return list(self.inner.scan(side)) if self.found else self.scan(side)


def _pack(folder: Path, expected: str) -> Path:
    """The HDD pack with no expected counts but its lid screw's, ``expected_count: EXPECTED``: one
    count gates, alone."""
    path = uncounted_hdd(folder) / "pack.yaml"
    text = path.read_text()
    screw = "    description: Lid screw (seven on the drives in the paper).\n"
    assert screw in text
    path.write_text(text.replace(screw, f"{screw}    expected_count: {expected}\n"))
    return folder


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _kinematic(pack: Pack, cell: Cell) -> KinematicExecutor:
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, ground_truth_scene(load_device_model("seagate", pack), pack, cell).instances)
    return executor


def _run(pack: Pack, cell: Cell, looks: int | None) -> tuple[Scheduler, Any, Misses]:
    executor = _kinematic(pack, cell)
    scanner = Misses(KinematicOracleScanner(executor), MISSED, looks)
    scheduler = Scheduler(pack, cell, executor)
    return scheduler, run_perceived(scheduler, scanner, device="seagate"), scanner


def test_a_lid_screw_never_seen_stops_the_run_before_the_lid_is_lifted(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(_pack(tmp_path / "pack", "7"))
    scheduler, run, scanner = _run(pack, cell, None)
    assert not any(i.part == "lid" for i in run.intervals)  # never touched, let alone lifted
    assert "lid" not in run.removed and len([p for p in run.removed if p.startswith("lid_screw")]) == 6
    assert run.blocked["lid"] == (f"expected 7 screw, saw 6 after {LOOKS_AGAIN} re-scans looked for them: "
                                  "lid not lifted (rule lid_screws_hold_lid)")
    assert scheduler.executor.stopped and "the pack expects parts no scan saw" in scheduler.executor.stop_reason
    state = scheduler.state
    assert all(math.dist(state.pose[arm], cell.arms[arm].home) <= AT_HOME for arm in cell.arms)
    assert run.intervals[-1].role.value == "retreat"  # taken home by the loop before it stopped
    assert scanner.scans >= 1 + LOOKS_AGAIN  # the first look, then the re-scans that looked for it


def test_a_lid_screw_missed_at_first_and_seen_on_a_re_scan_lets_the_run_complete(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(_pack(tmp_path / "pack", "7"))
    executor = _kinematic(pack, cell)
    scanner = Misses(KinematicOracleScanner(executor), MISSED, 1)
    result = run_teardown(pack, cell, executor, scanner, device="seagate")
    assert result.complete and result.stopped is None, result.stopped
    assert MISSED in result.removed and "lid" in result.removed
    lid = min(i.start for i in result.intervals if i.part == "lid")
    screw_out = max(i.end for i in result.intervals if i.part == MISSED)
    assert screw_out <= lid  # the screw seen late still came out before the lid was lifted


@pytest.mark.parametrize("found", [True, False])
def test_a_scanner_with_other_viewpoints_is_asked_to_look_from_them(tmp_path: Path, cell: Cell, found: bool) -> None:
    pack = load_pack(_pack(tmp_path / "pack", "7"))
    executor = _kinematic(pack, cell)
    scanner = MissesFromAbove(KinematicOracleScanner(executor), MISSED, found)
    result = run_teardown(pack, cell, executor, scanner, device="seagate")
    assert scanner.looked_again == (1 if found else LOOKS_AGAIN)
    assert result.complete is found and ("lid" in result.removed) is found
    if not found:
        assert result.run.blocked["lid"].startswith(f"expected 7 screw, saw 6 after {LOOKS_AGAIN} re-scans from "
                                                    "other viewpoints looked for them: lid not lifted")


@pytest.mark.parametrize("expected, stops", [
    ("{min: 6, max: 8}", False),  # six seen is within the range: the lid is tried (and held by the seventh)
    ("{min: 7, max: 8}", True),
    ("{by_device: {seagate: 6}, min: 7, max: 7}", False),  # the device's own count wins over the default
    ("{by_device: {samsung: 6}, min: 7, max: 7}", True),   # another family's does not
    ("{by_device: {samsung: 7}}", False),                  # no count for this family: nothing expected
])
def test_a_range_and_a_per_device_count_gate_by_their_least(tmp_path: Path, cell: Cell, expected: str,
                                                            stops: bool) -> None:
    pack = load_pack(_pack(tmp_path / "pack", expected))
    _, run, _ = _run(pack, cell, None)
    assert run.blocked["lid"].startswith("expected ") is stops
    assert any(i.part == "lid" for i in run.intervals) is not stops


def test_an_optional_part_that_is_absent_holds_nothing_back(tmp_path: Path, cell: Cell) -> None:
    folder = _pack(tmp_path / "pack", "7")
    path = folder / "pack.yaml"  # the platter may be absent (a drive sold without it): min 0
    path.write_text(path.read_text().replace("  platter:\n    category: component\n",
                                             "  platter:\n    category: component\n"
                                             "    expected_count: {min: 0, max: 1}\n"))
    pack = load_pack(folder)
    assert pack.labels["platter"].expects("seagate") is not None
    executor = _kinematic(pack, cell)
    result = run_teardown(pack, cell, executor, KinematicOracleScanner(executor), device="seagate")
    assert result.complete, result.stopped


def test_a_range_whose_min_is_above_its_max_is_refused_where_it_is_written(tmp_path: Path) -> None:
    folder = _pack(tmp_path / "pack", "{min: 8, max: 6}")
    done = egrap("validate", str(folder))
    assert done.returncode != 0
    line = next(n for n, text in enumerate((folder / "pack.yaml").read_text().splitlines(), 1)
                if "expected_count" in text)
    assert f"pack.yaml:{line}:" in done.stderr + done.stdout
    assert "min (8) is above its max (6)" in done.stderr + done.stdout


@pytest.mark.parametrize("expected, message", [
    ("seven", "labels.screw.expected_count: expected an integer or a mapping, got a string 'seven'"),
    ("{min: 3}", "labels.screw.expected_count: 'max' is a dependency of 'min'"),
    ("{by_device: {seagate: {min: 9}}}", "labels.screw.expected_count.by_device.seagate: missing required key 'max'"),
    ("{mn: 3, max: 4}", "unknown key 'mn'; did you mean 'min'?"),
])
def test_a_malformed_expected_count_is_refused_where_it_is_written(tmp_path: Path, expected: str,
                                                                   message: str) -> None:
    folder = _pack(tmp_path / "pack", expected)
    done = egrap("validate", str(folder))
    assert done.returncode != 0 and message in done.stdout + done.stderr


@pytest.fixture
def scanner_misses_a_screw(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every teardown's scanner never reports one lid screw (``MISSED``), as a detector may miss it."""
    build = teardown_run.build_executor

    def missing(*args: Any, **kwargs: Any) -> tuple[Any, Scanner]:
        backend, scanner = build(*args, **kwargs)
        return backend, Misses(scanner, MISSED)

    monkeypatch.setattr(teardown_run, "build_executor", missing)


@pytest.mark.usefixtures("scanner_misses_a_screw")
def test_the_command_stops_before_the_lid_and_exits_1_with_the_reason(tmp_path: Path) -> None:
    folder = _pack(tmp_path / "pack", "7")
    run = tmp_path / "run"
    done = egrap("teardown", "--pack", str(folder), "--executor", "kinematic", "--device", "seagate",
                 "--seed", "1", "--run-dir", str(run), "--no-live")
    assert done.returncode == 1
    report = json.loads((run / "report.json").read_text())
    assert report["result"] == "incomplete"
    log = (run / "teardown.log").read_text()
    assert "expected 7 screw, saw 6 after" in log and "lid not lifted (rule lid_screws_hold_lid)" in log
    removed = [json.loads(line) for line in (run / "journal.jsonl").read_text().splitlines()]
    assert not any(r.get("kind") == "removed" and r.get("part") == "lid" for r in removed)


# -- the audit: the truth where there is one, the pack's expectations otherwise ----------------------
def _lifted_over_a_screw_never_seen(pack: Pack, cell: Cell) -> tuple[Scene, list[Interval]]:
    """The seagate drive scheduled as if ``MISSED`` were not there: what the scans saw, and a timeline
    that lifts the lid with six of its seven screws out."""
    truth = ground_truth_scene(load_device_model("seagate", pack), pack, cell)
    seen = replace(truth, instances=tuple(p for p in truth.instances if p.id != MISSED))
    executor = KinematicExecutor()
    executor.setup(cell)
    with executor:
        return seen, list(Scheduler(pack, cell, executor).run(seen).intervals)


def test_the_audit_flags_a_lid_lifted_with_fewer_screws_seen_than_the_pack_expects(tmp_path: Path,
                                                                                 cell: Cell) -> None:
    plain = load_pack(uncounted_hdd(tmp_path / "plain"))
    seen, intervals = _lifted_over_a_screw_never_seen(plain, cell)
    assert audit_run(plain, seen, cell, intervals).passed  # by what was seen alone, nothing is wrong
    pack = load_pack(_pack(tmp_path / "pack", "{by_device: {seagate: 7}}"))
    report = audit_run(pack, seen, cell, intervals, device="seagate")
    assert not report.passed
    flagged = {(v.check, v.rule, v.intervals[0].part) for v in report.violations}
    assert ("expected_count", "lid_screws_hold_lid", "lid") in flagged
    assert all(v.check == "expected_count" for v in report.violations)
    assert "lid (lid) is worked on at" in report.violations[0].message
    assert "with 6 screw seen where the pack expects 7" in report.violations[0].message
    assert audit_run(pack, seen, cell, intervals, device="samsung").passed  # no count for that family


def test_the_audit_flags_the_lid_lifted_over_a_screw_the_truth_still_holds(tmp_path: Path, cell: Cell) -> None:
    pack = load_pack(uncounted_hdd(tmp_path / "pack"))
    seen, intervals = _lifted_over_a_screw_never_seen(pack, cell)
    truth = ground_truth_scene(load_device_model("seagate", pack), pack, cell).instances
    report = audit_run(pack, seen, cell, intervals, truth=truth)
    assert not report.passed
    lid = next(v for v in report.violations if v.intervals[0].part == "lid")
    assert (lid.check, lid.rule) == ("precedence", "lid_screws_hold_lid")
    assert f"while {MISSED} is in place (never removed)" in lid.message
    full = replace(seen, instances=truth)
    assert audit_run(pack, full, cell, intervals, truth=truth).violations == report.violations  # the same parts


@pytest.fixture
def unseen_screw_run(tmp_path: Path, scanner_misses_a_screw: None) -> tuple[int, Path]:
    """``egrap teardown`` on the kinematic executor whose scanner never reports one lid screw (a
    pack that expects no count: the lid is tried, and its screw holds it): the exit code and the
    run folder."""
    run = tmp_path / "run"
    done = egrap("teardown", "--pack", str(uncounted_hdd(tmp_path / "pack")), "--executor", "kinematic",
                 "--device", "seagate", "--seed", "1",
                 "--run-dir", str(run), "--no-live")
    return done.returncode, run


def test_a_teardown_over_a_screw_no_scan_saw_fails_the_audit_by_the_truth_and_exits_1(
        unseen_screw_run: tuple[int, Path]) -> None:
    code, run = unseen_screw_run
    assert code == 1
    report = json.loads((run / "report.json").read_text())
    assert report["result"] == "audit failed" and report["audit"].startswith("failed")
    log = (run / "teardown.log").read_text()
    assert "precedence [lid_screws_hold_lid]: lid is worked on at" in log
    assert f"while {MISSED} is in place (never removed)" in log


@pytest.mark.slow
def test_the_sims_truth_fails_the_audit_of_a_lid_worked_on_over_a_screw_never_seen(tmp_path: Path) -> None:
    pack, cell = load_pack(uncounted_hdd(tmp_path / "pack")), load_cell()
    with SimExecutor("seagate", seed=2) as executor:
        executor.setup(cell)
        executor.load_device(pack, ())
        result = run_teardown(pack, cell, executor, Misses(OracleScanner(lambda: executor.world, pack), MISSED))
    assert result.verdict.truth is not None and MISSED in {p.id for p in result.verdict.truth.instances}
    assert not result.audit.passed and not result.complete
    assert any((v.check, v.rule, v.intervals[0].part) == ("precedence", "lid_screws_hold_lid", "lid")
               and f"while {MISSED} is in place" in v.message for v in result.audit.violations)


def test_the_outputs_rebuilt_from_the_journal_audit_by_the_same_truth(unseen_screw_run: tuple[int, Path]) -> None:
    _, run = unseen_screw_run
    report = json.loads((run / "report.json").read_text())
    unseen = {p["id"] for p in report["verdict"]["unseen"]}  # what the audit checked besides the parts seen
    assert MISSED in unseen and "case" in unseen and "lid" not in unseen  # the run stopped before the layers below
    state = read_journal(run / JOURNAL_NAME)
    pack = load_pack(state.config["pack"])
    rebuilt, data = teardown_run.journal_summary(state, pack, load_cell(state.config["cell"]))
    assert rebuilt.audit.violations and data["audit"] == report["audit"] and data["result"] == "audit failed"


def test_a_resumed_run_counts_the_parts_its_journal_saw(tmp_path: Path) -> None:
    pack = str(_pack(tmp_path / "pack", "7"))
    config = new_config(pack, "seagate", 5, DEFAULT_CELL, "kinematic", [], scanner="oracle")

    def run(folder: Path, kill_at: int | None = None) -> RunRecord | None:
        return run_session(config, folder, kill_at)

    assert run(tmp_path / "reference") is not None
    records = [json.loads(line) for line in (tmp_path / "reference" / JOURNAL_NAME).read_text().splitlines()]
    screws = [n for n, r in enumerate(records, 1) if r["kind"] == "removed" and r["part"].startswith("lid_screw")]
    folder = tmp_path / "run"
    assert run(folder, screws[-1]) is None  # killed with every lid screw out, the lid not yet lifted
    record = run(folder)  # the screws it removed are seen no more, but they were seen: the lid goes
    assert record is not None and record.result.complete, record and record.result.stopped
    assert "lid" in record.result.removed


def test_what_an_expected_label_holds_comes_from_the_pack_s_precedence_rules_on_its_side(tmp_path: Path) -> None:
    folder = _pack(tmp_path / "pack", "7")
    path = folder / "pack.yaml"
    text = path.read_text()
    for label in ("platter_holder_screw", "case_bottom_screw"):
        text = text.replace(f"  {label}:\n    category: fastener\n",
                            f"  {label}:\n    category: fastener\n    expected_count: 5\n")
    text = text.replace("rules:\n", "rules:\n  - name: fasteners_before_covers\n    kind: precedence\n"
                                    "    before: {category: fastener, layer: [L1, L3]}\n"
                                    "    after: {category: [cover, chassis]}\n"
                                    "    relation: {type: all}\n", 1)
    path.write_text(text)
    pack = load_pack(folder)
    assert held_by(pack) == {"screw": {"lid"}, "platter_holder_screw": {"platter_holder", "platter"},
                             "case_bottom_screw": {"pcb", "case"}}  # not the lid: rules link one side's parts
    assert not pack.holding_rules("case_bottom_screw", "lid") and not pack.holding_rules("screw", "case")
    assert [r.name for r in pack.holding_rules("platter_holder_screw", "platter")] == ["holder_screws_hold_platter"]


@pytest.mark.parametrize("family", ["samsung", "seagate", "western_digital"])
def test_the_hdd_pack_expects_what_each_of_its_device_models_holds(family: str) -> None:
    pack = load_pack(REPO / "device_packs" / "hdd_3_5")
    model = ground_truth_scene(load_device_model(family, pack), pack, load_cell())
    held = {label: sum(p.label == label for p in model.instances) for label in pack.labels}
    for label, count in held.items():
        expected = pack.labels[label].expects(family)
        assert expected is not None and expected.low <= count <= expected.high, (label, count, expected)
    assert all(pack.labels[label].expects(family).low == count for label, count in held.items())  # type: ignore[union-attr]


def test_the_pack_without_counts_expects_nothing_and_keeps_everything_else() -> None:
    pack = load_pack(REPO / "device_packs" / "hdd_3_5")
    plain = pack.without_counts()
    assert all(label.expects(family) is None for label in plain.labels.values()
               for family in (None, "samsung", "seagate", "western_digital"))
    assert list(plain.labels.values()) == [replace(label, expected_count=None) for label in pack.labels.values()]
    assert (plain.rules, plain.templates, plain.layers) == (pack.rules, pack.templates, pack.layers)
    assert pack.labels["screw"].expects("seagate") is not None  # the pack itself is left as it was


def _shipped_run(cell: Cell, missed: str, looks: int | None) -> tuple[Scheduler, Any]:
    pack = load_pack(REPO / "device_packs" / "hdd_3_5")
    executor = _kinematic(pack, cell)
    scheduler = Scheduler(pack, cell, executor)
    scanner = Misses(KinematicOracleScanner(executor), missed, looks)
    return scheduler, run_perceived(scheduler, scanner, device="seagate")


def test_an_actuator_never_seen_keeps_the_drive_from_being_turned_over(cell: Cell) -> None:
    """The shipped pack expects one actuator: with none seen, the top side's other parts go, the
    drive is not turned over (its case would go with the actuator in it) and the run stops saying why."""
    scheduler, run = _shipped_run(cell, "actuator", None)
    assert "platter" in run.removed and "actuator" not in run.removed
    assert not any(i.to_side for i in run.intervals) and "case" not in run.removed  # never turned, case untouched
    assert run.blocked["device:top->bottom"] == (f"expected 1 actuator, saw 0 after {LOOKS_AGAIN} re-scans looked for "
                                                 "them: the device not turned over from 'top' (what that side holds "
                                                 "goes out first)")
    assert scheduler.executor.stopped and "expected 1 actuator, saw 0" in scheduler.executor.stop_reason
    assert all(math.dist(scheduler.state.pose[arm], cell.arms[arm].home) <= AT_HOME for arm in cell.arms)


def test_an_actuator_missed_at_first_and_seen_on_a_re_scan_lets_the_drive_turn(cell: Cell) -> None:
    _, run = _shipped_run(cell, "actuator", 3)
    assert "actuator" in run.removed and "case" in run.removed and not run.blocked, run.blocked
    turn = min(i.start for i in run.intervals if i.to_side)
    assert max(i.end for i in run.intervals if i.part == "actuator") <= turn
