"""Decision time of the dual-arm scheduler: wall-clock seconds per scheduling decision.

``engine.scheduling.scheduler.Scheduler`` times every decision point it reaches (``dispatch``: an arm freed
up or a job finished) and returns the times as ``RunResult.decision_seconds``. This script
reports them (median, p99 by nearest rank, max, in milliseconds) for:

1. the four hdd_3_5 scenes (l1_lid, l2_internals, l3_bottom, full_teardown), following the order
   rollouts planned (``egrap.scheduling.rollout_order``, as ``egrap plan --schedule``), over the kinematic
   executor with its default settings (travel included), ``--repeats`` fresh runs each;
   target <= 1 ms per decision;
2. one large lid held by ``--screws`` lid screws (1,000 by default) on a grid, so that about
   1,000 unscrew actions are ready at once; the run goes until the lid is off, or stops after
   ``--limit`` decisions; target <= 10 ms per decision with 1,000 ready actions. The very first
   decision (everything ready) is also timed over ``--first-repeats`` fresh schedulers.

Besides the raw figures it shows them less the time spent inside them in the executor: the
scheduler gets durations by calling ``executor.execute`` synchronously while it decides, so that
time is part of ``decision_seconds``. It also counts decision points at which no arm was free.
The decisions are measured wall-clock times on this machine; the timelines they produce are
simulated. The targets are informational: a missed target is printed, never an error. What is
checked (exit status 1 if not): every run that goes to the end removes every part of its scene
with no work left, and no arm runs two intervals at once.

Run from the repository root::

    .venv/bin/python benchmarks/bench_decision_time.py
    .venv/bin/python benchmarks/bench_decision_time.py --repeats 5 --screws 1000 --limit 200
    .venv/bin/python benchmarks/bench_decision_time.py --smoke   # under a second: 1 run, 30 decisions
"""
from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish, nearest_rank, run_problems
from egrap.scheduling import rollout_order
from engine.actions.factory import Action
from engine.cell.loader import load_cell
from engine.cell.model import Arm, Cell
from engine.geometry import Vec3
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.decisions import Order
from engine.scheduling.scheduler import Scheduler
from engine.scheduling.state import RunState
from executors.kinematic.executor import KinematicExecutor, KinematicSettings

PACK = "hdd_3_5"
SCENES_DIR = ROOT / "device_packs" / PACK / "scenes"
HDD_SCENES = ("l1_lid", "l2_internals", "l3_bottom", "full_teardown")
START = (0.0, -0.25, 0.20)

TARGET_HDD_MS = 1.0
TARGET_1000_MS = 10.0
BUSY_READY = 900  # decisions with at least this many ready parts count as "about 1,000 ready"

# The large lid: screws on a square-ish grid at this pitch, the lid overhanging by LID_BORDER.
SCREW_PITCH = 0.012
SCREW_EXTENT = (0.006, 0.006)
LID_Z, SCREW_Z = 0.026, 0.027
LID_BORDER = 0.01


# -- instrumented runs -------------------------------------------------------------------------
class TimedKinematicExecutor(KinematicExecutor):
    """The kinematic executor, adding up the wall time spent starting actions (where it works
    out each whole outcome)."""

    def __init__(self, settings: KinematicSettings | None = None):
        super().__init__(settings)
        self.spent = 0.0

    def start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        started = time.perf_counter()
        try:
            super().start(arm, action, start_pose)
        finally:
            self.spent += time.perf_counter() - started


class InstrumentedScheduler(Scheduler):
    """The scheduler as it is, noting per decision (outside its timer) whether an arm was free,
    how many parts were ready and how long the executor ran inside it; stops after ``limit``."""

    executor: TimedKinematicExecutor

    def __init__(self, pack: Pack, cell: Cell, executor: TimedKinematicExecutor, limit: int | None = None,
                 order: Order | None = None):
        super().__init__(pack, cell, executor, order=order)
        self.limit = limit

    def reset(self, scene: Scene, **options: Any) -> RunState:
        state = super().reset(scene, **options)
        self.had_free: list[bool] = []
        self.ready_counts: list[int] = []
        self.executor_seconds: list[float] = []
        return state

    def dispatch(self) -> None:
        if self.state.stopped is not None:  # after the limit: no more decisions
            return
        self.had_free.append(bool(self.state.free_arms()))
        self.ready_counts.append(len(self.state.graph.ready))
        before = self.executor.spent
        super().dispatch()
        self.executor_seconds.append(self.executor.spent - before)
        if self.limit is not None and len(self.state.decision_seconds) >= self.limit:
            self.executor.stop_all("decision limit reached")  # the run ends after this decision


