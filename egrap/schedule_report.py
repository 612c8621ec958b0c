"""A scheduled run for people: the quality table, what stopped it, where the files went."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from engine.audit.quality import ScheduleQuality
from engine.records import RunResult


def schedule_as_dict(result: RunResult, quality: ScheduleQuality, meta: Mapping[str, Any]) -> dict[str, Any]:
    """The quality figures and the outcome, for ``--json`` (every interval is in timeline.json)."""
    return {**meta, "makespan_s": quality.makespan, "busy_s": dict(quality.busy), "idle_s": dict(quality.idle),
            "critical_path_s": quality.critical_path, "arm_load_bound_s": quality.max_arm_load,
            "lower_bound_s": quality.lower_bound, "ratio_to_bound": quality.ratio,
            "single_arm_s": quality.serial, "speedup": quality.speedup,
            "failed_tries": sum(i.outcome != "success" for i in result.intervals)}


def schedule_as_text(result: RunResult, quality: ScheduleQuality, executor: str, cell: str,
                     order: Mapping[str, Any] | None = None) -> str:
    """The quality table, the order followed (``meta["order"]``: a rollout plan, or None) and the outcome."""
    label = "simulated" if result.simulated else "measured"
    lines = ["", f"Schedule ({label} by the '{executor}' executor on cell '{cell}'):"]
    width = max(len(name) for name, _ in quality.rows())
    lines += [f"  {name:<{width}}  {value}" for name, value in quality.rows()]
    if order is not None and "skipped" in order:
        lines.append(f"  {'order':<{width}}  not planned: {order['skipped']}")
    elif order is not None:
        rollouts = f"{order['rollouts']} rollout{'' if order['rollouts'] == 1 else 's'}"
        lines.append(f"  {'order':<{width}}  planned by {rollouts} (a beam of {order['beam']}) on the motion model in "
                     f"{order['seconds']:.1f} s (there, simulated: {order['model_unplanned_s']:.1f} s unplanned, "
                     f"{order['model_planned_s']:.1f} s planned)")
    failures = [i for i in result.intervals if i.outcome != "success"]
    if failures:
        shown = ", ".join(f"{i.action} ({i.outcome})" for i in failures[:8])
        lines.append(f"  {'failed tries':<{width}}  {len(failures)}: {shown}{' ...' if len(failures) > 8 else ''}")
    lines.append(f"  {'outcome':<{width}}  " + result.summary().replace("\n", "\n  "))
    return "\n".join(lines)
