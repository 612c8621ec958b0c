"""How fast ``egrap view`` shows a run: the page served for a finished teardown, and how soon a
record appended to a running run's journal reaches the client, as an HTTP client sees it and, where
Debian's Chromium is installed, on screen in a real headless browser (Playwright); and what the
page of a 10-run comparison (``/compare``) weighs in that browser.

Printed (times measured on this machine; the teardowns behind the pages are simulated): the run's
page size and serve time, the camera frames its folder kept; per appended record, the time until
its server-sent event arrives and the body is fetched again; with Chromium, the page's first
contentful paint, the time from a record appended to the new bar on screen, and the page's
JavaScript heap; the comparison of 10 run folders (full: the sim run, 8 kinematic teardowns of
other devices and seeds, and one killed half-way, its journal alone; smoke: the one kinematic run,
8 copies of it and the killed one): its bytes, serve time and, in Chromium, its JavaScript heap and
DOM nodes. Targets (issue 32; a missed time is printed ``MISSED``): first paint <= 1 s, a live
update on screen <= 0.5 s. Checked (exit 1 if not): the page shows every part the run removed,
every append is announced and redraws more bars, the comparison shows every run's makespan, and its
JavaScript heap (all the heap V8 holds for the page, not only what is in use) stays under 50 MiB.

Run from the repository root::

    .venv/bin/python benchmarks/bench_view.py            # a sim teardown of the HDD (about a minute)
    .venv/bin/python benchmarks/bench_view.py --smoke    # a kinematic one, seconds
"""
from __future__ import annotations

import argparse
import http.client
import io
import shutil
import statistics
import sys
import tempfile
import time
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import SMOKE_HELP, finish
from egrap.cli import main as egrap
from egrap.run_frames import FRAMES_FOLDER
from egrap.view.model import read_run
from egrap.view.server import serving
from engine.loop.journal import JOURNAL_NAME

FIRST_PAINT_TARGET_S, LIVE_TARGET_S = 1.0, 0.5
APPENDS = 5
COMPARED, COMPARE_HEAP_LIMIT_MIB = 10, 50.0
OTHER_RUNS = [(device, seed) for seed in (1, 2, 4)  # besides the page's run and the killed one
              for device in ("samsung", "seagate", "western_digital")][:COMPARED - 2]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def get(port: int, path: str) -> tuple[float, str]:
    """Seconds to fetch ``path`` whole, and its text."""
    started = time.perf_counter()
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    connection.request("GET", path)
    text = connection.getresponse().read().decode()
    connection.close()
    return time.perf_counter() - started, text


class Live:
    """A run folder whose journal is the finished run's, handed out a few records at a time."""

    def __init__(self, source: Path, folder: Path):
        self.lines = (source / JOURNAL_NAME).read_text().splitlines(keepends=True)
        self.folder, self.given = folder, len(self.lines) // 3
        folder.mkdir()
        (folder / JOURNAL_NAME).write_text("".join(self.lines[:self.given]))
        if (source / FRAMES_FOLDER).is_dir():  # the frames its records name, as a running run has them
            (folder / FRAMES_FOLDER).symlink_to(source / FRAMES_FOLDER)

    def append(self) -> None:
        more = self.lines[self.given:self.given + 10]
        self.given += len(more)
        with (self.folder / JOURNAL_NAME).open("a") as journal:
            journal.write("".join(more))


def client_updates(port: int, live: Live, failures: list[str]) -> list[float]:
    """Per append: seconds until its event arrives on the stream and the body is fetched again."""
    stream = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    stream.request("GET", f"/run/{live.folder.name}/events")
    response = stream.getresponse()
    times = []
    bars = get(port, f"/run/{live.folder.name}/body")[1].count("<rect class='action'")
    for _ in range(APPENDS):
        started = time.perf_counter()
        live.append()
        line = response.readline()
        while line.strip() == b"":
            line = response.readline()
        if not line.startswith(b"data:"):
            failures.append(f"the event stream sent {line!r}, not an event")
        body = get(port, f"/run/{live.folder.name}/body")[1]
        times.append(time.perf_counter() - started)
        now = body.count("<rect class='action'")
        if now <= bars:
            failures.append(f"an append left the body at {now} bars")
        bars = now
    stream.close()
    return times


