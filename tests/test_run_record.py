"""The run record survives: one writer per run folder, SIGTERM and SIGHUP take the Ctrl-C path, a
torn or damaged journal is cut back or refused where it is wrong, a complete run always gets its
outputs, and options that contradict the journal are refused (kinematic executor throughout)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from egrap import teardown_run
from egrap.cli import main
from egrap.run_lock import LOCK_NAME, run_folder_lock
from egrap.stop_signals import StopSignal, stop_on_signals
from engine.errors import UsageError
from engine.loop.journal import JOURNAL_NAME, read_journal

ROOT = Path(__file__).resolve().parents[1]
SLOW = ROOT / "tests" / "data" / "slow_teardown.py"
RUN = ("--executor", "kinematic", "--device", "samsung", "--seed", "5")


def _records(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines()]


def _kinds(folder: Path) -> Counter[str]:
    return Counter(r["kind"] for r in _records(folder))


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("complete") / "run"
    assert main(["teardown", *RUN, "--run-dir", str(folder), "--no-live"]) == 0
    return folder


@pytest.fixture
def run_copy(complete_run: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "run"
    shutil.copytree(complete_run, folder)
    return folder


def _start_slow_run(folder: Path, delay: float = 0.1) -> subprocess.Popen[str]:
    """A kinematic teardown in a subprocess, slowed, once it holds the folder and has begun work."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, str(SLOW), str(delay), "teardown", *RUN, "--run-dir", str(folder),
                             "--no-live"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not ((folder / JOURNAL_NAME).is_file() and _kinds(folder)["outcome"] >= 3):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    return proc


# -- one writer per run folder -------------------------------------------------------------------

@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGHUP])
def test_a_second_writer_is_refused_and_a_signal_stops_the_run_resumably(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], stop: signal.Signals) -> None:
    folder = tmp_path / "run"
    proc = _start_slow_run(folder)
    try:
        holder = f"in use by pid {proc.pid} on "
        assert main(["teardown", "--resume", str(folder)]) == 2
        assert holder in capsys.readouterr().err
        assert main(["teardown", *RUN, "--run-dir", str(folder)]) == 2  # a new run into it: the same
        assert holder in capsys.readouterr().err
        proc.send_signal(stop)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert f"interrupted ({stop.name}): both arms stopped" in err and f"--resume {folder}" in err
    assert "Traceback" not in err
    records = _records(folder)
    assert [r["kind"] for r in records].count("session") == 1  # the refused writers wrote nothing
    assert records[-1]["kind"] == "end" and records[-1]["result"]["result"] == "interrupted"
    assert records[-1]["result"]["signal"] == stop.name
    running: dict[str, str] = {}
    for record in records:  # every action sent ended, the one running then as stopped
        if record["kind"] == "intent":
            running[record["arm"]] = record["action"]
        elif record["kind"] == "outcome":
            assert running.pop(record["arm"]) == record["action"]
    assert running == {}
    assert main(["teardown", "--resume", str(folder), "--no-live"]) == 0
    state = read_journal(folder / JOURNAL_NAME)
    assert state.ended and state.ended["result"] == "complete" and state.sessions == 2
    assert max(Counter(r["part"] for r in _records(folder) if r["kind"] == "removed").values()) == 1


def test_the_stop_signals_raise_once_and_a_signal_nohup_ignores_stays_ignored() -> None:
    term, hup = signal.getsignal(signal.SIGTERM), signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with stop_on_signals():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            with pytest.raises(StopSignal, match="SIGTERM"):
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(1)
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN  # a second one: the record is written
        assert signal.getsignal(signal.SIGTERM) is term
    finally:
        signal.signal(signal.SIGHUP, hup)


