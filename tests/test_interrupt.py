"""Ctrl-C at any moment: exit 130, "interrupted" on stderr, no traceback and no torn output file;
a teardown stops both arms and keeps its record, and resumes from it."""
from __future__ import annotations

import importlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.core import TyperGroup

from egrap.cli import app
from engine.loop.journal import JOURNAL_NAME, read_journal
from tests.conftest import REPO, egrap

TIMELINE_BEFORE = '{"an": "earlier run"}'


def _ctrl_c() -> None:
    """What the terminal does on Ctrl-C: SIGINT to this process, raised here as KeyboardInterrupt."""
    signal.raise_signal(signal.SIGINT)
    time.sleep(5)  # the interrupt arrives before this ends


@pytest.fixture(autouse=True)
def _default_sigint() -> Iterator[None]:
    """Ctrl-C as a terminal's foreground process gets it, even where the tests run in the background
    (a shell starts background jobs with SIGINT ignored, and children inherit an ignored signal)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_ctrl_c_while_the_options_are_parsed(monkeypatch: pytest.MonkeyPatch) -> None:
    group = typer.main.get_command(app)
    assert isinstance(group, TyperGroup)  # egrap has subcommands
    command_class = type(group.commands["plan"])
    monkeypatch.setattr(command_class, "parse_args", lambda *args, **kwargs: _ctrl_c())
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "l1_lid")
    assert (result.returncode, result.stderr, result.stdout) == (130, "interrupted\n", "")


def test_ctrl_c_while_an_output_is_written_leaves_the_old_file(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    timeline = tmp_path / "timeline.json"
    timeline.write_text(TIMELINE_BEFORE)
    monkeypatch.setattr(os, "fsync", lambda fd: _ctrl_c())  # the file is written, not yet in place
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "l1_lid", "--timeline", str(timeline))
    assert (result.returncode, result.stderr) == (130, "interrupted\n")
    assert timeline.read_text() == TIMELINE_BEFORE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["timeline.json"]


# -- the console script ---------------------------------------------------------------------------

def _console_entry() -> tuple[str, str]:
    """Module and function of the installed ``egrap`` script: pyproject's [project.scripts]."""
    entry = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]["egrap"]
    module, function = entry.split(":")
    return module, function


def _console_script() -> list[str]:
    """The command line that the installed ``egrap`` script runs."""
    module, function = _console_entry()
    return [sys.executable, "-c", f"from {module} import {function}; {function}()"]


def _lid_with_screws(folder: Path, count: int) -> Path:
    """A scene of one wide lid over ``count`` screws on a 1 cm grid: a run of some seconds."""
    side = int(count ** 0.5) + 1
    half = side * 0.005 + 0.01
    lines = ["egrap_scene: 1", "pack: hdd_3_5", "side: top", "start: [0.0, -0.25, 0.20]", "instances:",
             f"  - {{id: lid, label: lid, position: [0, 0, 0.026], footprint: {{extent: [{2 * half}, {2 * half}]}}}}"]
    lines += [f"  - {{id: screw_{i}, label: screw, position: [{(i % side) * 0.01 - side * 0.005:.4f}, "
              f"{(i // side) * 0.01 - side * 0.005:.4f}, 0.027], footprint: {{extent: [0.006, 0.006]}}}}"
              for i in range(count)]
    scene = folder / "lid_with_screws.yaml"
    scene.write_text("\n".join(lines) + "\n")
    return scene


@pytest.mark.slow
def test_sigint_to_a_running_schedule_exits_130_and_writes_nothing(tmp_path: Path) -> None:
    scene = _lid_with_screws(tmp_path, 2000)
    timeline = tmp_path / "timeline.json"
    timeline.write_text(TIMELINE_BEFORE)
    child = subprocess.Popen([*_console_script(), "plan", "--pack", "hdd_3_5", "--scene", str(scene),
                              "--schedule", "--timeline", str(timeline)], cwd=tmp_path, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             env={**os.environ, "PYTHONPATH": str(REPO)})
    assert child.stdout is not None and child.stderr is not None
    stdout = child.stdout
    lines: list[str] = []
    planned = threading.Event()

    def read_stdout() -> None:  # keep the pipe drained so the child never waits on it
        for line in stdout:
            lines.append(line)
            if line == "Actions:\n":
                planned.set()

    reader = threading.Thread(target=read_stdout)
    reader.start()
    try:
        assert planned.wait(120), "the plan was never printed"
        printed = -1
        while printed != len(lines):  # the plan is out: the schedule is running now
            printed = len(lines)
            time.sleep(0.1)
        child.send_signal(signal.SIGINT)
        stderr = child.stderr.read()
        assert child.wait(60) == 130
    finally:
        child.kill()
        reader.join()
    assert stderr == "interrupted\n"
    assert not any(line.startswith("Schedule (") for line in lines)  # stopped before it finished
    assert timeline.read_text() == TIMELINE_BEFORE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lid_with_screws.yaml", "timeline.json"]


