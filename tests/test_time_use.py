"""Where a run's time goes (engine/audit/time_use.py): each arm's time cut into kinds that add up to
every layer's time, checked on hand-made records, on a kinematic teardown and on the README's sim
teardown (learned detector, fine alignment from the frames), each read back from its run folder."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest

from egrap.gantt import BETWEEN_COLOURS
from egrap.teardown_progress import Progress
from egrap.teardown_report import summary_table
from egrap.teardown_run import new_config, run_in_folder
from engine.actions.roles import Role
from engine.audit.time_use import (
    ALIGNMENT,
    CARRYING,
    HOLDING,
    IDLE,
    KINDS,
    ROTATION,
    SCANNING,
    STEP_KINDS,
    UNTIMED,
    WAITING,
    arm_time,
    together,
    totals,
)
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.pack.loader import load_pack
from engine.pack.primitives import PRIMITIVES
from engine.records import Interval


def _interval(arm: str, action: str, start: float, end: float, role: Role = Role.OPERATE) -> Interval:
    return Interval(arm, action, "t", "c", None, "other", start, end, "success", role=role)


def test_every_primitive_has_a_kind() -> None:
    assert set(STEP_KINDS) == set(PRIMITIVES)
    assert set(STEP_KINDS.values()) <= set(KINDS)


def test_an_arms_time_goes_by_its_steps_and_its_gaps_by_what_else_happens() -> None:
    screw = _interval("a", "screw", 0.0, 10.0)
    hold = _interval("b", "hold", 2.0, 9.0, Role.HOLDING)
    late = _interval("b", "late", 14.0, 20.0)  # nothing recorded of its steps
    steps = {screw: (("approach", 2.0), ("align", 1.5), ("rotate", 6.0))}  # 0.5 s short: the last step's
    stretches = arm_time([screw, hold, late], ["a", "b"], steps, [(11.0, 13.0)])
    a = [(s.start, s.end, s.kind) for s in stretches["a"]]
    assert a == [(0.0, 2.0, CARRYING), (2.0, 3.5, ALIGNMENT), (3.5, 10.0, ROTATION), (10.0, 11.0, IDLE),
                 (11.0, 13.0, SCANNING), (13.0, 14.0, IDLE), (14.0, 20.0, WAITING)]
    b = [(s.start, s.end, s.kind) for s in stretches["b"]]
    assert b == [(0.0, 2.0, WAITING), (2.0, 9.0, HOLDING), (9.0, 10.0, WAITING), (10.0, 11.0, IDLE),
                 (11.0, 13.0, SCANNING), (13.0, 14.0, IDLE), (14.0, 20.0, UNTIMED)]
    for arm in ("a", "b"):
        use = totals(stretches[arm], 1.0, 15.0)
        assert sum(use.values()) == pytest.approx(14.0)
    assert totals(stretches["a"], 1.0, 15.0)[ROTATION] == pytest.approx(6.5)


def test_both_arms_at_work_counts_only_the_time_neither_holds_waits_or_idles() -> None:
    """Arm a works 0-10 s; b holds 2-9 s, then works 9.5-12 s and 14-20 s (its steps unknown at 14:
    untimed, not work); together: 9.5-10 s only."""
    screw = _interval("a", "screw", 0.0, 10.0)
    hold = _interval("b", "hold", 2.0, 9.0, Role.HOLDING)
    lift = _interval("b", "lift", 9.5, 12.0)
    late = _interval("b", "late", 14.0, 20.0)
    steps = {screw: (("approach", 2.0), ("align", 8.0)), lift: (("lift", 2.5),)}
    stretches = arm_time([screw, hold, lift, late], ["a", "b"], steps, [])
    assert together(stretches, 0.0, 20.0) == pytest.approx(0.5)
    assert together(stretches, 9.8, 20.0) == pytest.approx(0.2)
    assert together({"a": stretches["a"]}, 0.0, 20.0) == pytest.approx(10.0)  # one arm: its own work


def _adds_up(report: dict[str, Any], arms: list[str]) -> None:
    """Every layer's kinds add up to the layer's time, for every arm."""
    use = report["time_use_s"]
    assert list(use) == list(report["layers_s"])
    for layer, seconds in report["layers_s"].items():
        assert sorted(use[layer]) == sorted(arms)
        for arm in arms:
            assert set(use[layer][arm]) == set(KINDS)
            assert sum(use[layer][arm].values()) == pytest.approx(seconds, abs=0.01), (layer, arm)


TICK = 0.001  # s: the grid the independent check below measures time on


def _mask(spans: list[tuple[float, float]], ticks: int) -> np.ndarray:
    """Which ticks of the run's grid fall inside any of ``spans``."""
    inside = np.zeros(ticks, dtype=bool)
    for low, high in spans:
        inside[round(low / TICK):round(high / TICK)] = True
    return inside


