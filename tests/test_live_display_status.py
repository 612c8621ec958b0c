"""What the live display says between and around actions, checked on a real kinematic teardown:
"scanning" while the loop scans, a holding arm as holding, "writing figures" with its progress at
the end, the wall time elapsed, and an estimate of the time left from the pack's nominal times
(``egrap.time_left``) that comes near the run's real makespan."""
from __future__ import annotations

import io
from typing import Any

import pytest
from rich.console import Console

from egrap.live_display import LiveDisplay, clock_time, display_for
from egrap.teardown_progress import Progress
from egrap.teardown_run import new_config, run_in_folder
from egrap.time_left import NominalTimes, template_seconds
from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.cell.loader import load_cell
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.records import Interval, Outcome
from executors.kinematic import KinematicExecutor
from sim.model import load_device_model


def _text(display: LiveDisplay) -> str:
    console = Console(file=io.StringIO(), width=200, record=True)
    console.print(display.render())
    return console.export_text()


def _row(text: str, arm: str) -> str:
    return next(line for line in text.splitlines() if line.startswith(arm + " "))


class _Checker(RunListener):
    """Told every event after the display: checks what the display draws then."""

    def __init__(self, display: LiveDisplay):
        self.display = display
        self.wrong: list[str] = []
        self.scans = self.holds = self.lets_go = 0
        self.estimates: list[tuple[float, float]] = []  # (sim elapsed, estimated left) at each action's start

    def _expect(self, what: str, shown: bool, text: str) -> None:
        if shown:
            return
        self.wrong.append(f"{what}:\n{text}")

    def scanning(self, side: str, at: float) -> None:
        self.scans += 1
        text = _text(self.display)
        self._expect(f"'now: scanning side {side}'", f"now: scanning side {side}" in text, text)
        for arm, state in self.display.arms.items():
            self._expect(f"{arm} idle (scanning)", bool(state.action) or "idle (scanning)" in _row(text, arm), text)

    def scanned(self, side: str, start: float, end: float) -> None:
        text = _text(self.display)
        self._expect("no scan after it ended", "scanning" not in text and "now: working" in text, text)

    def started(self, arm: str, action: Action, at: float) -> None:
        d = self.display
        assert d.nominal is not None
        self.estimates.append((d.now, d.nominal.estimate(d.now, d.seen_labels, d.removed_ids, d.side)))

    def finished(self, action: Action, outcome: Outcome) -> None:
        if action.role is Role.TAKE_HOLD and outcome.success:
            self.holds += 1
            text = _text(self.display)
            self._expect(f"{outcome.arm} holding {action.part}",
                         f"holding {action.part}" in _row(text, outcome.arm), text)

    def held(self, interval: Interval) -> None:
        self.lets_go += 1
        text = _text(self.display)
        self._expect(f"{interval.arm} no longer holding", "holding" not in _row(text, interval.arm)
                     and f"held {interval.part}" in _row(text, interval.arm), text)