def browser_figures(port: int, name: str, live: Live, failures: list[str]) -> tuple[float, list[float], float]:
    """In Chromium: the run page's first contentful paint (s), per append the time until the new
    bars are on screen (s), and the page's JavaScript heap (MiB)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{port}/run/{name}")
        painted = "performance.getEntriesByName('first-contentful-paint')"
        page.wait_for_function(f"{painted}.length > 0", timeout=10_000)  # the entry comes after the paint
        paint = float(page.evaluate(f"{painted}[0].startTime")) / 1000
        heap = float(page.evaluate("performance.memory ? performance.memory.usedJSHeapSize : 0")) / 2**20
        page.goto(f"http://127.0.0.1:{port}/run/{live.folder.name}")
        page.wait_for_timeout(300)  # the event stream is open
        times = []
        for _ in range(APPENDS):
            bars = page.locator("rect.action").count()
            started = time.perf_counter()
            live.append()
            try:
                page.wait_for_function(f"document.querySelectorAll('rect.action').length > {bars}", timeout=5000,
                                       polling="raf")
            except Exception as exc:  # a timeout: the page did not change
                failures.append(f"the live page did not redraw after an append: {exc}")
            times.append(time.perf_counter() - started)
        browser.close()
    return paint, times, heap


def compared_folders(runs_dir: Path, first: Path, smoke: bool) -> list[Path]:
    """The run folders of the comparison: ``first``, 8 others (smoke: copies of it; else kinematic
    teardowns of OTHER_RUNS) and one killed half-way (``first``'s journal cut, no report)."""
    folders = [first]
    for n, (device, seed) in enumerate(OTHER_RUNS, start=1):
        folder = runs_dir / (f"copy-{n}" if smoke else f"{device}-{seed}")
        if smoke:
            shutil.copytree(first, folder)
        else:
            teardown(["--device", device, "--seed", str(seed), "--executor", "kinematic", "--run-dir", str(folder)])
        folders.append(folder)
    killed = runs_dir / "killed"
    killed.mkdir()
    lines = (first / JOURNAL_NAME).read_text().splitlines(keepends=True)
    (killed / JOURNAL_NAME).write_text("".join(lines[:len(lines) // 2]))
    return [*folders, killed]


def teardown(args: list[str]) -> None:
    """An HDD teardown by ``egrap teardown`` in this process, its summary not printed; raises if it fails."""
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):  # its summary is not ours to print
        code = egrap(["teardown", "--pack", "hdd_3_5", *args, "--no-live"])
    if code != 0:
        raise SystemExit(finish([f"the teardown {' '.join(args)} behind the pages exited {code}"]))


def comparison_figures(port: int, folders: list[Path], failures: list[str]) -> None:
    """Print the comparison page's bytes and serve time and, in Chromium, its JavaScript heap."""
    path = "/compare?" + "&".join(f"run={folder.name}" for folder in folders)
    cold, page = get(port, path)
    warm = statistics.median(get(port, path)[0] for _ in range(5))
    missing = [f.name for f in folders if f"<tr class='run' data-run='{f.name}'>" not in page]
    makespans = page.count("<td class='makespan'>") - page.count("<td class='makespan'>-</td>")
    if missing or makespans != len(folders):
        failures.append(f"the comparison shows {makespans} makespans of {len(folders)} runs (missing: {missing})")
    print(f"  the comparison of {len(folders)} run folders: {len(page) / 1024:.0f} KiB, served in "
          f"{cold * 1000:.0f} ms (its runs read), {warm * 1000:.1f} ms again (median of 5)")
    if not Path(CHROMIUM).is_file():
        return
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        tab = browser.new_page()
        metrics = tab.context.new_cdp_session(tab)
        metrics.send("Performance.enable")
        tab.goto(f"http://127.0.0.1:{port}{path}", wait_until="load")
        read = {m["name"]: m["value"] for m in metrics.send("Performance.getMetrics")["metrics"]}
        loaded = tab.evaluate("performance.getEntries().reduce((n, e) => n + (e.decodedBodySize || 0), 0)")
        browser.close()
    heap, used = read["JSHeapTotalSize"] / 2**20, read["JSHeapUsedSize"] / 2**20
    print(f"  Chromium: the comparison's page {float(loaded) / 1024:.0f} KiB loaded in all, JavaScript heap "
          f"{heap:.1f} MiB held ({used:.1f} MiB in use), {read['Nodes']:.0f} DOM nodes (limit "
          f"{COMPARE_HEAP_LIMIT_MIB:.0f} MiB: {'met' if heap <= COMPARE_HEAP_LIMIT_MIB else 'MISSED'})")
    if heap > COMPARE_HEAP_LIMIT_MIB:
        failures.append(f"the comparison of {len(folders)} runs holds {heap:.1f} MiB of JavaScript heap "
                        f"(limit {COMPARE_HEAP_LIMIT_MIB:.0f} MiB)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    args = parser.parse_args()
    failures: list[str] = []
    executor = ["--executor", "kinematic"] if args.smoke else []
    with tempfile.TemporaryDirectory() as scratch:
        runs_dir = Path(scratch)
        run = runs_dir / "seagate-3"
        teardown(["--device", "seagate", "--seed", "3", *executor, "--run-dir", str(run)])
        shown = read_run(run)
        folders = compared_folders(runs_dir, run, args.smoke)
        with serving(runs_dir) as port:
            get(port, f"/run/{run.name}")  # warm-up
            serve_times, page = zip(*(get(port, f"/run/{run.name}") for _ in range(5)), strict=True)
            missing = [p for p in shown.report["removed"] if f">{p}<" not in page[0]]
            if missing:
                failures.append(f"the page lacks {len(missing)} removed part(s), e.g. {missing[0]}")
            print(f"egrap view of a {'kinematic' if args.smoke else 'sim'} HDD teardown (makespan "
                  f"{shown.report['makespan_s'] / 60:.1f} min, simulated; {len(shown.intervals)} bars); "
                  f"times measured on this machine")
            served_ms = statistics.median(serve_times) * 1000
            print(f"  the run's page: {len(page[0]) / 1024:.0f} KiB, served in {served_ms:.1f} "
                  f"ms (median of 5)")
            kept = sorted((run / FRAMES_FOLDER).iterdir()) if (run / FRAMES_FOLDER).is_dir() else []
            thumbnails = page[0].count("<img class='frame")
            print(f"  camera frames kept: {len(kept)} files of {sum(f.stat().st_size for f in kept) / 2**20:.1f} MiB "
                  f"in {len(shown.frames)} sets, {thumbnails} images on the page")
            updates = client_updates(port, Live(run, runs_dir / "live-client"), failures)
            print(f"  a record appended -> its event and the body fetched again (HTTP client): "
                  f"{statistics.median(updates) * 1000:.0f} ms median, {max(updates) * 1000:.0f} ms worst "
                  f"of {APPENDS}")
            if Path(CHROMIUM).is_file():
                paint, shown_times, heap = browser_figures(port, run.name, Live(run, runs_dir / "live-browser"),
                                                           failures)
                live = statistics.median(shown_times)
                print(f"  Chromium: first contentful paint {paint * 1000:.0f} ms (target <= "
                      f"{FIRST_PAINT_TARGET_S * 1000:.0f} ms: {'met' if paint <= FIRST_PAINT_TARGET_S else 'MISSED'})"
                      f", JavaScript heap {heap:.1f} MiB")
                print(f"  Chromium: a record appended -> the new bars on screen {live * 1000:.0f} ms median, "
                      f"{max(shown_times) * 1000:.0f} ms worst (target <= {LIVE_TARGET_S * 1000:.0f} ms: "
                      f"{'met' if live <= LIVE_TARGET_S else 'MISSED'})")
            else:
                print(f"  no Chromium at {CHROMIUM}: the on-screen figures were not measured "
                      "(apt-get install chromium)")
            comparison_figures(port, folders, failures)
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
