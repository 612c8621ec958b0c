"""Kill at every record boundary: a teardown stopped right after journal line k is on disk (the
journal's test hook, ``kill_after``: nothing after that line is written, as after a SIGKILL), then
resumed from its journal (some resumes stopped again), ends as the uninterrupted run of its seed
does: complete with the audit passed, no part action done twice, the same parts removed."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from egrap.teardown_progress import Progress
from egrap.teardown_run import RunRecord, new_config, run_in_folder
from engine.cell.loader import load_cell
from engine.defaults import DEFAULT_CELL
from engine.loop.journal import JOURNAL_NAME, RecordKill, kill_after, read_journal
from engine.scheduling.state import AT_HOME
from tests.conftest import REPO

KINEMATIC = ("hdd_3_5", "samsung", 5, "kinematic")
SIM = ("hdd_3_5", "seagate", 2, "sim")


def _config(pack: str, device: str, seed: int, executor: str) -> dict[str, Any]:
    return new_config(pack, device, seed, DEFAULT_CELL, executor, [], scanner="oracle")


def _run(config: dict[str, Any], folder: Path, kill_at: int | None) -> RunRecord | None:
    """One session of the run in ``folder`` (a resume where it has a journal), stopped after
    journal line ``kill_at`` (None: to its end); None when it was stopped."""
    state = read_journal(folder / JOURNAL_NAME) if (folder / JOURNAL_NAME).is_file() else None
    hook = kill_after(kill_at) if kill_at is not None else None
    try:
        return run_in_folder(config, folder, Progress(state.offset if state else 0.0), state,
                             drawings=False, durable=False, after_record=hook)
    except RecordKill:
        return None


def _records(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines()]


def _assert_taken_home_first(records: list[dict[str, Any]]) -> None:
    """The last session of the journal's ``records`` first takes home each arm the earlier ones
    left away from home or mid-action, before any arm does anything else."""
    homes = {name: arm.home for name, arm in load_cell(DEFAULT_CELL).arms.items()}
    start = max(n for n, r in enumerate(records) if r["kind"] == "session")
    at, moving = dict(homes), set()  # where each arm's last outcome left it (None: the executor did not say)
    for r in records[:start]:
        if r["kind"] == "intent":
            moving.add(r["arm"])
        elif r["kind"] == "outcome":
            moving.discard(r["arm"])
            at[r["arm"]] = r["at"] or at[r["arm"]]
    away = moving | {arm for arm, pose in at.items() if math.dist(pose, homes[arm]) > AT_HOME}
    session = records[start:]
    outcomes = [r for r in session if r["kind"] == "outcome"]
    leading = next((n for n, r in enumerate(outcomes) if r["interval"]["role"] not in ("retreat", "let_go")),
                   len(outcomes))
    homed = {r["arm"] for r in outcomes[:leading] if math.dist(r["at"], homes[r["arm"]]) <= AT_HOME}
    assert away <= homed, (away, [r["action"] for r in outcomes[:leading + 1]])


def _assert_chains_whole(records: list[dict[str, Any]]) -> None:
    """No arm starts on another part while one it began is still on it (a screw out and on its
    bit, not yet dropped): each part's successful operations on an arm come one after another."""
    by_arm: dict[str, list[str]] = {}
    for r in records:
        if r["kind"] == "outcome" and r["success"] and r["part"] and r["interval"]["role"] == "operate":
            by_arm.setdefault(r["arm"], []).append(r["part"])
    for arm, parts in by_arm.items():
        blocks = [p for n, p in enumerate(parts) if n == 0 or parts[n - 1] != p]
        assert len(blocks) == len(set(blocks)), (arm, [p for p, n in Counter(blocks).items() if n > 1])


@dataclass(frozen=True)
class Tally:
    """What the kills at a set of boundaries came to."""

    boundaries: int = 0
    complete: int = 0          # resumed to a complete teardown, audit and verdict passed
    duplicated: int = 0        # part actions that succeeded more than once, over all runs
    lost: int = 0              # parts the uninterrupted run removed and a resumed one did not
    killed_again: int = 0      # resumes stopped again at a later boundary


def _killed_and_resumed(config: dict[str, Any], folder: Path, k: int, again: int | None,
                        reference: set[str]) -> Tally:
    """Kill the run after line ``k``; resume it (the first resume killed ``again`` lines later,
    where given) to its end; what came of it."""
    assert _run(config, folder, k) is None
    assert len(_records(folder)) == k  # nothing after the boundary reached the journal
    record = _run(config, folder, k + again) if again is not None else None
    killed_again = int(again is not None and record is None)
    while record is None:
        record = _run(config, folder, None)
    records = _records(folder)
    _assert_taken_home_first(records)
    _assert_chains_whole(records)
    done = Counter((r["part"], r["interval"]["template"]) for r in records
                   if r["kind"] == "outcome" and r["success"] and r["part"] and r["interval"]["role"] == "operate")
    removals = Counter(r["part"] for r in records if r["kind"] == "removed")
    assert [r["kind"] for r in records].count("session") == (k > 1) + killed_again + 1  # line 1: the run record
    return Tally(1, int(record.result.complete), sum(n - 1 for n in done.values() if n > 1)
                 + sum(n - 1 for n in removals.values() if n > 1), len(reference - set(removals)), killed_again)


