"""Every benchmark under benchmarks/ starts, has a working --help, and passes its own --smoke run.

The scripts are found by glob (``benchmarks/*.py`` less the ``_``-prefixed bootstrap), so a new
benchmark is picked up without touching this file. Each runs in its own interpreter, as a user would
run it; the timeout only guards against a hang: speed is what the benchmarks print, never asserted.
"""
from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from egrap.benchmark_checks import finish, run_problems
from engine.cell.loader import load_cell
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic.executor import KinematicExecutor, KinematicSettings

REPO = Path(__file__).resolve().parents[1]
BENCHMARKS = REPO / "benchmarks"
SCRIPTS = sorted(p for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))
REMOTE_SCENE = Path(__file__).parent / "data" / "remote_scene.yaml"
HANG_GUARD_S = 900  # a hang, not a slow machine: the optimality smoke run took 241 s at load 12
A_FIGURE = re.compile(r"\d+\.\d+|\d{2,}")  # a decimal or a number of two or more digits


def _run(script: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(script), *args], check=False, cwd=REPO, capture_output=True, text=True,
                          timeout=HANG_GUARD_S)


def _tail(result: subprocess.CompletedProcess[str]) -> str:
    return f"exit {result.returncode}\n--- stdout\n{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}"


def test_the_glob_finds_the_benchmarks() -> None:
    names = {p.name for p in SCRIPTS}
    assert {"bench_decision_time.py", "bench_graph.py", "bench_hostile_inputs.py",
            "bench_schedule_optimality.py"} <= names
    assert "_checkout.py" not in names


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_help_names_the_smoke_mode(script: Path) -> None:
    result = _run(script, "--help")
    assert result.returncode == 0, _tail(result)
    assert result.stdout.startswith("usage:"), _tail(result)
    assert "--smoke" in result.stdout, f"{script.name} has no --smoke flag\n{_tail(result)}"


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_smoke_run_passes_and_prints_figures(script: Path) -> None:
    result = _run(script, "--smoke")
    assert result.returncode == 0, _tail(result)
    assert "SKIPPED" not in result.stdout, f"a dependency of the [test] extra is missing\n{_tail(result)}"
    figures = [line for line in result.stdout.splitlines() if A_FIGURE.search(line)]
    assert len(figures) >= 3, f"{script.name} --smoke printed no figures\n{_tail(result)}"


def test_a_bad_option_is_a_usage_error() -> None:
    result = _run(BENCHMARKS / "bench_hostile_inputs.py", "--no-such-option")
    assert result.returncode == 2, _tail(result)
    assert "unrecognized arguments: --no-such-option" in result.stderr


# -- the checks the benchmarks make, shown to fail ----------------------------------------------
def _remote_run(pack: Pack) -> tuple[RunResult, Scene]:
    """The minimal pack's remote (tests/data/remote_scene.yaml) run on the paper's cell."""
    scene = load_scene(REMOTE_SCENE, pack)
    cell = load_cell()
    executor = KinematicExecutor(KinematicSettings())
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene), scene


def test_run_checks_pass_a_clean_run_and_name_an_arm_doing_two_things(minimal_pack: Pack) -> None:
    run, scene = _remote_run(minimal_pack)
    assert run.complete and run_problems("remote", run, scene) == []

    first, second = [i for i in run.intervals if i.arm == run.intervals[0].arm][:2]
    overlapping = dataclasses.replace(second, start=first.start, end=first.end)
    found = run_problems("remote", dataclasses.replace(run, intervals=(first, overlapping)), scene)
    assert len(found) == 1 and found[0].startswith(f"remote: {first.arm} runs "), found
    assert first.action in found[0] and second.action in found[0]


def test_run_checks_name_parts_left_in_a_run_that_should_have_ended(minimal_pack: Pack) -> None:
    run, scene = _remote_run(minimal_pack)
    short = dataclasses.replace(run, removed=run.removed[:-1])
    assert run_problems("remote", short, scene) == [
        f"remote: 1 part(s) never removed, e.g. {run.removed[-1]}"]
    assert run_problems("remote", short, scene, to_the_end=False) == []


def test_finish_is_zero_only_when_nothing_failed(capsys: pytest.CaptureFixture[str]) -> None:
    assert finish([]) == 0
    assert finish(["l1_lid: screw_1 never removed"]) == 1
    assert "l1_lid: screw_1 never removed" in capsys.readouterr().err
