"""What a person sees of `egrap teardown`: the live display, the part graph PNGs per layer, and
the summary table, each checked against the run's own record (journal, timeline) read back."""
from __future__ import annotations

import io
import json
import os
import pty
import re
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from rich.console import Console

from egrap.graph_png import NODE_STYLES, draw_layer_graph, layer_graph, ranks
from egrap.live_display import LiveDisplay, display_for
from egrap.teardown_progress import Progress
from egrap.teardown_report import LayerStarts, summary_table
from egrap.teardown_run import new_config, run_in_folder
from engine.actions.factory import Action
from engine.graph.edge import Edge
from engine.loop.journal import JOURNAL_NAME
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.records import Outcome
from engine.scene.model import PartInstance
from tests.conftest import REPO, egrap

FAULTED = ["screw_not_out=0.2", "vacuum_leak=0.2"]  # seed 4 on the seagate: re-opens and recoveries


def _text(display: LiveDisplay) -> str:
    console = Console(file=io.StringIO(), width=160, record=True)
    console.print(display.render())
    return console.export_text()


class _Watcher(RunListener):
    """Told every event after the display: re-derives from the events alone what the display
    should show, and compares it with what the display draws at each action's start."""

    def __init__(self, display: LiveDisplay, pack: Pack, progress: Progress):
        self.display, self.pack, self.progress = display, pack, progress
        self.seen_ids: set[str] = set()
        self.removed_ids: set[str] = set()
        self.latest = 0.0
        self.checked: list[str] = []
        self.wrong: list[str] = []
        self.reopens = 0

    def started(self, arm: str, action: Action, at: float) -> None:
        self.latest = max(self.latest, at)
        text = _text(self.display)
        row = next((line for line in text.splitlines() if line.startswith(arm + " ")), "")
        expected = [f"parts left {len(self.seen_ids - self.removed_ids)} of {len(self.seen_ids)} seen",
                    f"{self.latest:.1f} s sim elapsed"]
        if action.label:
            expected.append(f"layer {self.pack.labels[action.label].layer}")
        if self.progress.lines:
            expected.append(self.progress.lines[-1][:60])
        missing = [e for e in expected if e not in text]
        if action.id not in row:
            missing.append(f"{action.id} on the row of {arm}")
        if missing:
            self.wrong.append(f"at {action.id}: {missing} not in\n{text}")
        self.checked.append(action.id)

    def finished(self, action: Action, outcome: Outcome) -> None:
        self.latest = max(self.latest, outcome.finished_at)

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        self.seen_ids.update(p.id for p in parts)

    def removed(self, part_id: str, at: float) -> None:
        self.removed_ids.add(part_id)

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self.removed_ids.discard(part_id)
        self.reopens += 1

    def vanished(self, part_id: str, at: float) -> None:
        self.seen_ids.discard(part_id)


@pytest.fixture(scope="module")
def faulted_run(tmp_path_factory: pytest.TempPathFactory, hdd_pack: Pack) -> dict[str, Any]:
    """One sim teardown with faults that re-open screws and make lifts slip, run with the live
    display (on a console of its own), a watcher behind it and a second LayerStarts."""
    folder = tmp_path_factory.mktemp("faulted") / "run"
    folder.mkdir()
    config = new_config("hdd_3_5", "seagate", 4, "paper_testbed", "sim", FAULTED, scanner="oracle")
    display = display_for(config, None, Console(file=io.StringIO(), width=160))
    progress = Progress(echo=display.line)
    watcher, starts = _Watcher(display, hdd_pack, progress), LayerStarts(hdd_pack)
    with display:
        record = run_in_folder(config, folder, progress, None, display, watcher, starts)
    return {"folder": folder, "record": record, "display": display, "watcher": watcher, "starts": starts}


def _journal(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines() if line.strip()]


# -- the live display ------------------------------------------------------------------------------

@pytest.mark.slow
def test_the_live_display_shows_each_arms_action_the_layer_parts_left_and_sim_time(faulted_run: dict[str, Any]) -> None:
    watcher: _Watcher = faulted_run["watcher"]
    assert watcher.reopens > 0  # the run re-opened parts: parts left went up again
    assert len(watcher.checked) > 50 and not watcher.wrong, "\n\n".join(watcher.wrong[:3])
    final = _text(faulted_run["display"])
    seen: set[str] = set()  # replayed from the journal, in order
    removed: set[str] = set()
    for r in _journal(faulted_run["folder"]):
        if r["kind"] == "seen":
            seen.update(p["id"] for p in r["parts"])
        elif r["kind"] == "removed":
            removed.add(r["part"])
        elif r["kind"] == "reopened":
            removed.discard(r["part"])
        elif r["kind"] == "vanished":
            seen.discard(r["part"])
    assert f"parts left {len(seen - removed)} of {len(seen)} seen" in final
    assert "idle" in final and "side bottom up" in final