@pytest.fixture(scope="module")
def watched_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A kinematic teardown of the seagate (held actuator screws) with the display and a checker."""
    folder = tmp_path_factory.mktemp("watched") / "run"
    config = new_config("hdd_3_5", "seagate", 4, "paper_testbed", "kinematic", [])
    display = display_for(config, None, Console(file=io.StringIO(), width=200))
    checker = _Checker(display)
    figures: list[tuple[int, int, str, str]] = []

    def writing(done: int, total: int, name: str) -> None:
        display.writing(done, total, name)
        figures.append((done, total, name, _text(display)))

    with display:
        record = run_in_folder(config, folder, Progress(echo=display.line), None, display, checker, figures=writing)
    return {"folder": folder, "record": record, "display": display, "checker": checker, "figures": figures}


@pytest.mark.slow
def test_the_display_says_scanning_during_each_scan_and_holding_during_each_hold(watched_run: dict[str, Any]) -> None:
    checker: _Checker = watched_run["checker"]
    assert not checker.wrong, "\n\n".join(checker.wrong[:3])
    assert checker.scans == watched_run["record"].data["scans"] > 3
    assert checker.holds == checker.lets_go > 0  # the held actuator screws


@pytest.mark.slow
def test_the_display_counts_the_figures_it_writes_at_the_end(watched_run: dict[str, Any]) -> None:
    figures = watched_run["figures"]
    pngs = sorted(p.name for p in watched_run["folder"].glob("*.png"))
    *drawing, last = figures
    assert sorted(name for _, _, name, _ in drawing) == pngs and len(pngs) == 7
    for done, total, name, text in drawing:
        assert f"now: writing figures {done + 1} of {total}: {name}" in text
    assert last[:3] == (7, 7, "") and "now: done: 7 figures written" in last[3]


@pytest.mark.slow
def test_the_estimate_of_the_time_left_comes_near_the_makespan(watched_run: dict[str, Any]) -> None:
    makespan = watched_run["record"].result.makespan
    estimates = watched_run["checker"].estimates
    halfway = [(now, left) for now, left in estimates if makespan / 3 <= now <= 2 * makespan / 3]
    assert halfway
    for now, left in halfway:  # the pace so far carries over to the work left
        assert abs(now + left - makespan) < 0.15 * makespan, (now, left, makespan)
    assert estimates[0][1] > 0 and _text(watched_run["display"]).count("sim ~0 s") == 1  # nothing left at the end


@pytest.mark.slow
def test_a_resumed_runs_display_carries_on_from_its_journal(watched_run: dict[str, Any]) -> None:
    state = read_journal(watched_run["folder"] / JOURNAL_NAME)
    display = display_for(state.config, state, Console(file=io.StringIO(), width=200))
    text = _text(display)
    assert len(state.seen) == 30 and f"{state.offset:.1f} s sim elapsed" in text
    assert "parts left 0 of 30 seen" in text and "side bottom up" in text and "sim ~0 s" in text


def test_a_full_device_is_the_device_models_parts_and_the_turns_still_to_come(hdd_pack: Pack) -> None:
    cell = load_cell()
    model = load_device_model("seagate", hdd_pack)
    nominal = NominalTimes.of(hdd_pack, cell, [p.label for p in model.parts.values()])
    executor = KinematicExecutor()
    executor.setup(cell)
    screw = hdd_pack.labels["screw"]
    arm = next(a for a in cell.arms.values() if hdd_pack.templates[screw.actions[0]].capability in a.capabilities)
    assert nominal.per_label["screw"] == sum(template_seconds(hdd_pack.templates[t], arm, executor)
                                             for t in screw.actions) > 0
    every_part = sum(nominal.per_label[p.label] for p in model.parts.values())
    assert nominal.left({}, [], "top") == pytest.approx(every_part + nominal.per_turn)  # one turn to come
    assert nominal.left({}, [], "bottom") == pytest.approx(every_part)
    seen = {p.id: p.label for p in model.parts.values()}
    assert nominal.left(seen, list(seen), "bottom") == 0.0
    # before anything is done, the estimate is the nominal time itself; then it goes at the run's pace
    assert nominal.estimate(0.0, {}, [], "top") == nominal.left({}, [], "top")
    lid = {"lid": "lid"}
    assert nominal.estimate(3 * nominal.per_label["lid"], lid, ["lid"], "top") \
        == pytest.approx(3 * nominal.left(lid, ["lid"], "top"))


def test_a_pack_without_models_counts_its_expected_parts_or_one_of_each_label(hdd_pack: Pack) -> None:
    nominal = NominalTimes.of(hdd_pack, load_cell())
    assert dict(nominal.full) == {name: count.high if (count := label.expects()) else 1  # a family's own: not here
                                  for name, label in hdd_pack.labels.items()}
    assert nominal.full["platter"] == 5 and nominal.full["screw"] == 1
    seen = {f"screw_{i}": "screw" for i in range(8)}
    assert nominal.left(seen, [], "bottom") == pytest.approx(nominal.left({}, [], "bottom")
                                                             + 7 * nominal.per_label["screw"])


def test_the_wall_time_elapsed_is_shown_as_people_read_it(hdd_pack: Pack) -> None:
    now = [100.0]
    display = LiveDisplay(hdd_pack, ["tooling", "manipulation"], "t", simulated=True, wall=lambda: now[0])
    now[0] = 175.0
    assert "wall 1:15 elapsed" in _text(display) and "time left" not in _text(display)  # no nominal times given
    assert "now: starting" in _text(display)  # until the first scan
    assert [clock_time(s) for s in (0.4, 42, 187, 3727)] == ["0 s", "42 s", "3:07", "1:02:07"]