def _sum(tallies: list[Tally]) -> Tally:
    return Tally(*(sum(getattr(t, f) for t in tallies) for f in ("boundaries", "complete", "duplicated", "lost",
                                                                  "killed_again")))


@pytest.fixture(scope="module")
def kinematic_reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict[str, Any]], set[str]]:
    """The uninterrupted run of the kinematic seed: its journal's records and the parts it removed."""
    folder = tmp_path_factory.mktemp("reference") / "run"
    record = _run(_config(*KINEMATIC), folder, None)
    assert record is not None and record.result.complete
    return _records(folder), set(record.result.removed)


def _sampled(records: list[dict[str, Any]]) -> list[int]:
    """Boundaries that cover every kind of record and every role of action: after the first line of
    each kind, the first two outcomes of each role (a hold taken, one let go, a retreat, ...) and
    of an operation that leaves its part on the tool (a screw out, not yet dropped), and the outcome
    of every turn of the device."""
    lines: set[int] = set()
    firsts: dict[str, list[int]] = {}
    for n, r in enumerate(records, 1):
        firsts.setdefault(r["kind"], [n])
        if r["kind"] == "outcome":
            part_way = r["success"] and r["interval"]["role"] == "operate" and not any(
                later["kind"] == "removed" and later["part"] == r["part"] for later in records[n:n + 2])
            role = firsts.setdefault("part-way" if part_way else r["interval"]["role"], [])
            if len(role) < 2:
                role.append(n)
            if r["interval"]["to_side"]:
                lines.add(n)
    return sorted(lines.union(*firsts.values()))


def _kill_each(config: dict[str, Any], root: Path, boundaries: list[int], reference: set[str]) -> Tally:
    """Kill at each of ``boundaries``, every third resume killed again a few lines on."""
    tallies = [_killed_and_resumed(config, root / f"k{k}", k, 2 + k % 5 if i % 3 == 0 else None, reference)
               for i, k in enumerate(boundaries)]
    tally = _sum(tallies)
    print(f"\n{config['executor']} teardown of {config['device']} seed {config['seed']}: {tally.boundaries} "
          f"boundaries killed, {100 * tally.complete / tally.boundaries:.0f} % resumed complete, "
          f"{tally.killed_again} resumes killed again, {tally.duplicated} duplicated part actions, "
          f"{tally.lost} lost parts")
    return tally


def test_kills_at_a_sample_of_boundaries_of_every_kind_resume_to_the_uninterrupted_teardown(
        tmp_path: Path, kinematic_reference: tuple[list[dict[str, Any]], set[str]]) -> None:
    records, removed = kinematic_reference
    boundaries = _sampled(records)
    kinds = {records[k - 1]["kind"] for k in boundaries}
    assert {"run", "session", "seen", "intent", "outcome", "holding", "removed", "turned", "end"} <= kinds
    roles = {records[k - 1]["interval"]["role"] for k in boundaries if records[k - 1]["kind"] == "outcome"}
    assert {"operate", "take_hold", "let_go", "reorient", "retreat"} <= roles
    tally = _kill_each(_config(*KINEMATIC), tmp_path, boundaries, removed)
    assert tally == Tally(len(boundaries), len(boundaries), 0, 0, tally.killed_again) and tally.killed_again > 0


@pytest.mark.slow
def test_a_kill_at_every_boundary_of_a_kinematic_teardown_resumes_to_the_uninterrupted_one(
        tmp_path: Path, kinematic_reference: tuple[list[dict[str, Any]], set[str]]) -> None:
    records, removed = kinematic_reference
    boundaries = list(range(1, len(records) + 1))
    tally = _kill_each(_config(*KINEMATIC), tmp_path, boundaries, removed)
    assert tally == Tally(len(boundaries), len(boundaries), 0, 0, tally.killed_again)


@pytest.mark.slow
def test_kills_at_every_kind_of_boundary_of_a_sim_teardown_resume_to_the_uninterrupted_one(tmp_path: Path) -> None:
    config = _config(*SIM)
    reference = _run(config, tmp_path / "reference", None)
    assert reference is not None and reference.result.complete
    records = _records(tmp_path / "reference")
    boundaries = _sampled(records)
    tally = _kill_each(config, tmp_path, boundaries, set(reference.result.removed))
    assert tally == Tally(len(boundaries), len(boundaries), 0, 0, tally.killed_again)


