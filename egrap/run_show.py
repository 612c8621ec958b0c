"""``egrap show RUN_DIR``: a run looked at again, finished or not.

A run whose last session ended (complete, incomplete, audit failed) is shown from its report.json;
one interrupted, killed or still running (its journal's last session has no ``end``, or an
interrupted one) from its journal, by the same reader a resume uses and the same summary a run's
end writes (``egrap.teardown_run.journal_summary``), its verdict "not judged": nothing asked the
world whether the device is empty.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from egrap.run_lock import lock_holder
from egrap.teardown_report import summary_table
from engine.errors import EgrapError, UsageError
from engine.loop.journal import JOURNAL_NAME, JournalState, NeverStarted, read_journal

REPORT_NAME = "report.json"


@dataclass(frozen=True)
class ShownRun:
    """A run folder's run as ``egrap show`` tells it."""

    folder: Path
    read_from: str             # report.json, or journal.jsonl where the last session wrote no report
    state: str                 # complete, incomplete, audit failed, interrupted, not ended
    report: dict[str, Any]     # what report.json holds (or would, built from the journal)
    running: str | None = None  # who holds the folder's lock now (None: no live process)

    def as_dict(self) -> dict[str, Any]:
        return {"run_folder": str(self.folder), "read_from": self.read_from, "state": self.state,
                "running": self.running, "report": self.report}

    def as_text(self) -> str:
        config = self.report["config"]
        head = (f"run {self.folder}: pack {config['pack']}, device {config['device']}, seed {config['seed']}, "
                f"executor {config['executor']}")
        lines = [head, f"state: {self.state}", f"read from: {self.folder / self.read_from}"]
        if self.running:
            lines.append(f"running now: {self.running} holds the folder; what follows is its journal so far")
        elif self.read_from == JOURNAL_NAME:
            lines.append(f"go on with: egrap teardown --resume {self.folder}")
        return "\n".join([*lines, "", summary_table(self.report, bool(self.report["simulated"]))])


def show_run(folder: Path, state: JournalState | None = None) -> ShownRun:
    """The run in ``folder``: from its report where its last session ended, else from its journal
    (``state``: the journal already read)."""
    if not folder.is_dir():
        raise UsageError(f"{folder}: no such run folder")
    journal, report = folder / JOURNAL_NAME, folder / REPORT_NAME
    running = lock_holder(folder)
    if not journal.is_file():
        if report.is_file():  # a report whose journal was taken away: all there is
            data = _read_report(report)
            return ShownRun(folder, REPORT_NAME, str(data["result"]), data, running)
        raise UsageError(f"{folder}: not a run folder (it holds neither {JOURNAL_NAME} nor {REPORT_NAME})")
    try:
        state = state or read_journal(journal)
    except NeverStarted as exc:
        raise UsageError(str(exc)) from None
    ended = state.ended
    if ended is not None and ended.get("result") != "interrupted" and report.is_file() and not running:
        data = _read_report(report)
        return ShownRun(folder, REPORT_NAME, str(data["result"]), data, running)
    return ShownRun(folder, JOURNAL_NAME, _state_word(ended), _journal_report(state), running)


def _state_word(ended: dict[str, Any] | None) -> str:
    """How a run's last session stopped, in words."""
    if ended is None:
        return "not ended: killed, or running still"
    if ended.get("result") == "interrupted":
        return f"interrupted ({ended.get('signal', 'SIGINT')}; the arms: {ended.get('arms_stopped') or 'stopped'})"
    return str(ended.get("result"))


def _journal_report(state: JournalState) -> dict[str, Any]:
    """The report the run's journal makes (as its end would write it), its result the state's."""
    from egrap.teardown_run import journal_summary, run_report  # the run's machinery: only for a journal
    from engine.cell.loader import load_cell
    from engine.pack.loader import load_pack

    config = state.config
    result, data = journal_summary(state, load_pack(config["pack"]), load_cell(config["cell"]))
    report = run_report(config, result, data)
    if state.ended is None or state.ended.get("result") == "interrupted":
        report["result"] = "interrupted" if state.ended else "not ended"
    return report


def _read_report(path: Path) -> dict[str, Any]:
    """report.json as a dict; a located error for one that is not a run's report."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise EgrapError(f"{path}:{exc.lineno}:{exc.colno}: not a run's report: {exc.msg}") from None
    missing = [key for key in ("config", "result", "simulated", "layers_s", "verdict") if key not in data] \
        if isinstance(data, dict) else ["a JSON object"]
    if missing:
        raise EgrapError(f"{path}:1:1: not a run's report: it lacks {', '.join(missing)}")
    return data