class _CtrlCWhileLoading:
    """An import hook that lets Ctrl-C arrive while ``egrap.cli`` is being loaded."""

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        if name == "egrap.cli":
            _ctrl_c()


def test_ctrl_c_while_the_program_loads(monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from egrap.__main__ import run

    monkeypatch.delitem(sys.modules, "egrap.cli")
    monkeypatch.setattr(sys, "meta_path", [_CtrlCWhileLoading(), *sys.meta_path])
    with pytest.raises(SystemExit) as exit_:
        run()
    assert exit_.value.code == 130 and capsys.readouterr().err == "interrupted\n"


def test_the_console_script_exits_with_the_code_of_main(monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    module, function = _console_entry()
    monkeypatch.setattr(sys, "argv", ["egrap", "validate", "hdd_35"])
    with pytest.raises(SystemExit) as exit_:
        getattr(importlib.import_module(module), function)()
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith("error: no such path or pack 'hdd_35'")


# -- `egrap teardown` ------------------------------------------------------------------------------

@pytest.mark.slow
def test_sigint_to_a_running_teardown_stops_both_arms_keeps_the_record_and_resumes(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    child = subprocess.Popen([*_console_script(), "teardown", "--device", "seagate", "--seed", "2",
                              "--scanner", "oracle", "--run-dir", str(folder)], cwd=tmp_path, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             env={**os.environ, "PYTHONPATH": str(REPO)})
    assert child.stdout is not None and child.stderr is not None
    seen: list[str] = []
    try:
        for line in child.stderr:  # a line per finished action: wait for the second screw's drop
            seen.append(line)
            if sum("/drop_screw" in s and s.rstrip().endswith(" ok") for s in seen) == 2:
                break
        time.sleep(0.2)  # into the next unscrew (about a second of wall time)
        child.send_signal(signal.SIGINT)
        stderr = "".join(seen) + child.stderr.read()
        stdout = child.stdout.read()
        assert child.wait(60) == 130, stderr[-3000:]
    finally:
        child.kill()
    assert "Traceback" not in stderr and stdout == ""
    assert stderr.endswith(f"interrupted: both arms stopped; the record is in {folder} "
                           f"(egrap teardown --resume {folder})\ninterrupted\n")
    records = [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines()]
    assert records[-1] == {"kind": "end", "result": {"result": "interrupted", "arms_stopped": "interrupted (Ctrl-C)",
                                                     "signal": "SIGINT"}}
    running: dict[str, str] = {}
    stopped = []
    for record in records:  # every action sent to an arm ended, the one running then as stopped
        if record["kind"] == "intent":
            running[record["arm"]] = record["action"]
        elif record["kind"] == "outcome":
            assert running.pop(record["arm"]) == record["action"]
            stopped += [record["action"]] if record["reason"] == "stopped" else []
    # what ran then (mostly the next unscrew; under load the signal may land elsewhere) ended as stopped;
    # one the signal caught between its intent and its start on the arm keeps its intent open (its arm
    # adrift on record: the resume takes it home first), never more than one
    assert len(running) <= 1 and len(stopped) + len(running) <= 2
    log = (folder / "teardown.log").read_text()
    assert log.endswith("interrupted\n")
    assert all(f"{action:<40} FAILED stopped: interrupted (Ctrl-C)" in log for action in stopped)
    before = read_journal(folder / JOURNAL_NAME)

    assert egrap("teardown", "--resume", str(folder)).returncode == 0
    after = read_journal(folder / JOURNAL_NAME)
    assert after.ended is not None and after.ended["result"] == "complete" and after.sessions == 2
    removals = Counter(r["part"] for r in map(json.loads, (folder / JOURNAL_NAME).read_text().splitlines())
                       if r["kind"] == "removed")
    assert max(removals.values()) == 1 and set(before.removed) <= set(removals)
    report = json.loads((folder / "report.json").read_text())
    assert report["result"] == "complete" and report["parts_removed"] == report["parts_seen"]
    assert (folder / "teardown.log").read_text().startswith(log + f"resumed at {before.offset:.1f} s sim\n")


class _InterruptedFinalizer:
    """An object whose finalizer is running when Ctrl-C arrives, as matplotlib's are while a chart is drawn."""

    def __del__(self) -> None:
        _ctrl_c()


def test_ctrl_c_inside_a_finalizer_while_the_gantt_chart_is_drawn(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.figure

    savefig = matplotlib.figure.Figure.savefig

    def interrupted_savefig(figure: matplotlib.figure.Figure, *args: Any, **kwargs: Any) -> None:
        _InterruptedFinalizer()  # dropped at once: its __del__ runs here, and Python cannot raise from it
        savefig(figure, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", interrupted_savefig)
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", "l1_lid", "--gantt", str(tmp_path / "gantt.png"))
    assert result.returncode == 130 and result.stderr.endswith("interrupted\n")
    assert "Exception ignored" not in result.stderr and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gantt.png"]  # written whole before the stop, no .tmp
