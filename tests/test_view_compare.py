"""``egrap view``'s runs side by side: the figures the comparison reads from real run folders (two
kinematic teardowns, and one killed half-way: its journal alone), the page and its export, the
served ``/compare`` (unknown names a 404 that names them), and in a real headless Chromium the runs
list's boxes and Compare button opening a page with both runs' makespans."""
from __future__ import annotations

import http.client
import json
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest

from egrap.run_show import show_run
from egrap.view.compare import compare_page, compared
from egrap.view.model import read_run
from egrap.view.page import minutes
from egrap.view.server import serving
from engine.loop.journal import JOURNAL_NAME
from tests.conftest import egrap

FINISHED = ("samsung-5", "seagate-3")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two finished kinematic teardowns of the HDD (one with failed engagements: another makespan)
    and ``killed``: the second's journal cut half-way, no report (a run killed mid-way)."""
    runs_dir = tmp_path_factory.mktemp("runs")
    for name, extra in zip(FINISHED, ([], ["--fault", "failed_engagement=0.1"]), strict=True):
        device, seed = name.split("-")
        result = egrap("teardown", "--pack", "hdd_3_5", "--device", device, "--seed", seed, "--executor", "kinematic",
                       *extra, "--no-live", "--run-dir", str(runs_dir / name))
        assert result.returncode == 0, result.stderr
    lines = (runs_dir / FINISHED[1] / JOURNAL_NAME).read_text().splitlines(keepends=True)
    (runs_dir / "killed").mkdir()
    (runs_dir / "killed" / JOURNAL_NAME).write_text("".join(lines[:len(lines) // 2]))
    return runs_dir


def _report(folder: Path) -> dict[str, object]:
    return dict(json.loads((folder / "report.json").read_text()))


def test_a_finished_run_is_compared_by_its_reports_figures(runs: Path) -> None:
    report = _report(runs / "seagate-3")
    shown = compared(read_run(runs / "seagate-3"))
    assert not shown.from_journal and shown.state == "complete" and shown.simulated
    assert (shown.pack, shown.device, shown.seed, shown.executor) == ("hdd_3_5", "seagate", 3, "kinematic")
    assert shown.makespan_s == report["makespan_s"] and shown.layers_s == report["layers_s"]
    assert shown.screws == report["screws_cleared"] and shown.recoveries == len(report["recoveries"])  # type: ignore[arg-type]
    by_layer = report["time_use_s"]
    assert isinstance(by_layer, dict)
    assert set(shown.time_use_s) == {"tooling", "manipulation"}
    for arm, kinds in shown.time_use_s.items():
        for kind, seconds in kinds.items():
            assert seconds == pytest.approx(sum(layer[arm][kind] for layer in by_layer.values()))
        # an arm's kinds add up to the layers' time (engine/audit/time_use.py)
        assert sum(kinds.values()) == pytest.approx(sum(shown.layers_s.values()), abs=0.05)


def test_a_killed_run_is_compared_by_what_its_journal_gives_labelled(runs: Path) -> None:
    shown, whole = compared(read_run(runs / "killed")), compared(read_run(runs / "seagate-3"))
    journal = show_run(runs / "killed")
    assert shown.from_journal and shown.state.startswith("not ended")
    assert shown.makespan_s == journal.report["makespan_s"] and shown.layers_s == journal.report["layers_s"]
    assert shown.makespan_s is not None and whole.makespan_s is not None and shown.makespan_s < whole.makespan_s
    assert len(shown.layers_s) < len(whole.layers_s)
    page = compare_page([read_run(runs / "seagate-3"), read_run(runs / "killed")], links=True)
    assert page.count("class='from-journal'") == 1 and "killed (journal)" in page
    assert "not reached" in page  # the layer it never began


def test_the_page_draws_a_bar_a_makespan_a_layer_and_a_kind_of_each_arms_time(runs: Path) -> None:
    views = [read_run(runs / name) for name in (*FINISHED, "killed")]
    shown = [compared(v) for v in views]
    page = compare_page(views, links=True)
    assert [f"<td class='makespan'>{minutes(c.makespan_s)}</td>" in page for c in shown] == [True] * 3
    assert page.count("<rect class='makespan'") == 3
    assert page.count("<rect class='layer'") == sum(len(c.layers_s) for c in shown)
    assert page.count("<rect class='use'") == sum(1 for c in shown for kinds in c.time_use_s.values()
                                                    for s in kinds.values() if s > 0)
    assert all(f"href='/run/{c.name}'" in page for c in shown) and "<script" not in page


def test_export_writes_the_comparison_as_one_file(runs: Path, tmp_path: Path) -> None:
    out = tmp_path / "cmp.html"
    result = egrap("view", str(runs), "--export", str(out), "--run", "samsung-5", "--run", "killed")
    assert result.returncode == 0, result.stderr
    assert out.read_text() == compare_page([read_run(runs / "samsung-5"), read_run(runs / "killed")], links=False)
    assert "href=" not in out.read_text()  # no server behind a file


def test_export_refuses_unknown_runs_naming_them(runs: Path, tmp_path: Path) -> None:
    result = egrap("view", str(runs), "--export", str(tmp_path / "x.html"), "--run", "samsung-5",
                   "--run", "nope", "--run", "../samsung-5")
    assert result.returncode == 2 and "no run folder 'nope', '../samsung-5' in" in result.stderr
    assert not (tmp_path / "x.html").exists()
    result = egrap("view", str(runs / "samsung-5"), "--run", "killed")
    assert result.returncode == 2 and "is a run folder; give the folder it is in" in result.stderr


def _get(port: int, path: str) -> tuple[int, str]:
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    connection.request("GET", path)
    response = connection.getresponse()
    status, text = response.status, response.read().decode()
    connection.close()
    return status, text


@pytest.fixture
def port(runs: Path) -> Iterator[int]:
    """The view of ``runs`` served on a free port, as ``egrap view`` serves it."""
    with serving(runs) as served:
        yield served


def test_compare_is_served_for_the_runs_named(runs: Path, port: int) -> None:
    status, page = _get(port, "/compare?run=samsung-5&run=seagate-3&run=samsung-5")
    assert status == 200
    assert page == compare_page([read_run(runs / name) for name in FINISHED], links=True)
    status, listing = _get(port, "/")
    assert "<form action='/compare'" in listing
    assert all(f"name='run' value='{name}'" in listing for name in (*FINISHED, "killed"))


def test_unknown_runs_are_a_404_that_names_them(port: int) -> None:
    status, page = _get(port, "/compare?run=samsung-5&run=nope&run=%3Cb%3E")
    assert status == 404 and "no run folder &#x27;nope&#x27;, &#x27;&lt;b&gt;&#x27; in" in page
    assert "Traceback" not in page and "<b>" not in page
    assert _get(port, "/run/nope")[0] == 404
    status, page = _get(port, "/compare")
    assert status == 400 and "no runs to compare" in page


@pytest.mark.slow
def test_the_runs_ticked_open_side_by_side_in_chromium(runs: Path, port: int, browser: object) -> None:
    page = browser.new_page()  # type: ignore[attr-defined]
    page.goto(f"http://127.0.0.1:{port}/")
    for name in FINISHED:
        page.check(f"input[value='{name}']")
    page.click("text=Compare the runs ticked")
    page.wait_for_selector("svg.chart")
    url = urlsplit(page.url)
    assert url.path == "/compare" and sorted(parse_qs(url.query)["run"]) == sorted(FINISHED)
    makespans = {row.get_attribute("data-run"): row.locator("td.makespan").inner_text()
                 for row in page.locator("tr.run").all()}
    assert makespans == {name: minutes(_report(runs / name)["makespan_s"]) for name in FINISHED}
    assert len(set(makespans.values())) == 2  # two runs, two makespans
    assert page.locator("rect.makespan").count() == 2
