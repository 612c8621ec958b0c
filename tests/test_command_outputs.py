"""Every writer's outputs and options checked before any work, as ``plan``'s are: ``scan``,
``calibrate``, ``dataset`` and ``bench`` never write over their inputs (the pack, its scenes, the cell,
the session), never replace a device node or a folder, name the path given; their options are refused
before the sim renders anything (``--ray`` addresses, an empty ``--devices``, an unknown
``--detector``, ``--noise`` for a detector that takes none)."""
from __future__ import annotations

import os
import socket
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from egrap.bench.pool import check_ray_address
from engine.atomic_file import write_text_atomic
from engine.errors import UsageError
from tests.conftest import REPO, egrap

PACK = REPO / "device_packs" / "hdd_3_5"
CELL = REPO / "device_packs" / "cells" / "paper_testbed.yaml"


def _refused(*args: str, cwd: Path = REPO) -> str:
    """Run ``egrap ARGS`` (in ``cwd``), expect a usage error (exit 2) and return what it said."""
    result = egrap(*args, cwd=cwd)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    return result.stderr


@pytest.mark.parametrize("target, what", [(PACK / "pack.yaml", "the pack file"),
                                          (PACK / "scenes" / "l1_lid.yaml", "a file of the pack's scenes"),
                                          (CELL, "the cell file")])
def test_scan_never_writes_over_its_inputs(target: Path, what: str) -> None:
    before = target.read_bytes()
    err = _refused("scan", "--out", str(target), "--detector", "oracle")
    assert f"--out {target} would overwrite {what}" in err
    assert target.read_bytes() == before


def test_scan_and_calibrate_never_replace_a_device_node_or_a_folder(tmp_path: Path) -> None:
    pipe, folder = tmp_path / "pipe", tmp_path / "folder"
    os.mkfifo(pipe)
    folder.mkdir()
    for command in (("scan", "--detector", "oracle"), ("calibrate",)):
        assert f"--out {pipe}: is not a regular file" in _refused(*command, "--out", str(pipe))
        assert f"--out {folder}: is a folder" in _refused(*command, "--out", str(folder))
    assert stat.S_ISFIFO(pipe.stat().st_mode) and folder.is_dir() and not any(folder.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "pipe"]


def test_calibrate_never_writes_over_its_session_or_its_cell(tmp_path: Path) -> None:
    session = tmp_path / "session"
    (session / "views").mkdir(parents=True)
    (session / "session.yaml").write_text("recorded: true\n")
    (session / "views" / "00_board_left.png").write_bytes(b"image")
    solve = ("calibrate", "--session", str(session), "--out")
    assert "would overwrite the session file" in _refused(*solve, str(session / "session.yaml"))
    assert "would overwrite a file of the session" in _refused(*solve, str(session / "views" / "00_board_left.png"))
    assert "would overwrite the cell file" in _refused(*solve, str(CELL))
    assert (session / "session.yaml").read_text() == "recorded: true\n"
    assert (session / "views" / "00_board_left.png").read_bytes() == b"image"


def test_a_saved_session_goes_into_a_new_or_empty_folder_checked_before_anything_is_rendered(tmp_path: Path) -> None:
    full, file = tmp_path / "full", tmp_path / "file"
    full.mkdir()
    (full / "mine.txt").write_text("keep")
    file.write_text("keep")
    assert f"--save-session {full}: is not empty" in _refused("calibrate", "--save-session", str(full))
    assert f"--save-session {file}: is a file" in _refused("calibrate", "--save-session", str(file))
    assert (full / "mine.txt").read_text() == "keep" and file.read_text() == "keep"


def test_scan_refuses_an_unknown_detector_or_an_option_its_detector_does_not_take(tmp_path: Path) -> None:
    out = ("scan", "--out", str(tmp_path / "scene.yaml"))
    assert "no detector 'orakle'; did you mean 'oracle'" in _refused(*out, "--detector", "orakle").replace('"', "'")
    assert "detector 'torch' has no option noise" in _refused(*out, "--noise", "miss=0.1")
    assert "detector 'oracle' has no option weights" in _refused(*out, "--detector", "oracle",
                                                                 "--weights", str(tmp_path / "w.pt"))
    assert list(tmp_path.iterdir()) == []


def test_dataset_refuses_an_empty_device_list_and_a_folder_that_holds_files(tmp_path: Path) -> None:
    full = tmp_path / "full"
    full.mkdir()
    (full / "images.txt").write_text("keep")
    assert "--devices names no device model" in _refused("dataset", "--out", str(tmp_path / "new"), "--devices", ",")
    assert f"--out {full}: is not empty" in _refused("dataset", "--out", str(full))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]