def _interrupt_after(line: int) -> Callable[[int], None]:
    """Ctrl-C right after journal line ``line`` is on disk (the KeyboardInterrupt the run's
    Ctrl-C path takes: every arm stopped, the ``end`` record written)."""
    def hook(written: int) -> None:
        if written == line:
            raise KeyboardInterrupt
    return hook


def _action_starts(records: list[dict[str, Any]]) -> list[int]:
    """The line of the first start of each role of action, and of the first held operation."""
    outcomes = [r["interval"] for r in records if r["kind"] == "outcome"]
    roles = {i["action"]: i["role"] for i in outcomes}
    roles.update({i["held"]: "held operation" for i in outcomes if i["role"] == "take_hold"})
    lines: dict[str, int] = {}
    for n, r in enumerate(records, 1):
        if r["kind"] == "intent":
            lines.setdefault(roles[r["action"]], n)
    return sorted(lines.values())


def test_ctrl_c_during_each_kind_of_action_resumes_to_a_complete_audited_teardown(
        tmp_path: Path, kinematic_reference: tuple[list[dict[str, Any]], set[str]]) -> None:
    records, removed = kinematic_reference
    config = _config(*KINEMATIC)
    starts = _action_starts(records)
    assert len(starts) >= 5  # operate, held operation, take hold, let go, retreat, turn
    for k in starts:
        folder = tmp_path / f"k{k}"
        with pytest.raises(KeyboardInterrupt):
            run_in_folder(config, folder, Progress(), None, drawings=False, durable=False,
                          after_record=_interrupt_after(k))
        ended = read_journal(folder / JOURNAL_NAME).ended
        assert ended is not None and ended["result"] == "interrupted"
        record = _run(config, folder, None)
        _assert_taken_home_first(_records(folder))
        _assert_chains_whole(_records(folder))
        assert record is not None and record.result.complete, (k, record and record.result.audit.summary())
        assert set(record.result.removed) == removed
        assert max(Counter(r["part"] for r in _records(folder) if r["kind"] == "removed").values()) == 1


FULL_DISK_RUN = """
import json, resource, signal, sys
from pathlib import Path
from egrap import teardown_run
from egrap.teardown_progress import Progress
from engine.loop.journal import JournalWriteError

config, folder, limit = json.loads(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
built = []
build = teardown_run.build_executor
teardown_run.build_executor = lambda *args: built.append(build(*args)) or built[-1]
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG), as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
try:
    teardown_run.run_in_folder(config, folder, Progress(), None, drawings=False, durable=False)
except JournalWriteError as failure:
    print(json.dumps({"error": str(failure), "arms_stopped": built[0][0].stop_reason}))
"""


def test_a_full_disk_mid_run_stops_every_arm_names_the_journal_and_resumes_once_space_is_freed(
        tmp_path: Path, kinematic_reference: tuple[list[dict[str, Any]], set[str]]) -> None:
    """No file of the run may grow past half the uninterrupted run's journal (RLIMIT_FSIZE: what a
    disk filling up mid-run does to the writes): the run stops, every arm sent its stop, the error
    names the journal and the record that did not fit; once the space is back, a resume finishes it."""
    records, removed = kinematic_reference
    config, folder = _config(*KINEMATIC), tmp_path / "run"
    limit = sum(len(json.dumps(r, sort_keys=True).encode()) + 1 for r in records) // 2
    run = subprocess.run([sys.executable, "-c", FULL_DISK_RUN, json.dumps(config), str(folder), str(limit)],
                         check=False, capture_output=True, text=True, cwd=REPO, timeout=600)
    assert run.returncode == 0 and run.stdout, run.stderr
    stopped = json.loads(run.stdout)
    assert stopped["error"].startswith(f"journal {folder / JOURNAL_NAME}: its '") and "File too large" in stopped[
        "error"] and f"egrap teardown --resume {folder}" in stopped["error"]
    assert stopped["arms_stopped"].startswith("stopped by an error: journal ")
    written = (folder / JOURNAL_NAME).read_bytes()
    assert len(written) <= limit and 1 < written.count(b"\n") < len(records)
    state = read_journal(folder / JOURNAL_NAME)
    assert state.ended is None
    record = _run(config, folder, None)
    resumed = _records(folder)
    assert record is not None and record.result.complete, record and record.result.audit.summary()
    assert [r["kind"] for r in resumed].count("cut") == int(not written.endswith(b"\n"))
    _assert_taken_home_first(resumed)
    _assert_chains_whole(resumed)
    assert set(record.result.removed) == removed
    assert max(Counter(r["part"] for r in resumed if r["kind"] == "removed").values()) == 1
