"""Cost as the work grows: plan time and schedule time of one large synthetic drive.

The scene is ``benchmarks/bench_graph.py``'s synthetic drive with the hdd_3_5 rule mix: one lid
(and one case) over a grid of L2 modules (platter holder, platter, actuator, their screws) and L3
PCBs with their screws, about N instances in all. For each size it measures, in a fresh process:

1. plan: ``engine.order.planner.plan_scene`` (part graph, sequencer, action factory) for the whole
   scene, both sides, in wall-clock seconds;
2. schedule: ``engine.scheduling.scheduler.Scheduler.run`` over the kinematic executor (default settings,
   travel included) on the paper's cell, in wall-clock seconds; the makespan it prints is
   simulated. The synthetic drive is metres wide, so both arms' ``reach`` is widened to cover it
   (every other figure of the cell is the paper's);
3. the process's peak resident memory (``resource.getrusage``) after both.

Targets: at 10,000 parts, plan <= 2 s and schedule <= 10 s (printed, not asserted: times depend on
the machine). What is asserted is the work: every size must be planned whole and scheduled to the
end, every part removed, no arm doing two things at once; else the script exits 1 naming the run.

Run from the repository root::

    .venv/bin/python benchmarks/bench_scale.py            # 100, 1,000 and 10,000 parts
    .venv/bin/python benchmarks/bench_scale.py --smoke    # 100 and 1,000 only (a few seconds)
    .venv/bin/python benchmarks/bench_scale.py --sizes 500,2000
"""
from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import platform
import resource
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import finish, run_problems
from egrap.scene_generators.synthetic_drive import PACK, reaching_cell, synthetic_scene
from engine.order.planner import plan_scene
from engine.pack.loader import load_pack
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.kinematic.executor import KinematicExecutor

SIZES = (100, 1_000, 10_000)
SMOKE_SIZES = (100, 1_000)
START = (0.0, -0.25, 0.20)
TARGET_PLAN_S, TARGET_SCHEDULE_S, TARGET_AT = 2.0, 10.0, 10_000


@dataclasses.dataclass(frozen=True)
class Figures:
    size: int
    parts: int
    plan_s: float
    planned: int
    schedule_s: float
    removed: int
    complete: bool
    makespan_s: float
    decisions: int
    peak_rss_mib: float
    problems: tuple[str, ...]  # what is wrong with the plan or the run (nothing: empty)


def _peak_rss_mib() -> float:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return rss / (1024 * 1024) if sys.platform == "darwin" else rss / 1024


def measure(size: int) -> Figures:
    """Plan and schedule one synthetic drive of about ``size`` parts (meant for a fresh process)."""
    pack = load_pack(PACK)
    scene = Scene(tuple(synthetic_scene(size)), "top", START)
    cell = reaching_cell(scene)

    started = time.perf_counter()
    plan = plan_scene(pack, scene, cell.bins)
    plan_s = time.perf_counter() - started

    executor = KinematicExecutor()
    executor.setup(cell)
    started = time.perf_counter()
    result = Scheduler(pack, cell, executor).run(scene)
    schedule_s = time.perf_counter() - started
    name, parts = f"{size} parts", len(scene.instances)
    problems = run_problems(name, result, scene, to_the_end=False)  # an arm doing two things at once
    if len(plan.part_order) != parts:
        problems.append(f"{name}: the plan orders {len(plan.part_order)} of {parts} parts")
    if not result.complete or len(result.removed) != parts:  # counts, not the run's summary: it names every part
        problems.append(f"{name}: the schedule removed {len(result.removed)} of {parts} parts "
                        f"({len(result.blocked)} blocked, {len(result.waiting)} never started)")
    return Figures(size, parts, plan_s, len(plan.part_order), schedule_s, len(result.removed), result.complete,
                   result.makespan, len(result.decision_seconds), _peak_rss_mib(), tuple(problems))


def print_table(rows: list[Figures]) -> None:
    print(f"{'size':>7} {'parts':>7} {'plan s':>8} {'planned':>8} {'schedule s':>11} {'removed':>8} "
          f"{'complete':>9} {'makespan s (sim.)':>18} {'decisions':>10} {'peak RSS MiB':>13}")
    for r in rows:
        print(f"{r.size:>7} {r.parts:>7} {r.plan_s:>8.3f} {r.planned:>8} {r.schedule_s:>11.3f} {r.removed:>8} "
              f"{r.complete!s:>9} {r.makespan_s:>18.1f} {r.decisions:>10} {r.peak_rss_mib:>13.1f}")
    at_target = [r for r in rows if r.size == TARGET_AT]
    for r in at_target:
        print(f"\nat {TARGET_AT:,} parts: plan {r.plan_s:.2f} s (target <= {TARGET_PLAN_S:.0f} s), "
              f"schedule {r.schedule_s:.2f} s (target <= {TARGET_SCHEDULE_S:.0f} s)")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="100 and 1,000 parts only (a few seconds)")
    parser.add_argument("--sizes", help="comma-separated scene sizes in parts "
                        f"(default: {','.join(map(str, SIZES))})")
    args = parser.parse_args(argv)
    if args.smoke and args.sizes:
        parser.error("--smoke and --sizes cannot be combined")
    if args.sizes:
        try:
            args.sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
        except ValueError:
            parser.error(f"--sizes must be comma-separated integers, not '{args.sizes}'")
        if not args.sizes or min(args.sizes) < 50:
            parser.error("--sizes needs at least one size, each of 50 parts or more")
    else:
        args.sizes = list(SMOKE_SIZES if args.smoke else SIZES)
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    print(f"eGRAP scale benchmark: pack {PACK}, kinematic executor (simulated makespans), "
          f"Python {platform.python_version()}, {platform.machine()} {platform.system()}")
    context = multiprocessing.get_context("spawn")
    rows = []
    for size in args.sizes:  # a fresh process per size keeps the memory figures apart
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            rows.append(pool.submit(measure, size).result())
    print_table(rows)
    return finish([problem for row in rows for problem in row.problems])


if __name__ == "__main__":
    sys.exit(main())
