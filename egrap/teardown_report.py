"""What a teardown leaves in its run folder besides the journal: the report, the per-layer part
graphs (DOT; the PNGs are drawn by egrap.graph_png), the parts seen as each layer began
(``LayerStarts``) and the summary table. Every figure here is simulated when the executor is."""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from engine.actions.roles import Role
from engine.audit.checks import unseen_parts
from engine.audit.fallbacks import fallbacks_used
from engine.audit.time_use import KINDS, Stretch, arm_time, together, totals
from engine.graph.edge import Edge
from engine.loop.journal import JournalState, part_from_record, part_record, steps_key
from engine.loop.teardown import TeardownResult
from engine.loop.verdict import DeviceTruth, PartLeft, Verdict
from engine.pack.model import Pack
from engine.protocols.scanner import RunListener
from engine.records import Interval
from engine.scene.model import PartInstance

# the verdict of a run that stopped before its end: nothing asked whether the device was emptied
NOT_JUDGED = Verdict("not judged: the run stopped before its end",
                     ("the run did not end (interrupted or killed): nothing asked whether the device is empty",))


def layer_spans(pack: Pack, intervals: Iterable[Interval],
                seen: Mapping[str, PartInstance]) -> dict[str, tuple[float, float]]:
    """From the first start to the last end of the work on each layer's parts, in the pack's layer
    order (a turn of the device belongs to no layer)."""
    spans: dict[str, list[float]] = {}
    for i in intervals:
        part = seen.get(i.part or "")
        if part is None or i.role is Role.REORIENT:
            continue
        span = spans.setdefault(pack.labels[part.label].layer, [i.start, i.end])
        span[0], span[1] = min(span[0], i.start), max(span[1], i.end)
    order = [layer.name for layer in pack.layers]
    return {name: (spans[name][0], spans[name][1]) for name in order if name in spans}


def layer_times(pack: Pack, intervals: Iterable[Interval], seen: Mapping[str, PartInstance]) -> dict[str, float]:
    """Seconds of each layer's span (``layer_spans``), in the pack's layer order."""
    return {name: end - start for name, (start, end) in layer_spans(pack, intervals, seen).items()}


TimeUse = dict[str, dict[str, dict[str, float]]]  # layer -> arm -> kind -> seconds


def layer_time_use(pack: Pack, arms: Sequence[str], intervals: Sequence[Interval],
                   seen: Mapping[str, PartInstance], record: JournalState | None) -> TimeUse:
    """Where each layer's time goes, per arm: seconds of each kind of ``engine.audit.time_use``
    over the layer's span (they add up to the layer's time for every arm), from the run's
    ``intervals`` and the step times and scans its journal ``record`` keeps (None: neither known)."""
    stretches = run_stretches(arms, intervals, record)
    return {layer: {arm: {kind: round(s, 3) for kind, s in totals(stretches[arm], start, end).items()}
                    for arm in arms}
            for layer, (start, end) in layer_spans(pack, intervals, seen).items()}


def layer_together(pack: Pack, arms: Sequence[str], intervals: Sequence[Interval],
                   seen: Mapping[str, PartInstance], record: JournalState | None) -> dict[str, float]:
    """Seconds of each layer's span in which both (every) arms were at work at once
    (``engine.audit.time_use.together``)."""
    stretches = run_stretches(arms, intervals, record)
    return {layer: round(together(stretches, start, end), 3)
            for layer, (start, end) in layer_spans(pack, intervals, seen).items()}


def run_stretches(arms: Sequence[str], intervals: Sequence[Interval],
                  record: JournalState | None) -> dict[str, list[Stretch]]:
    """Each arm's time as ``engine.audit.time_use`` stretches, from the run's ``intervals`` and the
    step times and scans its journal ``record`` keeps (None: neither known)."""
    steps = {i: record.steps[steps_key(i)] for i in intervals if record and steps_key(i) in record.steps}
    return arm_time(intervals, arms, steps, record.scans if record else ())


def scan_seconds(record: JournalState | None) -> float:
    """Seconds the run's scans held the cell, every session's (0: no record)."""
    return sum(end - start for start, end in record.scans) if record else 0.0


