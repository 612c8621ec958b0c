"""Wiring for a scheduled run: executor from the registry, the scheduler, its files and report."""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from engine.audit.checks import audit_run
from engine.audit.quality import ScheduleQuality, measure_quality
from engine.cell.loader import check_pack_against_cell
from engine.cell.model import Cell
from engine.errors import EgrapError
from engine.loop.expectations import held_parts
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.records import RunResult, save_timeline
from engine.scene.model import Scene
from engine.scheduling.pilot import MAX_PARTS, MAX_ROLLOUTS, PlannedOrder, plan_order
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import KinematicExecutor
from executors.registry import ExecutorRegistry


@dataclass(frozen=True)
class ScheduledRun:
    run: RunResult
    quality: ScheduleQuality
    meta: Mapping[str, Any]


def rollout_order(pack: Pack, cell: Cell, scene: Scene, rollouts: int = MAX_ROLLOUTS,
                  progress: Callable[[int, int], None] | None = None) -> PlannedOrder | None:
    """The order to follow for ``scene``, searched by at most ``rollouts`` rollouts
    (``engine.scheduling.pilot``) on the kinematic executor's motion model, fault-free: the cell's
    nominal timing, whatever executor runs it (None for a scene over the pilot's part limit);
    ``progress(done, budget)`` after each."""
    def model() -> Executor:
        executor = KinematicExecutor()
        executor.setup(cell)
        return executor
    return plan_order(pack, cell, scene, model, max_rollouts=rollouts, progress=progress)


def schedule_scene(pack: Pack, cell: Cell, scene: Scene, registry: ExecutorRegistry, executor: str,
                   options: Mapping[str, Any], rollouts: int = 0,
                   progress: Callable[[int, int], None] | None = None) -> ScheduledRun:
    """Run ``scene`` on ``cell`` with the named executor (built from ``options``); the executor is
    shut down whatever happens. With ``rollouts`` (a budget; 0: none) the scheduler follows the
    order ``rollout_order`` plans first, telling ``progress``. A part that parts the pack expects
    and the scene lacks would hold (``engine.loop.expectations.held_parts``, the pack's default
    counts) is never started: the run ends incomplete with it blocked and why, as a teardown's
    does once its re-scans find nothing more. The run is audited on its own
    (engine/audit/checks.py): a violation raises SafetyViolation."""
    misfits = check_pack_against_cell(pack, cell)
    if misfits:
        raise EgrapError(f"pack '{pack.name}' does not fit cell '{cell.name}':\n  "
                         + "\n  ".join(message for _, message in misfits))
    backend = registry.get(executor).from_options(options)
    planning = time.perf_counter()
    order = rollout_order(pack, cell, scene, rollouts, progress) if rollouts else None
    planning = time.perf_counter() - planning
    held = {part: f"{why}: not started (a schedule of a known scene has no scan to look for the rest)"
            for part, why in held_parts(pack, None, scene.instances).items()}
    with backend:
        backend.setup(cell)
        run = Scheduler(pack, cell, backend, order=order.ranks if order else None).run(scene, blocked=held)
    audit = audit_run(pack, scene, cell, run.intervals)
    audit.raise_if_failed()
    quality = measure_quality(run.intervals, run.edges, cell, run.moves)
    meta = {"pack": pack.name, "cell": cell.name, "scene": scene.source, "executor": executor,
            "simulated": run.simulated, "options": dict(options), "complete": run.complete,
            "blocked": dict(run.blocked), "waiting": dict(run.waiting),
            "audit": audit.summary(),
            **({"time_windows": [wait.as_dict() for wait in audit.windows]} if audit.windows else {}),
            "order": _order_meta(rollouts, order, planning)}
    return ScheduledRun(run, quality, meta)


def _order_meta(rollouts: int, order: PlannedOrder | None, seconds: float) -> dict[str, Any] | None:
    """What the report says of the order followed: none asked for (None), none made, or the plan."""
    if not rollouts:
        return None
    if order is None:
        return {"skipped": f"the scene has more than {MAX_PARTS} parts (each rollout runs it whole)"}
    return {"rollouts": order.rollouts, "budget": rollouts, "beam": order.width, "seconds": round(seconds, 3),
            "model_unplanned_s": round(order.unplanned, 3), "model_planned_s": round(order.planned, 3)}


def write_outputs(result: ScheduledRun, cell: Cell, timeline: Path | None, gantt: Path | None) -> list[Path]:
    """timeline.json and the Gantt PNG, where asked for; returns what was written."""
    written = []
    if timeline is not None:
        save_timeline(timeline, result.run.intervals, dict(result.meta))
        written.append(timeline)
    if gantt is not None:
        from egrap.gantt import draw_gantt  # matplotlib loads only when a chart is asked for

        kind = "simulated" if result.run.simulated else "measured"
        title = (f"{result.meta['pack']} on {cell.name}: {_scene_name(str(result.meta['scene']))}, "
                 f"makespan {result.quality.makespan:.1f} s ({kind})")
        draw_gantt(result.run.intervals, list(cell.arms), gantt, title)
        written.append(gantt)
    return written


def _scene_name(source: str) -> str:
    """A scene file's name, or the head of a description such as a sim's ground truth."""
    return Path(source).name if Path(source).is_file() else source.split(" (")[0]
