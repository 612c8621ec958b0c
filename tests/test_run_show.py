"""`egrap show RUN_DIR` and `egrap teardown --json`: a run looked at again, from its report where its
last session ended, from its journal where it was killed, interrupted or still runs."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from egrap.run_lock import run_folder_lock
from engine.loop.journal import JOURNAL_NAME
from tests.conftest import REPO, egrap
from tests.test_teardown_resume import _killed_run

RUN = ("--executor", "kinematic", "--device", "samsung", "--seed", "5", "--no-live")


def _records(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines() if line.strip()]


def _screws_cleared(folder: Path) -> str:
    """"N of M seen" for the screws, counted from the journal's own records."""
    screws, removed = set(), set()
    for r in _records(folder):
        if r["kind"] == "seen":
            screws |= {p["id"] for p in r["parts"] if p["label"].endswith("screw")}
        elif r["kind"] == "removed":
            removed.add(r["part"])
        elif r["kind"] == "reopened":
            removed.discard(r["part"])
    return f"{len(screws & removed)} of {len(screws)} seen"


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One complete kinematic teardown run with --json."""
    folder = tmp_path_factory.mktemp("show") / "run"
    result = egrap("teardown", *RUN, "--run-dir", str(folder), "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    return {"folder": folder, "result": result}


@pytest.mark.slow
def test_teardown_json_prints_the_report_on_stdout_and_the_summary_on_stderr(finished: dict[str, Any]) -> None:
    folder, result = finished["folder"], finished["result"]
    assert json.loads(result.stdout) == json.loads((folder / "report.json").read_text())
    assert "teardown summary (simulated)" in result.stderr and f"run folder: {folder}" in result.stderr


@pytest.mark.slow
def test_show_tells_a_finished_run_from_its_report(finished: dict[str, Any]) -> None:
    folder = finished["folder"]
    text = egrap("show", str(folder))
    assert text.returncode == 0, text.stderr
    assert text.stdout.startswith(f"run {folder}: pack hdd_3_5, device samsung, seed 5, executor kinematic\n"
                                  f"state: complete\nread from: {folder / 'report.json'}\n")
    table = finished["result"].stderr.split("teardown summary")[1].split("run folder:")[0]
    assert "teardown summary" + table in text.stdout  # the very table the run's end printed
    shown = json.loads(egrap("show", str(folder), "--json").stdout)
    assert (shown["state"], shown["read_from"], shown["running"]) == ("complete", "report.json", None)
    assert shown["report"] == json.loads((folder / "report.json").read_text())


@pytest.mark.slow
def test_show_tells_a_killed_run_from_its_journal(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    _killed_run(folder, 30, "finished", *RUN)
    assert not (folder / "report.json").exists()
    text = egrap("show", str(folder)).stdout
    assert "state: not ended: killed, or running still" in text and f"read from: {folder / JOURNAL_NAME}" in text
    assert f"go on with: egrap teardown --resume {folder}" in text
    assert f"screws cleared  {_screws_cleared(folder)}" in text
    assert "parts left      not judged: the run did not end" in text and "result          not ended" in text
    shown = json.loads(egrap("show", str(folder), "--json").stdout)
    assert shown["report"]["parts_removed"] == sum(r["kind"] == "removed" for r in _records(folder))
    assert shown["report"]["verdict"]["passed"] is False  # nothing judged the device empty


@pytest.mark.slow
def test_show_tells_an_interrupted_run_and_its_resume_by_its_last_session(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, "-m", "egrap", "teardown", *RUN, "--run-dir", str(folder)],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and child.poll() is None:
        journal = folder / JOURNAL_NAME
        if journal.is_file() and journal.read_text().count('"kind": "removed"') >= 3:
            child.send_signal(signal.SIGTERM)
            break
        time.sleep(0.02)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr[-2000:]
    text = egrap("show", str(folder)).stdout
    assert "state: interrupted (SIGTERM; the arms: " in text and "result          interrupted" in text
    assert f"screws cleared  {_screws_cleared(folder)}" in text

    assert egrap("teardown", "--resume", str(folder), "--no-live").returncode == 0
    resumed = json.loads(egrap("show", str(folder), "--json").stdout)
    assert (resumed["state"], resumed["read_from"]) == ("complete", "report.json")
    # the resumed session killed before its end: its own state, not the earlier session's end
    records = (folder / JOURNAL_NAME).read_text().splitlines(keepends=True)
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / JOURNAL_NAME).write_text("".join(records[:-5]))
    shutil.copy(folder / "report.json", cut / "report.json")  # a report from an earlier session's end
    again = json.loads(egrap("show", str(cut), "--json").stdout)
    assert (again["read_from"], again["report"]["result"]) == (JOURNAL_NAME, "not ended")
    assert again["state"] == "not ended: killed, or running still"


@pytest.mark.slow
def test_show_says_who_runs_a_run_still_going(finished: dict[str, Any], tmp_path: Path) -> None:
    folder = tmp_path / "running"
    shutil.copytree(finished["folder"], folder)
    with run_folder_lock(folder):  # a live holder, as a running teardown is
        shown = json.loads(egrap("show", str(folder), "--json").stdout)
        text = egrap("show", str(folder)).stdout
    assert shown["running"].startswith(f"pid {os.getpid()} on ") and shown["read_from"] == JOURNAL_NAME
    assert "running now: pid" in text and "go on with" not in text


def test_show_refuses_what_is_not_a_run(tmp_path: Path) -> None:
    missing = egrap("show", str(tmp_path / "nowhere"))
    assert (missing.returncode, missing.stderr) == (2, f"error: {tmp_path / 'nowhere'}: no such run folder\n")
    empty = egrap("show", str(tmp_path))
    assert empty.returncode == 2 and "not a run folder (it holds neither journal.jsonl nor report.json)" in empty.stderr
    (tmp_path / "report.json").write_text('{"config": {}')
    torn = egrap("show", str(tmp_path))
    assert torn.returncode == 1 and f"{tmp_path / 'report.json'}:1:14: not a run's report" in torn.stderr
    (tmp_path / "report.json").write_text('{"result": "complete"}')
    short = egrap("show", str(tmp_path))
    assert short.returncode == 1 and "it lacks config, simulated, layers_s, verdict" in short.stderr
