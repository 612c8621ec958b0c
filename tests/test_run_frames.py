"""The camera frames a run keeps (``egrap/run_frames.py``) and ``egrap view``'s frames
(``egrap/view/frames.py``): the keeper writes each scan's views and each fine alignment's frames,
bounded, names them in the journal and numbers on after a resume; the view serves only files of a
run's ``frames/``; a sim teardown's folder holds the frames its journal names, which the page lists,
serves, embeds in an export and shows in a real headless Chromium (as the live page does the latest)."""
from __future__ import annotations

import http.client
import json
import re
import shutil
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from egrap.cli import main
from egrap.run_frames import FRAMES_FOLDER, MAX_SIDE, FrameKeeper, coloured_depth
from egrap.view.frames import NoSuchFrame, frame_file
from egrap.view.model import read_run
from egrap.view.page import export_page, run_body
from egrap.view.server import serving
from engine.actions.factory import Action, ResolvedStep
from engine.loop.journal import JOURNAL_NAME, JOURNAL_VERSION, Journal, read_journal
from engine.pack.model import RetryPolicy
from engine.protocols.camera import RgbdFrame
from engine.records import Outcome


def _frame(seed: int, size: tuple[int, int] = (480, 640)) -> RgbdFrame:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.2, 0.4, size).astype(np.float32)
    depth[:10] = 0.0  # no return
    return RgbdFrame("rgbd_camera", 1.0, rng.integers(0, 255, (*size, 3), dtype=np.uint8), depth, np.eye(3), np.eye(4))


def _unscrew() -> Action:
    align = ResolvedStep("align", None, MappingProxyType({"camera": "micro_camera"}))
    return Action("screw#1/unscrew", "unscrew", "screwdriver", (align,), RetryPolicy(), None, "screw#1", "screw",
                  (0.0, 0.0, 0.0))


def _journal(folder: Path) -> Journal:
    """A new run's journal in ``folder``, its ``run`` record written."""
    journal = Journal(folder / JOURNAL_NAME, durable=False).open()
    journal.write("run", version=JOURNAL_VERSION, side="top", config={
        "pack": "hdd_3_5", "cell": "paper_testbed", "device": "samsung", "seed": 1, "executor": "sim", "faults": [],
        "gui": False, "scanner": "detector"})
    return journal


def _kept(folder: Path, keeper: FrameKeeper, views: int) -> None:
    """One scan of ``views`` views and one action's fine alignment of two frames, through ``keeper``."""
    keeper.scanning("top", 0.0)
    for n in range(views):
        keeper.scan_frame(_frame(n))
    keeper.scanned("top", 0.0, 5.0)
    keeper.micro_frame(_frame(9, (200, 200)).rgb)
    keeper.micro_frame(_frame(10, (200, 200)).rgb)
    keeper.finished(_unscrew(), Outcome("screw#1/unscrew", "tooling", True, 3.0, None, started_at=6.0))


