"""``egrap view``: a run's page from its journal and report, one run as one file, and the served
pages in a real headless Chromium (Debian's ``chromium``, driven by Playwright): the runs list, a
run's page, and a live page that changes as records are appended to the run's journal."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from egrap.view.model import REMOVED, read_run
from egrap.view.page import export_page
from egrap.view.server import serving
from engine.loop.journal import JOURNAL_NAME
from tests.conftest import egrap


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with one finished kinematic teardown of the HDD."""
    runs_dir = tmp_path_factory.mktemp("runs")
    result = egrap("teardown", "--pack", "hdd_3_5", "--device", "samsung", "--seed", "5", "--executor", "kinematic",
                   "--no-live", "--run-dir", str(runs_dir / "samsung-5"))
    assert result.returncode == 0, result.stderr
    return runs_dir


def test_an_exported_page_holds_the_run_and_needs_nothing_else(runs: Path, tmp_path: Path) -> None:
    run = read_run(runs / "samsung-5")
    assert run.state == "complete" and {p.state for p in run.parts} == {REMOVED}
    out = tmp_path / "run.html"
    result = egrap("view", str(runs / "samsung-5"), "--export", str(out))
    assert result.returncode == 0, result.stderr
    page = out.read_text()
    assert page == export_page(run)
    assert all(f">{part}<" in page for part in run.report["removed"])
    assert page.count("<rect class='action'") == len(run.intervals)
    assert page.count("src='data:image/png;base64,") == len(run.figures) > 0
    assert "http://" not in page.replace("http://www.w3.org/2000/svg", "") and "src='http" not in page
    assert "no camera frames (scanner: oracle)" in page and not (runs / "samsung-5" / "frames").exists()


def test_export_refuses_a_folder_that_is_not_a_run(runs: Path, tmp_path: Path) -> None:
    result = egrap("view", str(runs), "--export", str(tmp_path / "x.html"))
    assert result.returncode == 2 and "is not a run folder" in result.stderr
    result = egrap("view", str(runs / "samsung-5"), "--export", str(runs / "samsung-5" / "report.html"))
    assert result.returncode == 2 and "is inside the run folder, whose one writer is its teardown" in result.stderr


@pytest.fixture
def served(runs: Path) -> Iterator[str]:
    """The view of ``runs`` served on a free port, as ``egrap view`` serves it."""
    with serving(runs) as port:
        yield f"http://127.0.0.1:{port}"


@pytest.mark.slow
def test_the_runs_list_and_a_runs_page_in_chromium(served: str, browser: object, runs: Path) -> None:
    page = browser.new_page()  # type: ignore[attr-defined]
    page.goto(served + "/")
    assert page.locator("td a").all_inner_texts() == ["samsung-5"]
    page.click("text=samsung-5")
    page.wait_for_selector(".gantt svg")
    run = read_run(runs / "samsung-5")
    assert page.locator("rect.action").count() == len(run.intervals)
    assert sorted(page.locator(".part.removed").all_inner_texts()) == sorted(run.report["removed"])


@pytest.mark.slow
def test_a_live_page_changes_as_the_journal_grows(served: str, browser: object, runs: Path) -> None:
    lines = (runs / "samsung-5" / JOURNAL_NAME).read_text().splitlines(keepends=True)
    live = runs / "live"
    live.mkdir()
    cut = next(n for n, line in enumerate(lines) if '"kind": "removed"' in line) + 1  # one part removed
    (live / JOURNAL_NAME).write_text("".join(lines[:cut]))
    page = browser.new_page()  # type: ignore[attr-defined]
    page.goto(served + "/run/live")
    assert page.locator(".part.removed").count() == 1
    before = page.locator("rect.action").count()
    with (live / JOURNAL_NAME).open("a") as journal:
        journal.write("".join(lines[cut:cut + 40]))
    page.wait_for_function(f"document.querySelectorAll('rect.action').length > {before}", timeout=10_000)
    assert page.locator(".part.removed").count() > 1
    assert "not ended" in page.inner_text("#body")