@dataclass(frozen=True)
class Decisions:
    """Every decision of one or more runs."""

    seconds: tuple[float, ...]
    had_free: tuple[bool, ...]
    ready: tuple[int, ...]
    executor: tuple[float, ...]

    @staticmethod
    def join(parts: Sequence[Decisions]) -> Decisions:
        """The decisions of several runs, one after the other."""
        return Decisions(*(tuple(v for d in parts for v in getattr(d, f.name)) for f in fields(Decisions)))

    def where(self, keep: Sequence[bool]) -> Decisions:
        """Only the decisions whose ``keep`` is true."""
        return Decisions(*(tuple(v for v, k in zip(getattr(self, f.name), keep, strict=True) if k)
                           for f in fields(self)))

    @property
    def net(self) -> tuple[float, ...]:
        """Decision times less the executor's time inside them."""
        return tuple(s - e for s, e in zip(self.seconds, self.executor, strict=True))


def run_once(pack: Pack, cell: Cell, scene: Scene, limit: int | None = None,
             order: Order | None = None) -> tuple[RunResult, Decisions]:
    """One fresh scheduler and executor (default kinematic settings) over ``scene``, following ``order``."""
    executor = TimedKinematicExecutor(KinematicSettings())
    executor.setup(cell)
    scheduler = InstrumentedScheduler(pack, cell, executor, limit, order)
    run = scheduler.run(scene)
    if len(run.decision_seconds) != len(scheduler.had_free):
        raise RuntimeError("the scheduler's decision count and the instrumentation disagree")
    return run, Decisions(run.decision_seconds, tuple(scheduler.had_free), tuple(scheduler.ready_counts),
                          tuple(scheduler.executor_seconds))