@pytest.mark.parametrize("family", [str(PACK / "models" / "seagate.yaml"), "models/seagate.yaml", "seagate\\x",
                                    ".", ".."])
def test_dataset_refuses_a_family_that_is_a_path_before_anything_is_written(tmp_path: Path, family: str) -> None:
    models = sorted((PACK / "models").iterdir())
    err = _refused("dataset", "--out", str(tmp_path / "new"), "--devices", f"seagate,{family}", cwd=tmp_path)
    assert f"--devices '{family}' is " in err
    assert "a family is the name of one of the device models of pack 'hdd_3_5' (samsung, seagate, " \
           "western_digital): no '/' or '\\', not '.' or '..', not absolute" in err
    assert list(tmp_path.iterdir()) == [] and sorted((PACK / "models").iterdir()) == models


def test_dataset_refuses_a_family_the_pack_has_no_model_of(tmp_path: Path) -> None:
    err = _refused("dataset", "--out", str(tmp_path / "new"), "--devices", "segate")
    assert "--devices 'segate': pack 'hdd_3_5' has no device model 'segate'; did you mean 'seagate'?" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_dataset_writes_only_under_its_out_folder(tmp_path: Path) -> None:
    work, out = tmp_path / "work", tmp_path / "elsewhere" / "data"
    work.mkdir()
    models = {p.name: p.stat().st_mtime_ns for p in (PACK / "models").iterdir()}
    done = egrap("dataset", "--out", str(out), "--devices", "seagate", "--seeds", "0", "--per-state", "1",
                 "--augmented", "0", cwd=work)
    assert done.returncode == 0, done.stderr
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert written and all(p.is_relative_to(out) for p in written)
    assert {p.relative_to(out).parts[0] for p in written} == {"data.yaml", "images", "labels"}
    assert {p.name: p.stat().st_mtime_ns for p in (PACK / "models").iterdir()} == models


@pytest.mark.parametrize("devices", ["", ",", " , "])
def test_bench_refuses_an_empty_device_list(tmp_path: Path, devices: str) -> None:
    assert "--devices names no family" in _refused("bench", "--devices", devices, "--out", str(tmp_path / "o"))
    assert not (tmp_path / "o").exists()


def test_bench_refuses_an_unknown_detector_before_the_teardowns(tmp_path: Path) -> None:
    err = _refused("bench", "--detector", "torh", "--trials", "1", "--out", str(tmp_path / "o"))
    assert "no detector 'torh'" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("address", ["nonsense", "head:", "head:port", ":6379", "head:70000", "ray://"])
def test_bench_refuses_a_ray_address_that_is_not_one(tmp_path: Path, address: str) -> None:
    err = _refused("bench", "--executor", "kinematic", "--devices", "seagate", "--trials", "1", "--ray", address,
                   "--out", str(tmp_path / "o"))
    assert f"--ray '{address}': not an address; give 'local', HOST:PORT or ray://HOST:PORT" in err
    assert not (tmp_path / "o").exists()


def test_bench_refuses_a_ray_address_where_nothing_listens(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port that was free a moment ago: nothing listens on it now
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    err = _refused("bench", "--executor", "kinematic", "--devices", "seagate", "--trials", "1", "--ray",
                   f"ray://127.0.0.1:{port}", "--out", str(tmp_path / "o"))
    assert f"--ray ray://127.0.0.1:{port}: cannot connect" in err and "Ray head node" in err
    assert not (tmp_path / "o").exists()


@pytest.fixture
def silent_address() -> Iterator[str]:
    """A host that does not answer: a listener whose queue is full, so the kernel drops new connections'
    first packets unanswered, as a firewalled or unplugged head node does."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(0)
        address = server.getsockname()
        queued = [socket.socket() for _ in range(3)]
        for client in queued:
            client.setblocking(False)
            client.connect_ex(address)
        time.sleep(0.2)  # the queue fills as the handshakes complete
        yield f"{address[0]}:{address[1]}"
        for client in queued:
            client.close()


def test_a_ray_address_that_does_not_answer_is_refused_after_the_stated_timeout(silent_address: str) -> None:
    with pytest.raises(UsageError, match=f"--ray {silent_address}: no answer within 0.5 s"):
        check_ray_address(silent_address, timeout_s=0.5)


def test_a_write_that_fails_names_the_path_given_not_its_temporary_file(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "timeline.json"
    with pytest.raises(FileNotFoundError) as failed:
        write_text_atomic(target, "{}")
    assert failed.value.filename == str(target)