@pytest.mark.slow
def test_the_log_and_journal_are_the_same_with_and_without_the_live_display(tmp_path: Path) -> None:
    runs = {}
    for flag in ("--live", "--no-live"):
        folder = tmp_path / flag
        result = egrap("teardown", "--executor", "kinematic", "--device", "samsung", "--seed", "5",
                       "--run-dir", str(folder), flag)
        assert result.returncode == 0, result.stderr[-2000:]
        runs[flag] = (result, (folder / "teardown.log").read_text(), (folder / JOURNAL_NAME).read_text())
    (live, live_log, live_journal), (plain, plain_log, plain_journal) = runs["--live"], runs["--no-live"]
    assert live_log == plain_log and live_journal == plain_journal
    assert "parts left 0 of 30 seen" in live.stderr and "parts left" not in plain.stderr
    plain_lines = [line for line in plain.stderr.splitlines() if line.startswith("[")]
    assert plain_lines == live_log.splitlines()[:len(plain_lines)]  # a line per action, as the log has them
    assert live.stdout.replace("--live", "--no-live") == plain.stdout  # the summary table, on stdout either way


def _teardown_on(stderr_is_a_terminal: bool, folder: Path) -> str:
    """Run `egrap teardown` (kinematic) in a child whose stderr is a terminal or a pipe; its stderr."""
    command = [sys.executable, "-c", "from egrap.cli import main; import sys; sys.exit(main())", "teardown",
               "--executor", "kinematic", "--seed", "5", "--device", "samsung", "--run-dir", str(folder)]
    env = {**os.environ, "PYTHONPATH": str(REPO), "COLUMNS": "150"}
    if not stderr_is_a_terminal:
        child = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120, check=False)
        assert child.returncode == 0, child.stderr[-2000:]
        return child.stderr
    leader, follower = pty.openpty()
    chunks: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the child is gone and the terminal closed
                return
            if not chunk:
                return
            chunks.append(chunk)

    reader = threading.Thread(target=drain)
    reader.start()
    try:
        on_a_terminal = subprocess.run(command, env=env, stdout=subprocess.PIPE, stderr=follower, timeout=120,
                                       check=False)
    finally:
        os.close(follower)
        reader.join(30)
        os.close(leader)
    assert on_a_terminal.returncode == 0
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.slow
def test_a_terminal_gets_the_live_display_and_a_pipe_the_plain_lines(tmp_path: Path) -> None:
    on_terminal = _teardown_on(True, tmp_path / "tty")
    assert "parts left 0 of 30 seen" in on_terminal and "manipulation" in on_terminal
    assert "\x1b[" in on_terminal  # redrawn in place
    piped = _teardown_on(False, tmp_path / "pipe")
    assert "parts left" not in piped and "\x1b[" not in piped
    outcomes = [r for r in _journal(tmp_path / "pipe") if r["kind"] == "outcome"]
    assert sum(" ok" in line or "FAILED" in line for line in piped.splitlines()) == len(outcomes)


# -- the part graph per layer ------------------------------------------------------------------------

def _part(pid: str, label: str) -> PartInstance:
    return PartInstance.make(pid, label, [0.0, 0.0, 0.02])


def test_a_layer_graph_has_its_parts_the_outside_sources_and_the_rules(hdd_pack: Pack) -> None:
    parts = [_part("lid", "lid"), _part("lid_screw_1", "screw"), _part("holder", "platter_holder"),
             _part("holder_screw_1", "platter_holder_screw")]
    edges = [Edge("lid_screw_1", "lid", ("screws_hold_lid",)), Edge("lid", "holder", ("lid_covers_internals",)),
             Edge("holder_screw_1", "holder", ("holder_screws_hold_holder",)),
             Edge("never_seen", "holder", ("some_rule",))]
    graph = layer_graph(hdd_pack, "L2", parts, edges, removed={"lid", "holder_screw_1"})
    assert set(graph.nodes) == {"holder", "holder_screw_1", "lid"}  # never_seen is not among the parts
    assert graph.nodes["lid"] == {"label": "lid (L1)", "removed": True, "outside": True}
    assert graph.nodes["holder"] == {"label": "platter_holder", "removed": False, "outside": False}
    assert graph.edges["lid", "holder"]["rules"] == "lid_covers_internals"
    assert ("lid_screw_1", "lid") not in graph.edges  # into L1, not this layer
    assert ranks(graph) == {"lid": 0, "holder_screw_1": 0, "holder": 1}


def test_ranks_put_a_cycle_on_one_rank(hdd_pack: Pack) -> None:
    parts = [_part(p, "screw") for p in ("a", "b", "c")]
    edges = [Edge("a", "b", ("r",)), Edge("b", "a", ("r",)), Edge("b", "c", ("r",))]
    assert ranks(layer_graph(hdd_pack, "L1", parts, edges, set())) == {"a": 0, "b": 0, "c": 1}