def align_frames(intervals: Iterable[Interval], record: JournalState | None) -> dict[str, int]:
    """Micro-camera frames each part's fine alignment took, over all its tries (the parts whose
    actions aligned, in the order their first alignment ended; none without a record)."""
    frames: dict[str, int] = {}
    for interval in sorted(intervals, key=lambda i: i.end):
        taken = record.align_frames.get(steps_key(interval), 0) if record else 0
        if taken and interval.part is not None:
            frames[interval.part] = frames.get(interval.part, 0) + taken
    return frames


def summary(pack: Pack, arms: Sequence[str], result: TeardownResult, struck: Iterable[tuple[str, str]] = (),
            record: JournalState | None = None) -> dict[str, Any]:
    """The report's figures of ``result`` (a teardown by ``pack`` on a cell with ``arms``): the
    result and verdict, times (where each layer's time goes from the journal ``record``), counts,
    recoveries, the fallbacks that took over (template -> times), the audit and the faults that ``struck``."""
    seen = {p.id: p for p in result.seen.instances}
    fasteners = {p for p, part in seen.items() if pack.labels[part.label].category == "fastener"}
    run = result.run
    return {
        "result": "complete" if result.complete else ("audit failed" if not result.audit.passed else "incomplete"),
        "verdict": verdict_report(result.verdict, result.seen.instances),
        "makespan_s": round(result.makespan, 3),
        "layers_s": {k: round(v, 3) for k, v in layer_times(pack, result.intervals, seen).items()},
        "time_use_s": layer_time_use(pack, arms, result.intervals, seen, record),
        "together_s": layer_together(pack, arms, result.intervals, seen, record),
        "parts_seen": len(seen),
        "parts_removed": len(result.removed),
        "screws_cleared": f"{len(fasteners & set(result.removed))} of {len(fasteners)} seen",
        "retries": sum(1 for i in result.intervals if i.attempt > 0 and i.role is Role.OPERATE),
        "fallbacks": fallbacks_used(pack, {p: part.label for p, part in seen.items()}, result.intervals),
        "failed_actions": sum(1 for i in result.intervals if i.outcome != "success"),
        "recoveries": [{"part": p, "how": how} for p, how in run.recoveries],
        "reopened": [{"part": p, "why": why} for p, why in run.reopened],
        "vanished": list(run.vanished),
        "blocked": dict(run.blocked),
        "waiting": dict(run.waiting),
        "stopped": result.stopped,
        "arms_parked": list(result.parked),
        "audit": result.audit.summary(),
        "audit_violations": [violation.format() for violation in result.audit.violations],
        "scans": run.scans,
        "scan_s": round(scan_seconds(record), 3),
        "align_frames": align_frames(result.intervals, record),
        "faults_struck": [{"fault": f, "where": w} for f, w in struck],
        **({"time_windows": [wait.as_dict() for wait in result.audit.windows]} if result.audit.windows else {}),
    }


def verdict_report(verdict: Verdict, seen: Sequence[PartInstance] = ()) -> dict[str, Any]:
    """The verdict as the report keeps it: whose account it is (the simulator's ground truth, or
    the pack's expected counts where there is no truth), the parts the world still holds, why the
    device is not empty, and the world's parts no part ``seen`` stood for (``unseen``, where there
    are any: what the audit checked as present besides the parts seen)."""
    truth = verdict.truth
    unseen = unseen_parts(seen, truth.instances) if truth is not None else []
    return {"source": verdict.source, "passed": verdict.passed, "failures": list(verdict.failures),
            **({"device_parts": truth.parts,
                "parts_left": [{"part": p.part, "label": p.label, "where": p.where} for p in truth.left]}
               if truth is not None else {}),
            **({"unseen": [part_record(p) for p in unseen]} if unseen else {})}


