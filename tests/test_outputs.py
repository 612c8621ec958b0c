"""Output files of ``egrap plan``: written whole or not at all, checked before any work is done."""
from __future__ import annotations

import json
import os
import stat
import threading
from pathlib import Path
from typing import Any

import pytest

from egrap.gantt import NOTHING_TO_DRAW
from engine.atomic_file import atomic_path, write_text_atomic
from tests.conftest import REPO, egrap

PLAN = ("plan", "--pack", "hdd_3_5", "--scene", "l1_lid")
PNG = b"\x89PNG\r\n\x1a\n"


def _scene(tmp_path: Path, instances: str) -> Path:
    file = tmp_path / "scene.yaml"
    file.write_text(f"egrap_scene: 1\npack: hdd_3_5\nside: top\ninstances:{instances}\n")
    return file


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# -- the atomic writer itself -------------------------------------------------------------------

def test_a_failed_write_leaves_the_old_file_and_no_temporary_file(tmp_path: Path) -> None:
    target = tmp_path / "timeline.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as temporary:
        temporary.write_text("half a fi")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_a_write_replaces_the_file_whole_keeping_its_mode_and_its_symlink(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("old")
    real.chmod(0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_text_atomic(link, "new ü")
    assert link.is_symlink() and real.read_text(encoding="utf-8") == "new ü"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert _leftovers(tmp_path) == []


def test_a_new_file_gets_the_permissions_of_an_ordinary_write(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "new.txt", "x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == 0o644  # mkstemp alone gives 0o600


def test_a_reader_never_sees_a_torn_file_while_another_run_rewrites_it(tmp_path: Path) -> None:
    target = tmp_path / "timeline.json"
    versions = ["a" * 200_000, "b" * 300_000]
    write_text_atomic(target, versions[0])
    done = threading.Event()

    def rewrite() -> None:
        for i in range(40):
            write_text_atomic(target, versions[i % 2])
        done.set()

    writer = threading.Thread(target=rewrite)
    writer.start()
    seen = set()
    while not done.is_set():
        seen.add(target.read_text())
    writer.join()
    assert seen <= set(versions)
    assert _leftovers(tmp_path) == []


# -- outputs checked before the run -------------------------------------------------------------

@pytest.mark.parametrize("first, second", [("--gantt", "--timeline"), ("--dot", "--timeline"),
                                           ("--dot", "--gantt")])
def test_two_outputs_on_one_path_are_a_usage_error(tmp_path: Path, first: str, second: str) -> None:
    out = tmp_path / "out"
    result = egrap(*PLAN, first, str(out), second, str(out))
    assert result.returncode == 2
    assert result.stderr == f"error: {first} and {second} both write {out}; give each output its own file\n"
    assert result.stdout == "" and not out.exists()


def test_one_file_by_two_names_is_still_one_path(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "sub" / "t.json")
    result = egrap(*PLAN, "--timeline", str(link), "--gantt", str(tmp_path / "sub" / ".." / "sub" / "t.json"))
    assert result.returncode == 2 and "both write" in result.stderr


def test_an_output_may_not_replace_the_scene_or_the_pack(tmp_path: Path) -> None:
    scene = _scene(tmp_path, "\n  - {id: s, label: screw, position: [0, 0, 0.027], "
                             "footprint: {extent: [0.006, 0.006]}}")
    before = scene.read_text()
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", str(scene), "--timeline", str(scene), cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr == (f"error: --timeline {scene} would overwrite the scene file; "
                             "write the output somewhere else\n")
    assert scene.read_text() == before
    pack = REPO / "device_packs" / "hdd_3_5" / "pack.yaml"
    assert "would overwrite the pack file" in egrap(*PLAN, "--dot", str(pack)).stderr
    assert "would overwrite the cell file" in egrap(
        *PLAN, "--gantt", str(REPO / "device_packs" / "cells" / "paper_testbed.yaml")).stderr


def test_an_output_may_not_replace_another_scene_of_the_pack(tmp_path: Path) -> None:
    other = REPO / "device_packs" / "hdd_3_5" / "scenes" / "l3_bottom.yaml"
    before = other.read_bytes()
    result = egrap(*PLAN, "--timeline", str(other))
    assert result.returncode == 2 and "would overwrite a file of the pack's scenes" in result.stderr
    assert other.read_bytes() == before


@pytest.mark.parametrize("where, reason", [
    ("missing/t.json", "folder '{tmp}/missing' does not exist"),
    ("", "is a folder; give a file name"),
    ("file.txt/t.json", "'{tmp}/file.txt' is not a folder"),
])
def test_an_output_that_cannot_be_written_is_refused_before_the_run(tmp_path: Path, where: str,
                                                                    reason: str) -> None:
    (tmp_path / "file.txt").write_text("")
    path = tmp_path / where if where else tmp_path
    for option in ("--timeline", "--gantt", "--dot"):
        result = egrap(*PLAN, "--schedule", option, str(path))
        assert result.returncode == 2, result.stderr
        assert result.stderr == f"error: {option} {path}: {reason.format(tmp=tmp_path)}\n"
        assert result.stdout == ""  # nothing was planned or run


def test_a_device_or_pipe_is_not_an_output_file(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe")
    result = egrap(*PLAN, "--timeline", str(tmp_path / "pipe"))
    assert result.returncode == 2 and "is not a regular file" in result.stderr
    assert stat.S_ISFIFO((tmp_path / "pipe").stat().st_mode)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_the_run(tmp_path: Path) -> None:
    folder = tmp_path / "ro"
    folder.mkdir(mode=0o555)
    result = egrap(*PLAN, "--timeline", str(folder / "t.json"))
    assert result.returncode == 2 and "is not writable" in result.stderr


# -- options that only a schedule reads ---------------------------------------------------------

@pytest.mark.parametrize("option", [("--fault", "slip=0.5"), ("--seed", "7"), ("--executor", "kinematic")])
def test_schedule_options_without_a_schedule_are_usage_errors(option: tuple[str, str]) -> None:
    result = egrap(*PLAN, *option)
    assert result.returncode == 2
    assert result.stderr == (f"error: {option[0]} only applies to a scheduled run; add --schedule "
                             "(or --gantt/--timeline, which schedule too)\n")
    assert result.stdout == ""


def test_schedule_options_with_a_timeline_are_used(tmp_path: Path) -> None:
    timeline = tmp_path / "t.json"
    result = egrap(*PLAN, "--seed", "3", "--fault", "slip=0.5", "--executor", "kinematic",
                   "--timeline", str(timeline))
    assert result.returncode in (0, 1), result.stderr
    assert json.loads(timeline.read_text())["meta"]["options"] == {"seed": 3, "faults": ["slip=0.5"]}


# -- a Gantt chart with nothing to draw ---------------------------------------------------------

def test_a_run_in_which_nothing_ran_draws_an_empty_chart(tmp_path: Path) -> None:
    out_of_reach = _scene(tmp_path, "\n  - {id: s, label: screw, position: [5, 5, 0.027], "
                                    "footprint: {extent: [0.006, 0.006]}}")
    chart = tmp_path / "far.png"
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", str(out_of_reach), "--gantt", str(chart))
    assert result.returncode == 1, result.stderr  # the screw is left: work undone, not a crash
    assert "out of reach of every arm" in result.stdout
    assert chart.read_bytes()[:8] == PNG
    empty = _scene(tmp_path, " []")
    result = egrap("plan", "--pack", "hdd_3_5", "--scene", str(empty), "--gantt", str(chart))
    assert result.returncode == 0, result.stderr
    assert chart.read_bytes()[:8] == PNG


def test_the_empty_chart_says_why_it_is_empty(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.figure import Figure

    from egrap.gantt import draw_gantt

    notes: list[str] = []
    save = Figure.savefig

    def save_and_read_the_notes(figure: Figure, *args: Any, **kwargs: Any) -> None:
        notes.extend(text.get_text() for ax in figure.axes for text in ax.texts)
        save(figure, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", save_and_read_the_notes)
    draw_gantt([], ["tooling", "manipulation"], tmp_path / "g.png", "empty (simulated)")
    assert notes == [NOTHING_TO_DRAW]
    assert (tmp_path / "g.png").read_bytes()[:8] == PNG