def test_the_keeper_writes_each_view_bounded_and_names_it_in_the_journal(tmp_path: Path) -> None:
    import cv2

    journal = _journal(tmp_path)
    keeper = FrameKeeper(tmp_path, simulated=True)
    keeper.journal = journal
    _kept(tmp_path, keeper, views=2)
    journal.close()
    state = read_journal(tmp_path / JOURNAL_NAME)
    scan, alignment = state.frames
    assert (scan["scan"], scan["action"], scan["skipped"], scan["simulated"]) == (1, None, 0, True)
    assert [(f["file"], f["kind"], f["view"]) for f in scan["files"]] == [
        ("scan-0001-view-1-rgb.jpg", "rgb", 1), ("scan-0001-view-1-depth.jpg", "depth", 1),
        ("scan-0001-view-2-rgb.jpg", "rgb", 2), ("scan-0001-view-2-depth.jpg", "depth", 2)]
    assert (alignment["scan"], alignment["action"], alignment["t"]) == (None, "screw#1/unscrew", 9.0)
    assert [f["file"] for f in alignment["files"]] == ["align-0001-view-1-micro.jpg", "align-0001-view-2-micro.jpg"]
    on_disk = sorted(p.name for p in (tmp_path / FRAMES_FOLDER).iterdir())  # each file whole: no temporary one left
    assert on_disk == sorted(f["file"] for r in state.frames for f in r["files"])
    image = cv2.imdecode(np.frombuffer((tmp_path / FRAMES_FOLDER / "scan-0001-view-1-rgb.jpg").read_bytes(), np.uint8),
                         cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (MAX_SIDE * 3 // 4, MAX_SIDE, 3)


def test_past_the_folders_bound_a_frame_is_counted_not_written(tmp_path: Path) -> None:
    journal = _journal(tmp_path)
    keeper = FrameKeeper(tmp_path, simulated=False, limit=200_000)  # room for a few of the noisy frames
    keeper.journal = journal
    _kept(tmp_path, keeper, views=8)
    journal.close()
    scan = read_journal(tmp_path / JOURNAL_NAME).frames[0]
    assert scan["files"] and scan["skipped"] > 0 and len(scan["files"]) + scan["skipped"] == 16
    assert sum(p.stat().st_size for p in (tmp_path / FRAMES_FOLDER).iterdir()) <= 200_000


def test_a_resumed_keeper_numbers_on_from_its_journal(tmp_path: Path) -> None:
    journal = _journal(tmp_path)
    first = FrameKeeper(tmp_path, simulated=True)
    first.journal = journal
    journal.scanned("top", 0.0, 5.0)  # the loop's own scan record, which the keeper's follows
    _kept(tmp_path, first, views=1)
    journal.close()
    state = read_journal(tmp_path / JOURNAL_NAME)
    again = FrameKeeper(tmp_path, simulated=True, state=state)
    assert (again.scan, again.alignments, again.used) == (1, 1, first.used)
    again.scanning("top", 10.0)
    again.scan_frame(_frame(3))
    assert (tmp_path / FRAMES_FOLDER / "scan-0002-view-1-rgb.jpg").is_file()


def test_a_depth_image_is_coloured_near_warm_and_no_return_black() -> None:
    depth = np.array([[0.0, 0.2, 0.4]], np.float32)
    rgb = coloured_depth(depth)
    assert rgb[0, 0].tolist() == [0, 0, 0]
    assert rgb[0, 1, 0] > rgb[0, 1, 2] and rgb[0, 2, 2] > rgb[0, 2, 0]  # near red, far blue


def test_only_a_file_directly_in_frames_is_served(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / FRAMES_FOLDER).mkdir(parents=True)
    (run / FRAMES_FOLDER / "scan-0001-view-1-rgb.jpg").write_bytes(b"jpeg")
    (run / "journal.jsonl").write_text("{}\n")
    (tmp_path / "secret.jpg").write_text("no")
    (run / FRAMES_FOLDER / "out.jpg").symlink_to(tmp_path / "secret.jpg")
    assert frame_file(run, "scan-0001-view-1-rgb.jpg") == (run / FRAMES_FOLDER / "scan-0001-view-1-rgb.jpg").resolve()
    for name in ("../journal.jsonl", "..", "../../secret.jpg", ".", "out.jpg", "scan-0009-view-1-rgb.jpg",
                 "..\\journal.jsonl", "/etc/passwd"):
        with pytest.raises(NoSuchFrame):
            frame_file(run, name)


# -- a sim teardown's frames -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def sim_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with one finished sim teardown (the learned detector, fine alignment from the
    micro-camera frame: ``egrap teardown``'s defaults)."""
    runs_dir = tmp_path_factory.mktemp("sim-runs")
    folder = runs_dir / "sim"
    assert main(["teardown", "--device", "samsung", "--seed", "1", "--run-dir", str(folder), "--no-live"]) == 0
    return runs_dir


def _get(port: int, path: str) -> tuple[int, bytes]:
    """``path`` asked for as it is written (no client tidies its dots away)."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    connection.request("GET", path)
    reply = connection.getresponse()
    return reply.status, reply.read()


@pytest.mark.slow
def test_a_sim_teardown_keeps_the_frames_its_journal_names(sim_runs: Path) -> None:
    folder = sim_runs / "sim"
    state = read_journal(folder / JOURNAL_NAME)
    named = [f["file"] for r in state.frames for f in r["files"]]
    assert sorted(named) == sorted(p.name for p in (folder / FRAMES_FOLDER).iterdir())
    scans = [r for r in state.frames if r["scan"] is not None]
    assert [r["scan"] for r in scans] == list(range(1, len(state.scans) + 1))  # every scan kept its views
    assert all({f["kind"] for f in r["files"]} == {"rgb", "depth"} for r in scans)
    assert any(f["kind"] == "micro" for r in state.frames if r["action"] for f in r["files"])
    assert all(r["simulated"] and r["skipped"] == 0 for r in state.frames)
    run = read_run(folder)
    assert [s.scan for s in run.frames] == [r["scan"] for r in state.frames]
    body = run_body(run)
    assert all(f"/run/sim/frames/{name}" in body for name in named)
    assert "(simulated)" in body and "no camera frames" not in body


@pytest.mark.slow
def test_the_view_serves_a_runs_frames_and_nothing_outside_them(sim_runs: Path) -> None:
    folder = sim_runs / "sim"
    name = read_journal(folder / JOURNAL_NAME).frames[0]["files"][0]["file"]
    with serving(sim_runs) as port:
        status, data = _get(port, f"/run/sim/frames/{name}")
        assert status == 200 and data == (folder / FRAMES_FOLDER / name).read_bytes()
        for path in ("/run/sim/frames/../journal.jsonl", "/run/sim/frames/..%2Fjournal.jsonl",
                     "/run/sim/frames/%2E%2E%2Freport.json", "/run/sim/frames/..%2F..%2Fsim%2Fjournal.jsonl",
                     "/run/sim/frames/..", "/run/sim/frames/missing.jpg", "/run/..%2Fsim/frames/" + name):
            status, data = _get(port, path)
            assert status == 404, (path, status)
            assert b'"kind"' not in data and b"config" not in data


@pytest.mark.slow
def test_a_missing_frame_is_shown_missing_and_an_export_holds_each_scans_last_view(
        sim_runs: Path, tmp_path: Path) -> None:
    folder = tmp_path / "sim"
    shutil.copytree(sim_runs / "sim", folder)
    state = read_journal(folder / JOURNAL_NAME)
    gone = state.frames[0]["files"][0]["file"]
    (folder / FRAMES_FOLDER / gone).unlink()
    run = read_run(folder)
    assert f"title='{gone}'>view 1 RGB (simulated): missing</span>" in run_body(run)
    page = export_page(run)
    embedded = re.findall(r"src='data:image/jpeg;base64,", page)
    lasts = [(r, max(f["view"] for f in r["files"])) for r in state.frames]
    assert len(embedded) == 1 + sum(1 for r, last in lasts for f in r["files"] if f["view"] == last)  # + the latest
    assert "/run/" not in page and not re.search(r"(src|href)=['\"]?(https?:|//)", page)


@pytest.mark.slow
def test_a_runs_page_shows_its_frames_in_chromium(sim_runs: Path, browser: object) -> None:
    with serving(sim_runs) as port:
        page = browser.new_page()  # type: ignore[attr-defined]
        page.goto(f"http://127.0.0.1:{port}/run/sim")
        frames = read_run(sim_runs / "sim").frames
        assert page.locator(".frameset img.frame").count() == sum(len(s.files) for s in frames)
        thumbnail = page.locator(".frameset img.frame.depth").first
        thumbnail.scroll_into_view_if_needed()
        page.wait_for_function("(img) => img.complete && img.naturalWidth > 0", arg=thumbnail.element_handle())
        assert "depth (simulated)" in thumbnail.get_attribute("alt")
        thumbnail.click()
        enlarged = page.locator("#enlarged img")
        assert enlarged.is_visible() and enlarged.get_attribute("src").endswith(thumbnail.get_attribute("src"))
        page.wait_for_function("() => document.querySelector('#enlarged img').naturalWidth > 0")
        page.locator("#enlarged").click()
        assert not enlarged.is_visible()


@pytest.mark.slow
def test_the_live_page_shows_the_latest_frame_as_it_comes(sim_runs: Path, browser: object) -> None:
    lines = (sim_runs / "sim" / JOURNAL_NAME).read_text().splitlines(keepends=True)
    framed = [n for n, line in enumerate(lines) if json.loads(line)["kind"] == "frames"]
    live = sim_runs / "live"
    live.mkdir()
    (live / FRAMES_FOLDER).symlink_to(sim_runs / "sim" / FRAMES_FOLDER)
    (live / JOURNAL_NAME).write_text("".join(lines[:framed[0] + 1]))  # the first scan's frames on record
    with serving(sim_runs) as port:
        page = browser.new_page()  # type: ignore[attr-defined]
        page.goto(f"http://127.0.0.1:{port}/run/live")
        latest = ".latest img.frame"
        assert "scan-0001-" in page.get_attribute(latest, "src")
        with (live / JOURNAL_NAME).open("a") as journal:
            journal.write("".join(lines[framed[0] + 1:framed[1] + 1]))  # the next set's record
        second = [f["file"] for f in json.loads(lines[framed[1]])["files"] if f["kind"] != "depth"][-1]
        page.wait_for_function(f"document.querySelector('{latest}').src.endsWith('{second}')", timeout=10_000)
        page.wait_for_function(f"document.querySelector('{latest}').naturalWidth > 0", timeout=10_000)
