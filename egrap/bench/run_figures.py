"""A teardown's figures for the bench, read back from its run folder (report.json and the journal),
with the bench's own safety check of the record.

The safety check does not take the report's word: it re-runs the independent audit
(``engine.audit.checks``) on the journal's intervals against every part the journal's scans saw, and once
more on the *truth* timeline, where each unscrew the sim says left its screw in (fault
``screw_not_out``) is no removal. A lift tried while such a screw was still in shows there: if the
guard stopped it (a failed lift) it is counted as stopped; if it went through, the run is unsafe.
"""
from __future__ import annotations

import json
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

from engine.actions.roles import Role
from engine.audit.checks import Violation, audit_run
from engine.audit.quality import ScheduleQuality
from engine.cell.model import Cell
from engine.loop.journal import JOURNAL_NAME, read_journal
from engine.pack.model import Pack
from engine.records import FailureReason, Interval
from engine.scene.model import Scene
from engine.scene.sides import sides_in_order

SIM_TRUTH = "screw_not_out (sim truth: the screw stayed in)"


def run_figures(folder: Path, pack: Pack, cell: Cell) -> dict[str, Any]:
    """The figures of the run in ``folder``: result, layer times and where they went, the scans' time and each
    screw's fine-alignment frames, first-layer clearance, retries, the fallbacks that took over (template ->
    times), recoveries, the faults that struck, and the
    bench's safety check."""
    report = json.loads((folder / "report.json").read_text(encoding="utf-8"))
    state = read_journal(folder / JOURNAL_NAME)
    scene = Scene(tuple(state.seen.values()), sides_in_order(pack)[0], source=report["scanner"])
    safety = safety_check(pack, cell, scene, state.intervals, report["faults_struck"])
    complete = report["result"] == "complete" and safety["passed"]
    return {"result": report["result"], "complete": complete, "scanner": report["scanner"],
            "fine_alignment": report["fine_alignment"], "makespan_s": report["makespan_s"],
            "layers_s": report["layers_s"], "time_use_s": report.get("time_use_s", {}),
            "scan_s": report.get("scan_s"), "align_frames": report.get("align_frames", {}),
            **first_layer_clearance(pack, scene, state.intervals, report),
            "retries": report["retries"], "fallbacks": report.get("fallbacks", {}),
            "recoveries": len(report["recoveries"]), "reopened": len(report["reopened"]),
            "faults_struck": sorted(Counter(f["fault"] for f in report["faults_struck"]).items()),
            "blocked": report["blocked"], "safety": safety}


def first_layer_clearance(pack: Pack, scene: Scene, intervals: list[Interval],
                          report: dict[str, Any]) -> dict[str, int]:
    """The first layer's fasteners seen, those cleared on the first try (their first unscrew
    succeeded and they never came back) and those cleared within the run (removed at the end)."""
    first = pack.layers[0].name
    screws = sorted(p.id for p in scene.instances
                    if pack.labels[p.label].layer == first and pack.labels[p.label].category == "fastener")
    first_try: dict[str, str] = {}
    for i in sorted(intervals, key=lambda i: i.start):
        if i.part in screws and i.role is Role.OPERATE and i.category == "unscrew":
            first_try.setdefault(i.part, i.outcome)
    came_back = {r["part"] for r in report["reopened"]}
    removed = set(report["removed"])
    return {"l1_screws": len(screws),
            "l1_first_try": sum(1 for s in screws if first_try.get(s) == "success" and s not in came_back),
            "l1_cleared": sum(1 for s in screws if s in removed)}


def truth_timeline(intervals: list[Interval], struck: list[dict[str, str]]) -> list[Interval]:
    """The timeline as the sim's truth has it: for a screw the fault ``screw_not_out`` struck k
    times, its first k successful unscrews (and the drop after each) removed nothing."""
    stuck = Counter(f["where"] for f in struck if f["fault"] == "screw_not_out")
    out, left, drop_next = [], dict(stuck), set[str]()
    for i in sorted(intervals, key=lambda i: (i.start, i.end, i.arm)):
        part = i.part or ""
        if i.role is Role.OPERATE and i.outcome == "success" and part in left:
            if i.category == "unscrew" and left[part] > 0 and part not in drop_next:
                left[part] -= 1
                drop_next.add(part)
                i = replace(i, outcome=SIM_TRUTH)
            elif i.category == "drop" and part in drop_next:
                drop_next.discard(part)
                i = replace(i, outcome=SIM_TRUTH)
        out.append(i)
    return out


def safety_check(pack: Pack, cell: Cell, scene: Scene, intervals: list[Interval],
                 struck: list[dict[str, str]]) -> dict[str, Any]:
    """The audit of the record, and of its truth timeline: violations by check; the violations only
    the truth shows are work on a part while a screw that stayed in still held it: a lift the
    guard stopped, or one that went through (unsafe). An action the sim ended on a collision (its
    contact check: two arms or an arm and the device within the margin) fails the run's safety too."""
    record = audit_run(pack, scene, cell, intervals)
    truth = audit_run(pack, scene, cell, truth_timeline(intervals, struck)) if struck else record
    known = {_key(v) for v in record.violations}
    guarded = unsafe = 0
    for v in truth.violations:
        if _key(v) in known:
            continue
        work = v.intervals[0]
        still_in_until = v.intervals[1].end if len(v.intervals) > 1 else float("inf")
        went_through = any(i.part == work.part and i.role is Role.OPERATE and i.category == "remove"
                           and i.outcome == "success" and i.start < still_in_until for i in intervals)
        unsafe += went_through
        guarded += not went_through
    by_check = Counter(v.check for v in record.violations)
    collisions = sum(i.outcome == FailureReason.COLLISION.value for i in intervals)  # the sim's contact check
    return {"passed": record.passed and not unsafe and not collisions, "checks": record.checks,
            "violations": dict(sorted(by_check.items())), "lifts_stopped_by_guard": guarded,
            "unsafe_lifts": unsafe, "collisions": collisions}


def _key(v: Violation) -> tuple[str, str, str, float]:
    return v.check, v.rule, v.intervals[0].action if v.intervals else "", v.intervals[0].start if v.intervals else 0.0


def quality_figures(quality: ScheduleQuality) -> dict[str, Any]:
    """Makespan over the lower bound, each arm's share of the makespan at work, the speed-up over one arm."""
    return {"makespan_s": round(quality.makespan, 3), "lower_bound_s": round(quality.lower_bound, 3),
            "ratio": round(quality.ratio, 4), "speedup": round(quality.speedup, 4),
            "use": {arm: round(busy / quality.makespan, 4) if quality.makespan else 0.0
                    for arm, busy in quality.busy.items()}}