def verdict_from_report(data: Mapping[str, Any]) -> Verdict:
    """The verdict ``verdict_report`` wrote, read back (a journal's ``end`` record keeps it); its
    truth's instances are the unseen parts it kept (the audit's truth, less what was seen)."""
    truth = None
    if "parts_left" in data:
        left = tuple(PartLeft(p["part"], p["label"], p["where"]) for p in data["parts_left"])
        unseen = tuple(part_from_record(p) for p in data.get("unseen", ()))
        truth = DeviceTruth(data["source"], int(data["device_parts"]), left, unseen)
    return Verdict(data["source"], tuple(data["failures"]), truth)


def summary_table(data: Mapping[str, Any], simulated: bool) -> str:
    """The table printed at the end of a run: time per layer, makespan, screws cleared, failed
    actions, retries (tries the retry policy made again), the fallbacks that took over (where any
    did), recoveries (failures a re-scan explained), re-opened parts (reported done, still seen),
    the audit, the parts the world still holds (the simulator's ground truth; the pack's expected
    counts where there is none) and the result; below it, why the run stopped (where it did), every
    violation the audit found and every reason the device is not empty."""
    kind = "simulated" if simulated else "measured"
    rows = [(f"layer {name}", f"{seconds / 60:.1f} min") for name, seconds in data["layers_s"].items()]
    rows += _together_row(data["layers_s"], data.get("together_s", {}))
    rows += [("makespan", f"{data['makespan_s'] / 60:.1f} min"), ("screws cleared", data["screws_cleared"]),
             ("failed actions", str(data["failed_actions"])), ("retries", str(data["retries"])),
             *_fallbacks_row(data.get("fallbacks", {})),
             ("recoveries", str(len(data["recoveries"]))), ("re-opened", str(len(data["reopened"]))),
             *_scan_rows(data),
             ("audit", data["audit"]), *_windows_row(data.get("time_windows", [])), _left_row(data["verdict"]),
             ("result", data["result"])]
    width = max(len(k) for k, _ in rows)
    lines = [f"teardown summary ({kind})", "-" * (width + 30)]
    lines += [f"{k:<{width}}  {v}" for k, v in rows]
    if data.get("stopped"):
        lines += ["", f"the run stopped: {data['stopped']}"]
    lines += time_use_table(data.get("time_use_s", {}), kind)
    violations = data.get("audit_violations", [])
    if violations:
        lines += ["", "the audit found:", *(f"- {v}" for v in violations)]
    verdict = data["verdict"]
    if verdict["failures"] and verdict["source"] != NOT_JUDGED.source:
        lines += ["", f"the device is not empty ({verdict['source']}):", *(f"- {f}" for f in verdict["failures"])]
    return "\n".join(lines)


def _together_row(layers: Mapping[str, float], together_s: Mapping[str, float]) -> list[tuple[str, str]]:
    """The summary's row for the time both arms were at work at once, per layer (share of its span)."""
    shares = [f"{layer} {together_s[layer]:.0f} s ({100 * together_s[layer] / span:.1f} %)"
              for layer, span in layers.items() if layer in together_s and span > 0]
    return [("both at work", ", ".join(shares))] if shares else []


def _fallbacks_row(used: Mapping[str, int]) -> list[tuple[str, str]]:
    """The summary's row for the fallbacks that took over (none where none did): each template, how often."""
    return [("fallbacks", ", ".join(f"{template} x{times}" for template, times in used.items()))] if used else []


