"""A resume starts from where the parts and the budgets are: a part the journal saw and did not see
removed stays in the graph until a re-scan explains its absence (``vanished``), and the retry
budget a failure spent is not given back by a kill (kinematic executor, the journal's kill hook)."""
from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from egrap import teardown_run
from egrap.teardown_progress import Progress
from egrap.teardown_run import RunRecord, new_config, run_in_folder
from engine.defaults import DEFAULT_CELL
from engine.loop.journal import JOURNAL_NAME, RecordKill, kill_after, read_journal
from engine.protocols.executor import Executor
from engine.protocols.scanner import Scanner
from engine.scene.model import PartInstance


def _config(faults: Sequence[str] = ()) -> dict[str, Any]:
    return new_config("hdd_3_5", "samsung", 5, DEFAULT_CELL, "kinematic", list(faults), scanner="oracle")


def run_session(config: dict[str, Any], folder: Path, kill_at: int | None = None) -> RunRecord | None:
    """One session of the run in ``folder`` (a resume where it has a journal), killed right after
    journal line ``kill_at`` where given (then None)."""
    state = read_journal(folder / JOURNAL_NAME) if (folder / JOURNAL_NAME).is_file() else None
    try:
        return run_in_folder(config, folder, Progress(state.offset if state else 0.0), state, drawings=False,
                             durable=False, after_record=kill_after(kill_at) if kill_at else None)
    except RecordKill:
        return None


def _records(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines()]


class FirstScanMisses:
    """A scanner that misses one part in its first scan (as a detector may), and sees as the
    oracle it wraps after that: the perception boundary, nothing else faked."""

    def __init__(self, scanner: Scanner, part_id: str):
        self.scanner, self.part_id, self.scans = scanner, part_id, 0
        self.source = scanner.source

    def scan(self, side: str) -> list[PartInstance]:
        self.scans += 1
        parts = list(self.scanner.scan(side))
        return [p for p in parts if p.id != self.part_id] if self.scans == 1 else parts


@pytest.mark.parametrize("missed, explained", [
    ("case_bottom_screw_1", True),  # ready: a scan that misses it explains its absence, as in a run never killed
    ("lid", False),  # not ready (its screws in): a scan that misses it changes nothing, it stays
])
def test_a_part_seen_before_the_kill_stays_until_a_rescan_explains_its_absence(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, missed: str, explained: bool) -> None:
    reference = run_session(_config(), tmp_path / "reference")
    assert reference is not None
    records = _records(tmp_path / "reference")
    k = next(n for n, r in enumerate(records, 1) if r["kind"] == "seen" and missed in {p["id"] for p in r["parts"]})
    folder = tmp_path / "run"
    assert run_session(_config(), folder, k) is None  # killed right after the scan that first saw it
    state = read_journal(folder / JOURNAL_NAME)
    assert missed in {part.id for part in state.resumed().present}  # in the graph again at the resume
    build = teardown_run.build_executor

    def build_missing(*args: Any) -> tuple[Executor, Scanner]:
        executor, scanner = build(*args)
        return executor, FirstScanMisses(scanner, missed)

    monkeypatch.setattr(teardown_run, "build_executor", build_missing)
    record = run_session(_config(), folder)
    assert record is not None and record.result.complete, record and record.result.audit.summary()
    resumed = _records(folder)[k:]
    vanished = [n for n, r in enumerate(resumed) if r["kind"] == "vanished"]
    assert [resumed[n]["part"] for n in vanished] == [missed] * explained
    if explained:  # by the first re-scan, before any work; a later one sees it again, and it comes out
        assert not any(r["kind"] == "outcome" and r["part"] for r in resumed[:vanished[0]])
        assert any(r["kind"] == "removed" and r["part"] == missed for r in resumed[vanished[0]:])
    assert [r["part"] for r in resumed if r["kind"] == "removed"].count(missed) == 1
    assert set(record.result.removed) == set(reference.result.removed)


def test_a_retry_spent_before_the_kill_stays_spent(tmp_path: Path) -> None:
    config = _config(["failed_engagement=0.3"])
    reference = run_session(config, tmp_path / "reference")
    assert reference is not None
    records = _records(tmp_path / "reference")
    k, failed = next((n, r["interval"]) for n, r in enumerate(records, 1)
                     if r["kind"] == "outcome" and not r["success"] and r["interval"]["role"] == "operate")
    folder = tmp_path / "run"
    assert run_session(config, folder, k) is None  # killed right after the failure's outcome
    assert read_journal(folder / JOURNAL_NAME).resumed().tries.attempts[failed["part"]] == failed["attempt"] + 1
    run_session(config, folder)
    again = next(r["interval"] for r in _records(folder)[k:] if r["kind"] == "outcome"
                 and r["part"] == failed["part"] and r["interval"]["template"] == failed["template"])
    assert again["attempt"] == failed["attempt"] + 1  # the next try, not the first again


def test_a_hold_open_at_a_kill_is_let_go_first_however_often_the_resume_is_killed(tmp_path: Path) -> None:
    config = _config()
    reference = run_session(config, tmp_path / "reference")
    assert reference is not None
    records = _records(tmp_path / "reference")
    k, take = next((n, r["interval"]) for n, r in enumerate(records, 1)
                   if r["kind"] == "outcome" and r["interval"]["role"] == "take_hold")
    folder = tmp_path / "run"
    assert run_session(config, folder, k) is None  # killed holding
    assert run_session(config, folder, k + 1) is None  # and its resume, right after its session record
    record = run_session(config, folder)
    assert record is not None and record.result.complete
    last = _records(folder)[k + 1:]
    outcomes = [r["interval"] for r in last if r["kind"] == "outcome"]
    let_go = next(n for n, i in enumerate(outcomes) if i["role"] == "let_go")
    assert outcomes[let_go]["held"] == take["held"] and outcomes[let_go]["arm"] == take["arm"]
    assert all(i["role"] == "retreat" for i in outcomes[:let_go])  # nothing but the others getting clear first
    held_at = next(n for n, r in enumerate(last) if r["kind"] == "holding" and r["interval"]["held"] == take["held"])
    let_go_at = next(n for n, r in enumerate(last) if r["kind"] == "outcome" and r["interval"]["role"] == "let_go")
    assert held_at < let_go_at  # on record as held till the let-go


def test_a_part_keeps_its_number_in_a_documented_order_over_a_resume(tmp_path: Path) -> None:
    """The laptop's heat-sink screws are loosened in their numbered (star) order: killed right after
    the scan that saw them, the resumed run still knows each screw's number and keeps the order."""
    config = new_config("laptop_14", None, 1, None, "kinematic", [], scanner="oracle")
    reference = run_session(config, tmp_path / "reference")
    assert reference is not None and reference.result.complete
    records = _records(tmp_path / "reference")
    k, numbered = next((n, {p["id"]: p["sequence"] for p in r["parts"] if "sequence" in p})
                       for n, r in enumerate(records, 1)
                       if r["kind"] == "seen" and any("sequence" in p for p in r["parts"]))
    folder = tmp_path / "run"
    assert run_session(config, folder, k) is None
    state = read_journal(folder / JOURNAL_NAME)
    assert {part: state.seen[part].sequence for part in numbered} == numbered
    record = run_session(config, folder)
    assert record is not None and record.result.complete, record and record.result.audit.summary()
    order = [r["part"] for r in _records(folder) if r["kind"] == "outcome" and r["part"] in numbered
             and r["interval"]["role"] == "operate" and r["success"]]
    assert order == sorted(order, key=numbered.__getitem__)
