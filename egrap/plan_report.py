"""A plan for people (text), for tools (JSON) and for Graphviz (DOT)."""
from __future__ import annotations

from typing import Any

from engine.order.planner import Plan, label_counts
from engine.pack.model import Pack


def _xyz(v: Any) -> str:
    return "(" + ", ".join(f"{c:+.4f}" for c in v) + ")" if v is not None else "(no pose)"


def _found(plan: Plan, pack: Pack) -> list[str]:
    """"6 of 7 screw found" for every label that declares how many a full device has."""
    lines = []
    for label, (found, expected) in label_counts(pack, plan.instances).items():
        note = "" if expected.low <= found <= expected.high else (
            " (fewer than a full device has: look again before what they hold is lifted)" if found < expected.low
            else " (more than expected)")
        lines.append(f"  {found} of {expected.format()} {label} found{note}")
    return lines


def plan_as_dict(plan: Plan, pack: Pack) -> dict[str, Any]:
    return {
        "pack": plan.pack,
        "nodes": [{"id": p.id, "label": p.label, "layer": pack.labels[p.label].layer,
                   "side": pack.side_of(p.label), "position": list(p.position),
                   "confidence": p.confidence} for p in plan.instances],
        "edges": [{"from": e.source, "to": e.target, "rules": list(e.rules)} for e in plan.edges],
        "ready": list(plan.initial_ready),
        "order": plan.order,
        "steps": [{"kind": s.kind, "part": s.part, "label": s.label, "side": s.side,
                   "actions": [a.as_dict() for a in s.actions]} for s in plan.steps],
        "unfinished": dict(plan.unfinished),
        "counts": {label: {"found": found, "expected": expected.high} | ({"at_least": expected.low}
                                                                        if expected.low != expected.high else {})
                   for label, (found, expected) in label_counts(pack, plan.instances).items()},
        "missing_bins": dict(plan.missing_bins),
    }


def plan_as_text(plan: Plan, pack: Pack) -> str:
    lines = [f"Plan for pack '{plan.pack}': {len(plan.instances)} parts, {len(plan.edges)} edges", "", "Nodes:"]
    for p in plan.instances:
        lines.append(f"  {p.id:<24} {p.label:<22} {pack.labels[p.label].layer:<4} {_xyz(p.position)}")
    counts = _found(plan, pack)
    if counts:
        lines += ["", "Found:", *counts]
    lines += ["", "Edges (first -> then, rule):"]
    lines += [f"  {e.source} -> {e.target}  [{', '.join(e.rules)}]" for e in plan.edges]
    lines += ["", "Ready now: " + ", ".join(plan.initial_ready), "", "Order:"]
    for i, step in enumerate(plan.steps, 1):
        what = f"{step.part} ({step.label})" if step.part else f"turn the device over ({step.name})"
        templates = " -> ".join(a.template for a in step.actions)
        lines.append(f"  {i:>3}. {what:<40} {templates}")
    lines += ["", "Actions:"]
    for step in plan.steps:
        for action in step.actions:
            hold = f", hold by {action.hold.capability} at {_xyz(action.hold.pose)}" if action.hold else ""
            lines.append(f"  {action.id}  [{action.capability}{hold}; tries {action.retry.tries}]")
            for s in action.steps:
                params = ", ".join(f"{k}={v}" for k, v in s.params.items() if k != "offset")
                where = _xyz(s.pose) if s.pose or s.bin or s.tool else ""
                if s.pose is None and s.bin in plan.missing_bins:
                    where = f"(bin '{s.bin}': no pose in the cell)"
                lines.append(f"      {s.primitive:<9} {where:<32} {params}")
    if plan.missing_bins:
        lines += ["", "Bins without a pose (egrap validate PACK --cell CELL says the same):"]
        lines += [f"  {why}" for why in plan.missing_bins.values()]
    if plan.unfinished:
        lines += ["", "Not planned:"]
        lines += [f"  {p}: {why}" for p, why in plan.unfinished.items()]
    return "\n".join(lines)


def plan_as_dot(plan: Plan, pack: Pack) -> str:
    """The part graph with the order as node numbers; edges labelled with their rules."""
    position = {name: i for i, name in enumerate(plan.order, 1)}
    out = ["digraph part_graph {", "  rankdir=LR;", '  node [shape=box, style=rounded, fontname="Helvetica"];']
    for p in plan.instances:
        layer = pack.labels[p.label].layer
        out.append(f'  "{p.id}" [label="{position.get(p.id, "-")}. {p.id}\\n{p.label} ({layer})"];')
    for e in plan.edges:
        style = "dashed" if all(pack.rule(r).kind == "access" for r in e.rules) else "solid"
        out.append(f'  "{e.source}" -> "{e.target}" [label="{", ".join(e.rules)}", style={style}, fontsize=9];')
    out.append("}")
    return "\n".join(out) + "\n"