def _has_colour(png: Path, colour: str) -> bool:
    pixels = matplotlib.image.imread(png)[..., :3]
    rgb = np.array([int(colour[i:i + 2], 16) / 255 for i in (1, 3, 5)])
    return bool((np.abs(pixels - rgb).max(axis=-1) < 0.01).sum() > 50)


def test_removed_parts_are_filled_and_the_png_is_written_whole(tmp_path: Path, hdd_pack: Pack) -> None:
    parts = [_part("lid", "lid"), _part("lid_screw_1", "screw")]
    edges = [Edge("lid_screw_1", "lid", ("screws_hold_lid",))]
    removed_fill = NODE_STYLES["removed"][0]
    draw_layer_graph(layer_graph(hdd_pack, "L1", parts, edges, {"lid_screw_1"}), tmp_path / "one.png", "one")
    draw_layer_graph(layer_graph(hdd_pack, "L1", parts, edges, set()), tmp_path / "none.png", "none")
    assert _has_colour(tmp_path / "one.png", removed_fill) and not _has_colour(tmp_path / "none.png", removed_fill)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["none.png", "one.png"]  # no temporary file left


@pytest.mark.slow
def test_the_run_folder_has_each_layers_graph_at_the_end_and_as_it_began(faulted_run: dict[str, Any],
                                                                         hdd_pack: Pack) -> None:
    folder: Path = faulted_run["folder"]
    for layer in ("L1", "L2", "L3"):
        for name in (f"graph_{layer}.png", f"graph_{layer}_start.png"):
            image = matplotlib.image.imread(folder / name)
            assert image.shape[0] > 200 and image.shape[1] > 400, name
    # the parts seen as L2 began, re-derived from the journal: every part seen before the first
    # 'seen' record that holds an L2 part, and that record's own
    seen_then: set[str] = set()
    for record in _journal(folder):
        if record["kind"] == "seen":
            seen_then.update(p["id"] for p in record["parts"])
            if any(hdd_pack.labels[p["label"]].layer == "L2" for p in record["parts"]):
                break
    parts, removed = faulted_run["starts"].starts["L2"]
    assert {p.id for p in parts} == seen_then and "platter" not in seen_then  # under its clamp then
    assert {"lid", "lid_screw_1"} <= removed
    assert set(faulted_run["starts"].starts) == {"L1", "L2", "L3"}


# -- the summary table -------------------------------------------------------------------------------

@pytest.mark.slow
def test_the_summary_table_counts_what_the_record_holds(faulted_run: dict[str, Any]) -> None:
    folder: Path = faulted_run["folder"]
    journal = _journal(folder)
    intervals = json.loads((folder / "timeline.json").read_text())["intervals"]
    table = summary_table(faulted_run["record"].data, True)
    figures = table.split("\n\n", 1)[0]  # the table of figures; where the time went follows it
    rows = dict(re.split(r"\s{2,}", line, maxsplit=1) for line in figures.splitlines()[2:])
    assert table.splitlines()[0] == "teardown summary (simulated)"
    assert rows["recoveries"] == str(sum(r["kind"] == "recovered" for r in journal))
    assert rows["re-opened"] == str(sum(r["kind"] == "reopened" for r in journal))
    assert rows["failed actions"] == str(sum(i["outcome"] != "success" for i in intervals))
    assert rows["retries"] == str(sum(i["attempt"] > 0 and i["role"] == "operate" for i in intervals))
    assert int(rows["recoveries"]) > 0 and int(rows["re-opened"]) > 0
    screws = [r["part"] for r in journal if r["kind"] == "removed" and "screw" in r["part"]]
    assert rows["screws cleared"] == f"{len(set(screws))} of {len(set(screws))} seen"
    assert rows["result"] == "complete"
    assert [k for k in rows if k.startswith("layer")] == ["layer L1", "layer L2", "layer L3"]
    assert (folder / "teardown.log").read_text().endswith(table + "\n")


@pytest.mark.slow
def test_the_summary_lists_every_violation_the_audit_found(faulted_run: dict[str, Any]) -> None:
    """A failed audit says what failed, not only how many: each violation under the table."""
    found = ["precedence [lid_screws_hold_lid]: lid is worked on at 396.72 s while screw_8 is in place",
             "workspace [cell margin]: the tools of 'manipulation' and 'tooling' come within 4 mm"]
    data = {**faulted_run["record"].data, "audit": "failed, 2 violations in 465 checks", "audit_violations": found}
    lines = summary_table(data, True).splitlines()
    assert lines[-3:] == ["the audit found:", f"- {found[0]}", f"- {found[1]}"]
    assert faulted_run["record"].data["audit_violations"] == []  # the faulted run passed: nothing listed
    assert "the audit found:" not in summary_table(faulted_run["record"].data, True)