def _scan_rows(data: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The summary's rows for the scans (their count and the time they held the cell) and the fine
    alignment's frames (their total and per part aligned), where the report has them."""
    rows = [("scans", f"{data['scans']}, {data['scan_s']:.1f} s")] if "scan_s" in data else []
    frames = data.get("align_frames") or {}
    if frames:
        total = sum(frames.values())
        rows.append(("align frames", f"{total} for {len(frames)} screws ({total / len(frames):.2f} a screw)"))
    return rows


def _windows_row(windows: list[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """The summary's row for the pack's time windows (none without windows): how many were kept and
    the longest wait inside one."""
    if not windows:
        return []
    kept, longest = sum(1 for w in windows if w["kept"]), max(w["waited_s"] for w in windows)
    return [("time windows", f"{kept} of {len(windows)} kept, longest wait {longest:.1f} s")]


def time_use_table(time_use: Mapping[str, Mapping[str, Mapping[str, float]]], kind: str) -> list[str]:
    """Where each layer's time went per arm, in minutes: a column per kind that any row spent
    time on (none: no lines)."""
    rows = [(f"{layer} {arm}", kinds) for layer, arms in time_use.items() for arm, kinds in arms.items()]
    columns = [k for k in KINDS if any(kinds.get(k, 0.0) > 0 for _, kinds in rows)]
    if not rows or not columns:
        return []
    width = max(len(name) for name, _ in rows)
    heads = [COLUMN_NAMES[k] for k in columns]
    lines = ["", f"where the time went (min, {kind}; each row adds up to its layer's time)",
             f"{'':<{width}}  " + "  ".join(f"{h:>7}" for h in heads)]
    lines += [f"{name:<{width}}  " + "  ".join(f"{kinds.get(k, 0.0) / 60:>7.2f}" for k in columns)
              for name, kinds in rows]
    return lines


COLUMN_NAMES = {"scanning": "scan", "fine_alignment": "align", "rotation": "rotate", "carrying": "carry",
                "engaging": "engage", "tool_changes": "tools", "holding": "hold", "waiting": "wait",
                "idle": "idle", "untimed": "untimed"}


def _left_row(verdict: Mapping[str, Any]) -> tuple[str, str]:
    """The table's row for the verdict: the parts the world still holds, or the expected counts."""
    if verdict["source"] == NOT_JUDGED.source:
        return ("parts left", "not judged: the run did not end")
    if "parts_left" in verdict:
        left = len(verdict["parts_left"])
        return ("parts left", f"{left} of {verdict['device_parts']} (the simulator's ground truth)")
    return ("parts left", f"no ground truth; the pack's expected counts {'met' if verdict['passed'] else 'short'}")


def layer_dot(pack: Pack, layer: str, parts: Iterable[PartInstance], edges: Iterable[Edge],
              removed: set[str]) -> str:
    """The part graph of one layer as Graphviz DOT: its parts (removed ones filled) and the edges
    among them and into them, each labelled with its rules."""
    mine = sorted((p for p in parts if pack.labels[p.label].layer == layer), key=lambda p: p.id)
    ids = {p.id for p in mine}
    lines = [f'digraph "{layer}" {{', "  rankdir=LR;", "  node [shape=box, fontsize=10];"]
    for part in mine:
        fill = ', style=filled, fillcolor="#d9ead3"' if part.id in removed else ""
        lines.append(f'  "{part.id}" [label="{part.id}\\n{part.label}"{fill}];')
    for edge in edges:
        if edge.target in ids:
            lines.append(f'  "{edge.source}" -> "{edge.target}" [label="{", ".join(edge.rules)}", fontsize=8];')
    lines.append("}")
    return "\n".join(lines) + "\n"


class LayerStarts(RunListener):
    """For each layer that begins in this session (its first part seen), the parts seen by that
    moment and those removed by then. Layers begun in an earlier session are left out."""

    def __init__(self, pack: Pack, seen_before: Sequence[PartInstance] = (), removed_before: Iterable[str] = ()):
        self.pack = pack
        self.known = {p.id: p for p in seen_before}
        self.removed_ids = set(removed_before)
        self.begun = {pack.labels[p.label].layer for p in seen_before}
        self.starts: dict[str, tuple[tuple[PartInstance, ...], frozenset[str]]] = {}

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        self.known.update((p.id, p) for p in parts)
        for layer in dict.fromkeys(self.pack.labels[p.label].layer for p in parts):
            if layer not in self.begun:
                self.begun.add(layer)
                self.starts[layer] = (tuple(self.known.values()), frozenset(self.removed_ids))

    def removed(self, part_id: str, at: float) -> None:
        self.removed_ids.add(part_id)

    def reopened(self, part_id: str, why: str, at: float) -> None:
        self.removed_ids.discard(part_id)

    def vanished(self, part_id: str, at: float) -> None:
        self.known.pop(part_id, None)