# -- scenes ------------------------------------------------------------------------------------
def lid_with_screws(count: int) -> Scene:
    """One lid whose footprint covers ``count`` lid screws on a grid: all of them ready at once."""
    columns = math.ceil(math.sqrt(count * 1.6))  # a lid about as wide as a drive is long
    rows = math.ceil(count / columns)
    width, height = (columns - 1) * SCREW_PITCH, (rows - 1) * SCREW_PITCH
    parts = [PartInstance.make("lid", "lid", (0.0, 0.0, LID_Z),
                               (width + 2 * LID_BORDER, height + 2 * LID_BORDER))]
    for k in range(count):
        x = -width / 2 + (k % columns) * SCREW_PITCH
        y = -height / 2 + (k // columns) * SCREW_PITCH
        parts.append(PartInstance.make(f"screw_{k + 1}", "screw", (x, y, SCREW_Z), SCREW_EXTENT))
    return Scene(tuple(parts), side="top", start=START, source=f"lid with {count} screws")


# -- report ------------------------------------------------------------------------------------
def stats_ms(values: Sequence[float]) -> str:
    if not values:
        return "(none)"
    ms = [v * 1000 for v in values]
    return (f"n={len(ms):<6} median {statistics.median(ms):8.4f}   p99 {nearest_rank(ms, 0.99):8.4f}   "
            f"max {max(ms):8.4f} ms")


def verdict(values: Sequence[float], target_ms: float) -> str:
    """Which of median / p99 / max are within the target."""
    if not values:
        return ""
    ms = [v * 1000 for v in values]
    figures = {"median": statistics.median(ms), "p99": nearest_rank(ms, 0.99), "max": max(ms)}
    return "  ".join(f"{k} {'met' if v <= target_ms else 'MISSED'}" for k, v in figures.items())


def _idle(d: Decisions) -> str:
    idle = len(d.had_free) - sum(d.had_free)
    return "every one with a free arm" if not idle else f"{idle} with no free arm"


def print_rows(label: str, d: Decisions, target_ms: float) -> None:
    """The decision times as the scheduler reports them, and less the executor's time in them."""
    print(f"  {label}")
    print(f"    decision_seconds       {stats_ms(d.seconds)}   [{verdict(d.seconds, target_ms)}]")
    print(f"    less executor.execute  {stats_ms(d.net)}")


def hdd_section(pack: Pack, cell: Cell, repeats: int) -> list[str]:
    """Decision times over the four HDD scenes; returns what is wrong with any of the runs."""
    print(f"1) hdd_3_5 scenes, kinematic executor with default settings (travel included), "
          f"{repeats} fresh run(s) each, following the order rollouts planned (as egrap plan --schedule); "
          f"target <= {TARGET_HDD_MS:g} ms per decision")
    everything = []
    failures: list[str] = []
    for name in HDD_SCENES:
        scene = load_scene(SCENES_DIR / f"{name}.yaml", pack)
        plan = rollout_order(pack, cell, scene)  # planned once, not timed: the decisions follow it
        order = plan.ranks if plan else None
        runs = [run_once(pack, cell, scene, order=order) for _ in range(repeats)]
        failures += [problem for run, _ in runs for problem in run_problems(name, run, scene)]
        joined = Decisions.join([d for _, d in runs])
        everything.append(joined)
        run, first = runs[0]
        print_rows(f"{name}: {len(first.seconds)} decision points per run ({_idle(first)}); "
                   f"makespan {run.makespan:.1f} s (simulated); first run's max {max(first.seconds) * 1000:.4f} ms",
                   joined, TARGET_HDD_MS)
    print_rows("all four scenes", Decisions.join(everything), TARGET_HDD_MS)
    return failures


def large_section(pack: Pack, cell: Cell, screws: int, limit: int | None, first_repeats: int) -> list[str]:
    """Decision times with about ``screws`` ready actions; returns what is wrong with the run."""
    scene = lid_with_screws(screws)
    lid = scene.instances[0]
    box = lid.footprint.bbox
    print(f"\n2) one lid ({box[2] - box[0]:.3f} x {box[3] - box[1]:.3f} m) held by {screws} lid screws "
          f"({SCREW_PITCH * 1000:.0f} mm grid); target <= {TARGET_1000_MS:g} ms per decision with "
          f"1,000 ready actions")
    firsts = []
    for _ in range(first_repeats):
        _, d = run_once(pack, cell, scene, limit=1)
        firsts.append(d)
    ready0 = firsts[0].ready[0] if firsts else 0
    started = time.perf_counter()
    run, d = run_once(pack, cell, scene, limit)
    wall = time.perf_counter() - started
    stopped = (f"stopped after {limit} decisions (--limit)" if not run.complete
               else "ran to the end (the lid is off)")
    print(f"  {len(d.seconds)} decision points ({_idle(d)}); {len(run.removed)} parts "
          f"removed; {stopped}; run wall time {wall:.1f} s (measured), makespan {run.makespan:.1f} s "
          f"(simulated)")
    first_seconds = [f.seconds[0] for f in firsts]
    if first_seconds:
        print(f"  first decision ({ready0} parts ready, both arms free), {len(first_seconds)} fresh "
              f"scheduler(s): median {statistics.median(first_seconds) * 1000:.3f} ms, "
              f"min {min(first_seconds) * 1000:.3f}, max {max(first_seconds) * 1000:.3f} ms   "
              f"[target <= {TARGET_1000_MS:g} ms: "
              f"{'met' if statistics.median(first_seconds) * 1000 <= TARGET_1000_MS else 'MISSED'}]")
    busy = d.where([r >= BUSY_READY for r in d.ready])
    print_rows(f"decisions with >= {BUSY_READY} parts ready", busy, TARGET_1000_MS)
    print_rows("every decision of the run (the ready set shrinks from "
               f"{max(d.ready, default=0)} to {min(d.ready, default=0)})", d, TARGET_1000_MS)
    return run_problems(scene.source, run, scene, to_the_end=limit is None)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=20,
                        help="fresh runs per HDD scene (default: %(default)s)")
    parser.add_argument("--screws", type=int, default=1000,
                        help="lid screws in the large scene (default: %(default)s)")
    parser.add_argument("--limit", type=int, default=0,
                        help="stop the large run after this many decisions (default: 0, run to the end)")
    parser.add_argument("--first-repeats", type=int, default=5,
                        help="fresh schedulers timing the large scene's first decision (default: %(default)s)")
    parser.add_argument("--smoke", action="store_true",
                        help=f"{SMOKE_HELP} (--repeats 1 --limit 30 --first-repeats 1)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.repeats, args.limit, args.first_repeats = 1, 30, 1
    if args.repeats < 1 or args.screws < 1 or args.limit < 0 or args.first_repeats < 0:
        parser.error("--repeats and --screws must be at least 1, --limit and --first-repeats at least 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    wall = time.perf_counter()
    pack, cell = load_pack(PACK), load_cell()
    print(f"eGRAP scheduler decision time: pack {PACK}, cell '{cell.name}', Python "
          f"{platform.python_version()}, {platform.machine()} {platform.system()}")
    print("Decision times are measured wall-clock times (time.perf_counter inside the scheduler); the")
    print("makespans are simulated by the kinematic executor. p99 is by nearest rank.\n")
    failures = hdd_section(pack, cell, args.repeats)
    failures += large_section(pack, cell, args.screws, args.limit or None, args.first_repeats)
    print(f"\nTotal wall time {time.perf_counter() - wall:.1f} s")
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