def test_a_held_lock_names_its_holder_and_a_stale_one_does_not_block(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    with run_folder_lock(folder) as lock:
        with (pytest.raises(UsageError, match=rf"in use by pid {os.getpid()} on .* since .*{LOCK_NAME}"),
              run_folder_lock(folder)):
            pass
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    (folder / LOCK_NAME).write_text(json.dumps({"pid": 2**22 + 1, "host": "gone", "started": "then"}))
    with run_folder_lock(folder) as lock:  # its holder is gone: nothing holds the flock
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    with run_folder_lock(tmp_path / "new"):  # a folder made for a run refused before any record ...
        pass
    assert not (tmp_path / "new").exists()  # ... is removed again


# -- a complete run always has its outputs -------------------------------------------------------

def test_a_run_stopped_after_its_end_record_gets_its_outputs_on_resume(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, complete_run: Path) -> None:
    folder = tmp_path / "run"

    def killed(*_: object) -> None:
        raise OSError(28, "No space left on device", str(folder / "report.json"))

    with monkeypatch.context() as patch:  # the end record is on disk, none of the outputs are
        patch.setattr(teardown_run, "_write_folder", killed)
        assert main(["teardown", *RUN, "--run-dir", str(folder), "--no-live"]) == 1
    assert {p.name for p in folder.iterdir()} == {JOURNAL_NAME, LOCK_NAME}
    assert read_journal(folder / JOURNAL_NAME).ended["result"] == "complete"  # type: ignore[index]
    assert main(["teardown", "--resume", str(folder), "--no-live"]) == 0
    assert {p.name for p in complete_run.iterdir()} - {p.name for p in folder.iterdir()} == {
        "graph_L1_start.png", "graph_L2_start.png", "graph_L3_start.png"}  # as the layers began: not on record
    rebuilt, live = (json.loads((f / "report.json").read_text()) for f in (folder, complete_run))
    assert rebuilt == live
    timelines = [json.loads((f / "timeline.json").read_text()) for f in (folder, complete_run)]
    assert timelines[0]["meta"] == timelines[1]["meta"]
    assert [_rounded(i) for i in timelines[0]["intervals"]] == [_rounded(i) for i in timelines[1]["intervals"]]
    assert "outputs rebuilt from the journal" in (folder / "teardown.log").read_text()
    assert _kinds(folder)["session"] == 1  # nothing run again
    assert main(["teardown", "--resume", str(folder)]) == 2  # whole now: nothing to resume


def _rounded(interval: dict[str, Any]) -> dict[str, Any]:
    """An interval as the journal keeps it: times to the microsecond."""
    return {**interval, "start": round(interval["start"], 6), "end": round(interval["end"], 6)}


# -- torn and damaged journals -------------------------------------------------------------------

def _cut_before_end(folder: Path, tail: bytes) -> None:
    """The journal as if killed before its end record, with ``tail`` the write the kill cut short."""
    path = folder / JOURNAL_NAME
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:len(lines) // 2]) + tail)


@pytest.mark.parametrize("tail", [b'{"kind": "outcome", "arm": "too', json.dumps({"kind": "vanished"}).encode(),
                                  "{\"kind\": \"seen\", \"why\": \"\u00e9".encode()[:-1]])
def test_a_torn_tail_is_cut_back_and_recorded_before_the_resume_appends(run_copy: Path, tail: bytes) -> None:
    _cut_before_end(run_copy, tail)
    whole = (run_copy / JOURNAL_NAME).stat().st_size - len(tail)
    assert read_journal(run_copy / JOURNAL_NAME).torn_bytes == len(tail)
    assert main(["teardown", "--resume", str(run_copy), "--no-live"]) == 0
    text = (run_copy / JOURNAL_NAME).read_bytes()
    assert tail not in text and text[whole:whole + 1] == b"{"
    records = _records(run_copy)  # every line whole
    cut = next(r for r in records if r["kind"] == "cut")
    assert cut["bytes"] == len(tail) and records[records.index(cut) + 1]["kind"] == "session"
    assert read_journal(run_copy / JOURNAL_NAME).ended["result"] == "complete"  # type: ignore[index]


def _replace_first(folder: Path, kind: str, change: str) -> int:
    """Line number of the first ``kind`` record, rewritten by ``change`` (old text -> new, 'a=>b')."""
    path = folder / JOURNAL_NAME
    lines = path.read_text().splitlines(keepends=True)
    number = next(i for i, line in enumerate(lines) if json.loads(line)["kind"] == kind)
    old, new = change.split("=>")
    assert old in lines[number]
    lines[number] = lines[number].replace(old, new, 1)
    path.write_text("".join(lines[:len(lines) // 2] if number < len(lines) // 2 else lines))
    return number + 1


@pytest.mark.parametrize(("kind", "change", "wrong"), [
    ("seen", '"confidence": 1.0=>"confidence": NaN', "NaN is not a number a journal holds"),
    ("seen", '"position": [=>"position": [1e999, ', "seen.parts[0].position: is [inf, "),
    ("seen", '"confidence": 1.0=>"confidence": -1e400', "seen.parts[0].confidence: is -inf, must be a finite"),
    ("outcome", '"success": true=>"success": "yes"', "outcome.success: is 'yes', must be true or false"),
    ("intent", '"t": =>"t": "soon", "x": ', "intent.t: is 'soon', must be a finite number"),
    ("removed", '"part": =>"gone": ', "removed.part: missing"),
    ("turned", '"kind": "turned"=>"kind": "spun"', "kind: is 'spun', must be one of run, session"),
    ("run", '"seed": 5=>"seed": 5.5', "run.config.seed: is 5.5, must be an integer"),
])
def test_a_damaged_record_is_a_located_refusal(run_copy: Path, capsys: pytest.CaptureFixture[str],
                                               kind: str, change: str, wrong: str) -> None:
    number = _replace_first(run_copy, kind, change)
    assert main(["teardown", "--resume", str(run_copy)]) == 1
    err = capsys.readouterr().err
    assert f"{run_copy / JOURNAL_NAME}:{number}:" in err and wrong in err and "Traceback" not in err


def test_a_journal_two_runs_wrote_is_refused_at_the_second_run_record(run_copy: Path,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    path = run_copy / JOURNAL_NAME
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join([*lines[:5], lines[0], *lines[5:-1]]))
    assert main(["teardown", "--resume", str(run_copy)]) == 1
    assert f"{JOURNAL_NAME}:6:1: kind: a second 'run' record" in capsys.readouterr().err


def test_random_bytes_are_refused_where_they_stop_being_a_journal(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / JOURNAL_NAME).write_bytes(bytes(range(256)) * 4)
    assert main(["teardown", "--resume", str(folder)]) == 1
    err = capsys.readouterr().err
    assert f"{JOURNAL_NAME}:1:" in err and "not a JSON line" in err
    assert main(["teardown", *RUN, "--run-dir", str(folder)]) == 2  # a journal of something: kept
    assert "is not empty" in capsys.readouterr().err


@pytest.mark.parametrize("content", [b"", b'{"config": {"cell": "two_arm"'])
def test_a_run_that_never_started_is_refused_and_its_folder_taken_by_a_fresh_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / JOURNAL_NAME).write_bytes(content)  # killed before the run record was whole on disk
    assert main(["teardown", "--resume", str(folder)]) == 1
    assert "the run never started: its journal holds no whole record" in capsys.readouterr().err
    assert main(["teardown", *RUN, "--run-dir", str(folder), "--no-live"]) == 0
    assert _records(folder)[0]["kind"] == "run" and _kinds(folder)["run"] == 1


# -- options that contradict the journal ---------------------------------------------------------

@pytest.mark.parametrize(("option", "recorded"), [
    (["--seed", "9"], "seed 5"), (["--device", "seagate"], "device 'samsung'"),
    (["--executor", "sim"], "executor 'kinematic'"), (["--fault", "failed_engagement=0.1"], "faults []"),
    (["--scanner", "detector"], "scanner 'oracle'"), (["--align", "truth"], "align not set"),
    (["--coarse-only"], "coarse_only False"),
])
def test_an_option_that_contradicts_the_journal_is_refused(run_copy: Path, capsys: pytest.CaptureFixture[str],
                                                           option: list[str], recorded: str) -> None:
    assert main(["teardown", "--resume", str(run_copy), *option]) == 2
    err = capsys.readouterr().err
    assert f"{' '.join(option)}: the run in {run_copy} was started with {recorded}" in err
    assert f"leave {option[0]} out" in err


def test_resume_takes_options_that_agree_and_refuses_another_run_folder(run_copy: Path, tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["teardown", "--resume", str(run_copy), "--run-dir", str(tmp_path / "other")]) == 2
    assert "--run-dir" in capsys.readouterr().err and not (tmp_path / "other").exists()
    (run_copy / "report.json").unlink()
    assert main(["teardown", "--resume", str(run_copy), "--run-dir", str(run_copy), *RUN, "--no-live"]) == 0


def test_a_fault_given_twice_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["teardown", "--executor", "kinematic", "--fault", "failed_engagement=0.1", "--fault",
                 "failed_engagement=0.9", "--run-dir", str(tmp_path / "run")]) == 2
    assert "fault 'failed_engagement' is given twice (failed_engagement=0.1 and failed_engagement=0.9)" in \
        capsys.readouterr().err
    assert not (tmp_path / "run").exists()
