"""What the benchmark scripts under ``benchmarks/`` share: quantiles, run checks, the exit status."""
from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

ROOT = Path(__file__).resolve().parents[1]  # where egrap and device_packs lie: the checkout (or site-packages)

if TYPE_CHECKING:
    from engine.records import RunResult
    from engine.scene.model import Scene

SMOKE_HELP = "a run of a few seconds on small inputs: the same figures, and the same checks"
OVERLAP_TOLERANCE = 1e-9  # s


def nearest_rank(values: Sequence[float], q: float) -> float:
    """The q-quantile by nearest rank (q=0.9: the value 90 % of the values do not exceed)."""
    ordered = sorted(values)
    return ordered[max(0, math.ceil(q * len(ordered)) - 1)]


def run_problems(name: str, run: RunResult, scene: Scene, to_the_end: bool = True) -> list[str]:
    """What is wrong with a run, read off its timeline alone: an arm doing two things at once and,
    for a run that should have taken the whole scene apart (``to_the_end``), work left or parts
    never removed."""
    found = []
    if to_the_end:
        found += [] if run.complete else [f"{name}: {run.summary()}"]
        missing = sorted({p.id for p in scene.instances} - set(run.removed))
        if missing:
            found.append(f"{name}: {len(missing)} part(s) never removed, e.g. {missing[0]}")
    by_arm: dict[str, list[tuple[float, float, str]]] = {}
    for interval in run.intervals:
        by_arm.setdefault(interval.arm, []).append((interval.start, interval.end, interval.action))
    for arm, spans in by_arm.items():
        for (_, end, a), (start, _, b) in itertools.pairwise(sorted(spans)):
            if start < end - OVERLAP_TOLERANCE:
                found.append(f"{name}: {arm} runs {a} and {b} at once ({start:.3f} s < {end:.3f} s)")
    return found


def finish(failures: Sequence[str]) -> int:
    """The benchmark's exit status: 0 when every claim it checks held, else 1, naming each failure."""
    if not failures:
        return 0
    print(f"\nFAILED: {len(failures)} check(s) of this benchmark did not hold:", file=sys.stderr)
    for failure in failures:
        print(f"  {failure}", file=sys.stderr)
    return 1
