"""The audit's look after every reveal (``engine.audit.looks``): no part is lifted or carried off
from the area a revealing part's removal uncovered before a scan has looked at it since, checked
from the run's record alone (its intervals and its scans), never from the loop's own reasons."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from engine.audit.checks import audit_run
from engine.audit.looks import revealing_rules
from engine.cell.loader import load_cell
from engine.loop.teardown import ScanTimes, run_teardown
from engine.pack.loader import load_pack
from engine.scene.model import Scene
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner
from tests.conftest import CELL, DRIVE, egrap
from tests.test_reveal_scan import PARTS


def records(path: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def write_records(path: Path, rows: list[dict[str, object]]) -> None:
    path.write_text("".join(json.dumps(row) + "\n" for row in rows))


def without_scan_after_removal_of(rows: list[dict[str, object]], part: str) -> list[dict[str, object]]:
    """The journal ``rows`` less the scan that followed ``part``'s removal (the look after it)."""
    out = rows.index(next(r for r in rows if r["kind"] == "removed" and r["part"] == part))
    scan = next(i for i in range(out, len(rows)) if rows[i]["kind"] == "scan")
    return rows[:scan] + rows[scan + 1:]


@pytest.fixture(scope="module")
def hdd_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real teardown of the shipped hdd_3_5 on the kinematic executor, the oracle scanner seeing."""
    folder = tmp_path_factory.mktemp("looks") / "run"
    done = egrap("teardown", "--executor", "kinematic", "--seed", "1", "--run-dir", str(folder))
    assert done.returncode == 0, done.stdout + done.stderr
    return folder


def test_the_pack_s_access_and_covers_rules_say_which_removals_reveal() -> None:
    assert revealing_rules(load_pack("hdd_3_5")) == {
        "lid": "lid_blocks_internals", "platter_holder": "holder_clamps_platter", "platter": "upper_platter_first",
        "pcb": "pcb_before_case"}


def test_a_real_teardown_looks_after_every_reveal(hdd_run: Path) -> None:
    report = json.loads((hdd_run / "report.json").read_text())
    assert report["result"] == "complete" and report["audit"].startswith("passed")
    rows = records(hdd_run / "journal.jsonl")
    reveals = [r for r in rows if r["kind"] == "removed" and r["part"] in ("lid", "platter_holder", "pcb")]
    assert len(reveals) == 3  # the run did uncover areas: the check had something to judge


def test_a_record_with_no_scan_after_the_lid_came_off_fails_the_audit_naming_the_lift(
        hdd_run: Path, tmp_path: Path) -> None:
    folder = tmp_path / "doctored"
    folder.mkdir()
    rows = records(hdd_run / "journal.jsonl")
    write_records(folder / "journal.jsonl", without_scan_after_removal_of(rows, "lid"))
    lid_out = next(r["t"] for r in rows if r["kind"] == "removed" and r["part"] == "lid")
    done = egrap("teardown", "--resume", str(folder))  # the outputs written again from the journal alone
    assert done.returncode == 1, done.stdout + done.stderr
    report = json.loads((folder / "report.json").read_text())
    assert report["result"] == "audit failed"
    looks = [v for v in report["audit_violations"] if v.startswith("look_after_reveal")]
    actuator = next(v for v in looks if ": actuator is lifted (remove_component)" in v)
    assert "[lid_blocks_internals]" in actuator
    assert f"from the area lid uncovered, its removal ended at {lid_out:.2f} s" in actuator
    assert "the last scan before it ran 0.00-0.00 s" in actuator
    assert all("the area lid uncovered" in v for v in looks)  # the later looks were there
    assert any(": platter_holder is lifted" in v for v in looks)
    assert "the audit found:" in done.stdout + done.stderr
    assert actuator in (folder / "teardown.log").read_text()


def test_a_part_beside_the_uncovered_area_is_not_flagged() -> None:
    # the holder lies over the platter; the actuator beside it goes after the holder is out
    pack, cell = load_pack(DRIVE), load_cell(CELL)
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, PARTS)
    scans = ScanTimes()
    result = run_teardown(pack, cell, executor, KinematicOracleScanner(executor), listener=scans)
    assert result.complete, result.run.summary()
    holder_out = next(i.end for i in result.intervals if i.part == "platter_holder" and i.template == "drop_component")
    actuator_lift = next(i.start for i in result.intervals if i.part == "actuator" and i.template == "remove_component")
    assert holder_out <= actuator_lift
    scene = Scene(result.seen.instances, "top")
    assert audit_run(pack, scene, cell, result.intervals, scans=scans.spans).passed
    unlooked = [s for s in scans.spans if not holder_out <= s[0] <= actuator_lift]
    report = audit_run(pack, scene, cell, result.intervals, scans=unlooked)
    assert [(v.check, v.intervals[0].part) for v in report.violations] == [("look_after_reveal", "platter")]
    assert "from the area platter_holder uncovered" in report.violations[0].message