def _matches_the_record(folder: Path, report: dict[str, Any], arms: list[str]) -> None:
    """The breakdown measured again, by another way, from the run folder's raw records alone
    (``timeline.json``'s intervals, the journal's ``seen`` labels and ``scan`` spans): on a
    millisecond grid, each arm's holding is the time its hold pieces take, its waiting and idle
    together the time it runs no action and no scan holds the cell, its waiting the part of that
    in which another arm runs one; both arms at work the time each runs an action that is not a hold."""
    intervals = json.loads((folder / "timeline.json").read_text())["intervals"]
    records = [json.loads(line) for line in (folder / JOURNAL_NAME).read_text().splitlines()]
    label = {p["id"]: p["label"] for r in records if r["kind"] == "seen" for p in r["parts"]}
    scans = [(r["start"], r["end"]) for r in records if r["kind"] == "scan"]
    layer_of = {name: spec.layer for name, spec in load_pack("hdd_3_5").labels.items()}
    ticks = round(max(i["end"] for i in intervals) / TICK) + 1
    busy = {arm: _mask([(i["start"], i["end"]) for i in intervals if i["arm"] == arm], ticks) for arm in arms}
    holds = {arm: _mask([(i["start"], i["end"]) for i in intervals if i["arm"] == arm
                         and Role(i["role"]).is_hold], ticks) for arm in arms}
    looked = _mask(scans, ticks)
    for layer in report["layers_s"]:
        spans = [(i["start"], i["end"]) for i in intervals if i["part"] and layer_of[label[i["part"]]] == layer]
        span = _mask([(min(s for s, _ in spans), max(e for _, e in spans))], ticks)
        for arm in arms:
            use = report["time_use_s"][layer][arm]
            free = span & ~busy[arm] & ~looked
            others = np.logical_or.reduce([busy[o] for o in arms if o != arm])
            assert use[HOLDING] == pytest.approx((span & holds[arm]).sum() * TICK, abs=0.05), (layer, arm)
            assert use[WAITING] + use[IDLE] == pytest.approx(free.sum() * TICK, abs=0.05), (layer, arm)
            assert use[WAITING] == pytest.approx((free & others).sum() * TICK, abs=0.05), (layer, arm)
        working = np.logical_and.reduce([busy[arm] & ~holds[arm] for arm in arms])  # each in an action, none a hold
        assert report["together_s"][layer] == pytest.approx((span & working).sum() * TICK, abs=0.05), layer


def _run(folder: Path, config: dict[str, Any]) -> dict[str, Any]:
    run_in_folder(config, folder, Progress(echo=lambda line: None))
    return json.loads((folder / "report.json").read_text())


def test_a_kinematic_teardowns_layers_add_up_per_arm(tmp_path: Path) -> None:
    report = _run(tmp_path / "run", new_config("hdd_3_5", "seagate", 7, "paper_testbed", "kinematic", []))
    arms = ["tooling", "manipulation"]
    _adds_up(report, arms)
    _matches_the_record(tmp_path / "run", report, arms)
    use = report["time_use_s"]
    assert all(use[layer]["tooling"][ROTATION] > 0 and use[layer]["tooling"][ALIGNMENT] > 0 for layer in use)
    assert use["L2"]["manipulation"][HOLDING] > 0  # the actuator's screws turn while the drive is held
    assert all(use[layer][arm][UNTIMED] == 0 for layer in use for arm in arms)  # the executor timed every step
    record = read_journal(tmp_path / "run" / JOURNAL_NAME)
    assert len(record.scans) == report["scans"] and record.steps
    assert report["scan_s"] == pytest.approx(sum(end - start for start, end in record.scans), abs=0.01)
    assert report["align_frames"] == {}  # the kinematic executor times an alignment, it takes no frames
    table = summary_table(report, True)
    assert "where the time went (min, simulated; each row adds up to its layer's time)" in table
    assert f"scans           {report['scans']}, {report['scan_s']:.1f} s" in table
    assert "L2 manipulation" in table and "rotate" in table


@pytest.mark.slow
def test_the_readme_sim_teardowns_layers_add_up_and_its_gantt_shows_scans_and_waits(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    report = _run(folder, new_config("hdd_3_5", "seagate", 7, "paper_testbed", "sim", []))
    assert report["config"]["scanner"] == "detector" and report["result"] == "complete"
    arms = ["tooling", "manipulation"]
    _adds_up(report, arms)
    _matches_the_record(folder, report, arms)
    use = report["time_use_s"]
    # the look before the first layer's first action lies outside every layer; the looks after a
    # reveal fall inside the layer they reveal parts of, the camera's arm moving through its views
    assert use["L1"]["tooling"][SCANNING] == 0
    assert all(use[layer][arm][SCANNING] > 0 for layer in ("L2", "L3") for arm in arms)
    assert sum(use[layer]["manipulation"][WAITING] for layer in use) > 0
    assert all(use[layer][arm][UNTIMED] == 0 for layer in use for arm in arms)
    record = read_journal(folder / JOURNAL_NAME)
    assert report["scan_s"] == pytest.approx(sum(end - start for start, end in record.scans), abs=0.01)
    assert report["scan_s"] > 0  # the camera's arm moves through its views on the world's clock
    # every screw out took its frames, one where the first measured offset was near enough to trust
    frames = report["align_frames"]
    screws = {p for p in report["removed"] if "screw" in p}
    assert set(frames) == screws and min(frames.values()) == 1
    assert f"align frames    {sum(frames.values())} for {len(screws)} screws" in summary_table(report, True)
    pixels = matplotlib.image.imread(folder / "gantt.png")[..., :3]
    for kind in (SCANNING, WAITING):
        colour = np.array([int(BETWEEN_COLOURS[kind][i:i + 2], 16) / 255 for i in (1, 3, 5)])
        assert (np.abs(pixels - colour).max(axis=-1) < 0.02).sum() > 50, kind
