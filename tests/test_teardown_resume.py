"""`egrap teardown`: the run folder, the journal, and resuming runs killed at random points."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from egrap.cli import main
from engine.loop.journal import JOURNAL_NAME, Journal, JournalError, read_journal

ROOT = Path(__file__).resolve().parents[1]
KILLER = ROOT / "tests" / "data" / "kill_teardown.py"


def _killed_run(folder: Path, n: int, where: str, *args: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(KILLER), str(n), where, "teardown", "--run-dir", str(folder), *args],
                          check=False, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-2000:]


def _removals(folder: Path) -> Counter[str]:
    lines = [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines() if line.strip()]
    return Counter(r["part"] for r in lines if r["kind"] == "removed")


@pytest.mark.slow
def test_a_complete_kinematic_teardown_writes_its_run_folder(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    assert main(["teardown", "--executor", "kinematic", "--device", "samsung", "--seed", "5",
                 "--run-dir", str(folder)]) == 0
    out = capsys.readouterr()
    assert "result          complete" in out.out and f"run folder: {folder}" in out.out
    assert "seed 5" in out.err and "/unscrew" in out.err
    names = {p.name for p in folder.iterdir()}
    assert {"report.json", "timeline.json", "gantt.png", JOURNAL_NAME, "teardown.log",
            "graph_L1.dot", "graph_L2.dot", "graph_L3.dot"} <= names
    report = json.loads((folder / "report.json").read_text())
    assert report["simulated"] is True and report["result"] == "complete"
    assert report["scanner"].startswith("oracle (simulated ground truth)")
    assert report["parts_removed"] == report["parts_seen"] == len(report["removed"])
    assert "lid" in (folder / "graph_L1.dot").read_text()
    assert main(["teardown", "--resume", str(folder)]) == 2  # complete: nothing to resume


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(3))
def test_a_kinematic_run_sigkilled_at_a_random_point_resumes_to_a_complete_teardown(tmp_path: Path, trial: int) -> None:
    rng = random.Random(trial)
    folder = tmp_path / "run"
    seed = str(rng.randrange(1000))
    _killed_run(folder, rng.randrange(1, 70), rng.choice(["started", "finished"]),
                "--executor", "kinematic", "--seed", seed)
    before = read_journal(folder / JOURNAL_NAME)
    assert before.ended is None
    assert main(["teardown", "--resume", str(folder)]) == 0
    removals = _removals(folder)
    assert max(removals.values()) == 1  # no part taken out twice
    assert set(before.removed) <= set(removals)  # nothing done forgotten
    after = read_journal(folder / JOURNAL_NAME)
    assert after.sessions == 2 and after.ended and after.ended["result"] == "complete"
    report = json.loads((folder / "report.json").read_text())
    assert sorted(report["removed"]) == sorted(removals) and report["parts_removed"] == report["parts_seen"]


@pytest.mark.slow
def test_a_sim_run_killed_after_the_lid_resumes_in_a_rebuilt_world(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    _killed_run(folder, 20, "finished", "--device", "seagate", "--seed", "2", "--scanner", "oracle")
    before = read_journal(folder / JOURNAL_NAME)
    assert "lid" in before.removed
    assert main(["teardown", "--resume", str(folder)]) == 0
    assert max(_removals(folder).values()) == 1
    report = json.loads((folder / "report.json").read_text())
    assert report["result"] == "complete" and set(before.removed) <= set(report["removed"])
    timeline = json.loads((folder / "timeline.json").read_text())["intervals"]
    lid_lifts = [i for i in timeline if i["part"] == "lid" and i["template"] == "lift_cover"]
    assert len(lid_lifts) == 1  # the lid came off in the first session and was never touched again


def test_the_journal_forgives_a_torn_last_line_and_nothing_else(tmp_path: Path) -> None:
    path = tmp_path / JOURNAL_NAME
    head = json.dumps({"kind": "run", "version": 1, "config": {"device": "x"}, "side": "top"})
    path.write_text(head + "\n" + json.dumps({"kind": "removed", "part": "a", "t": 1.0}) + '\n{"kind": "remo')
    state = read_journal(path)
    assert state.removed == ["a"] and state.torn_line
    path.write_text(head + "\n{oops\n" + json.dumps({"kind": "removed", "part": "a", "t": 1.0}) + "\n")
    with pytest.raises(JournalError, match=r":2:2: not a JSON line"):
        read_journal(path)
    path.write_text(json.dumps({"kind": "removed", "part": "a"}) + "\n")
    with pytest.raises(JournalError, match=r":1:1: kind: a journal starts with a 'run' record"):
        read_journal(path)


@pytest.mark.parametrize("durable", [True, False])
def test_a_journal_syncs_every_line_or_once_at_its_close(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         durable: bool) -> None:
    synced: list[int] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append(fd)
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    journal = Journal(tmp_path / JOURNAL_NAME, durable=durable).open()
    journal.write("run", version=1, config={"device": "x"}, side="top")
    journal.removed("a", 1.0)
    journal.close()
    assert len(synced) == (2 if durable else 1)
    assert read_journal(tmp_path / JOURNAL_NAME).removed == ["a"]  # handed to the OS whole either way


def test_a_hold_the_run_was_killed_in_counts_as_held_until_the_kill(tmp_path: Path) -> None:
    """Killed after a held unscrew and its drop, before the let-go: the journal has the take-hold
    and the operation but no holding record (it is written at the let-go). Read back, the holder
    held from its take-hold to the last interval on record, so the held operation stays covered."""
    from dataclasses import asdict

    from engine.actions.roles import Role
    from engine.loop.journal import JOURNAL_VERSION
    from engine.records import Interval

    held = "actuator_screw_4/unscrew_held"
    take = Interval("manipulation", f"{held}/hold", "hold", "vacuum", "actuator_screw_4", "hold", 10.0, 12.0,
                    "success", role=Role.TAKE_HOLD, held=held, held_template="unscrew_held")
    unscrew = Interval("tooling", held, "unscrew_held", "screwdriver", "actuator_screw_4", "unscrew", 12.0, 40.0,
                       "success")
    drop = Interval("tooling", "actuator_screw_4/drop_screw", "drop_screw", "screwdriver", "actuator_screw_4",
                    "drop", 40.0, 42.5, "success")
    path = tmp_path / JOURNAL_NAME
    records = [{"kind": "run", "version": JOURNAL_VERSION, "config": {}, "side": "top"},
               {"kind": "session", "offset": 0.0, "resumed": False, "interrupted": []},
               *({"kind": "outcome", "arm": i.arm, "action": i.action, "part": i.part, "success": True,
                  "reason": None, "detail": "", "bin": None, "t": i.end,
                  "interval": {**asdict(i), "role": i.role.value}} for i in (take, unscrew, drop))]
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    holding = [i for i in read_journal(path).intervals if i.role is Role.HOLDING]
    assert [(i.arm, i.held, i.start, i.end) for i in holding] == [("manipulation", held, 12.0, 42.5)]
    path.write_text(path.read_text() + json.dumps({"kind": "session", "offset": 42.5, "resumed": True,
                                                   "interrupted": []}) + "\n")
    assert len([i for i in read_journal(path).intervals if i.role is Role.HOLDING]) == 1  # closed once
