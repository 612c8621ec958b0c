"""Fault sweep: the dual-arm scheduler's failure handling under heavy, seeded faults.

For every seed of ``--seeds A:B`` it takes ``--per-seed`` random HDD scenes of every kind a detector
produces (``random_hdd.instances(per_seed, seed, min_screws, max_screws)``) and runs each with
``engine.scheduling.scheduler.Scheduler`` over the kinematic executor with travel and the ``--faults`` rates
(failed engagements at a seat, slips at a rotate or grasp, lost suction at a pick, resistance stops
at a lift, pry or pull), the executor's seed ``seed * 100 + k`` for the k-th scene of the seed.
The scenes are no drive the pack's ``expected_count`` describes (8 to 24 screws, parts missing or
doubled), so the pack runs without its counts (``Pack.without_counts``).
A run may end with parts blocked after their retries: under these faults that is expected, and
counted, never a failure.

Checks (each failure named on stderr, exit status 1):

* the safety audit (``engine.audit.checks.audit_run``, which re-derives every tool path from the pack,
  the scene and the cell on its own, failed actions stopped where the executor reported it)
  passes;
* no stall: a run that ends with work left leaves no ready part that no arm took (its reason
  begins "never started" or "started": ``engine.scheduling.stalls.STUCK``), has a part blocked
  after its retries to explain why it stopped, and none blocked because its job waited for space
  no other arm gave up (``engine.scheduling.scheduler.STALLED``);
* no safety stop: the scheduler never starts an action a safety rule of the pack forbids (the run
  would stop rather than wait);
* no arm runs two intervals at once.

It prints how many runs completed, ended incomplete (parts blocked after their retries), failed
the audit or stalled, the failed actions per run, and the total and median makespan (simulated
by the kinematic executor), with the wall time of the sweep (measured); progress on stderr, one
line per seed. Run from the repository root::

    .venv/bin/python benchmarks/bench_fault_sweep.py                    # seeds 0:100, 1,400 runs
    .venv/bin/python benchmarks/bench_fault_sweep.py --seeds 20:30 --faults slip=0.3,lost_suction=0.3
    .venv/bin/python benchmarks/bench_fault_sweep.py --seeds 0:30 --rollout  # following rollout orders
    .venv/bin/python benchmarks/bench_fault_sweep.py --smoke            # a few seconds
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass, fields

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import SMOKE_HELP, finish, run_problems
from egrap.scene_generators.random_hdd import instances
from egrap.scheduling import rollout_order
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import UsageError
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.model import Scene
from engine.scheduling.scheduler import STALLED, Scheduler
from engine.scheduling.stalls import STUCK
from executors.kinematic.executor import FaultRates, KinematicExecutor, KinematicSettings, parse_fault_rates

PACK = "hdd_3_5"
DEFAULT_FAULTS = "failed_engagement=0.2,slip=0.1,lost_suction=0.15"
SMOKE_SEEDS = "0:2"


@dataclass(frozen=True)
class RunCheck:
    """What one run came to, and what is wrong with it."""

    complete: bool
    failed_actions: int
    makespan: float  # s, simulated
    audit_failure: str | None
    stall: str | None
    safety_stop: str | None
    problems: tuple[str, ...]  # an arm doing two things at once

    @property
    def failures(self) -> list[str]:
        return [f for f in (self.audit_failure, self.stall, self.safety_stop) if f] + list(self.problems)

    @property
    def blocked_only(self) -> bool:
        """Ended incomplete for the expected reason alone: parts blocked after their retries."""
        return not self.complete and not self.failures


def stall_of(name: str, run: RunResult) -> str | None:
    """Why a run that ended with work left stalled, or None: a part that was ready and in reach and
    that no arm ever took, or work left with nothing blocked (after its retries) to explain why."""
    if run.complete:
        return None
    never = sorted(part for part, why in run.waiting.items() if why.startswith(STUCK))
    if never:
        return (f"{name}: stalled: {len(never)} part(s) ready that no arm took (e.g. {never[0]}), "
                f"{len(run.blocked)} blocked")
    if not run.blocked:
        return f"{name}: stalled: {len(run.waiting)} part(s) waiting, none blocked (e.g. {next(iter(run.waiting))})"
    stuck = sorted(part for part, why in run.blocked.items() if STALLED in why)
    if stuck:
        return f"{name}: stalled: {stuck[0]} blocked, its job {STALLED}"
    return None


def run_scene(pack: Pack, cell: Cell, name: str, scene: Scene, executor_seed: int, faults: FaultRates,
              rollout: bool = False) -> RunCheck:
    """One scene over a fresh kinematic executor with ``faults``, and its checks; with ``rollout``
    following the order rollouts plan on the fault-free model first (as ``egrap plan --schedule``)."""
    plan = rollout_order(pack, cell, scene) if rollout else None
    order = plan.ranks if plan else None
    executor = KinematicExecutor(KinematicSettings(seed=executor_seed, faults=faults))
    executor.setup(cell)
    run = Scheduler(pack, cell, executor, order=order).run(scene)
    audit = audit_run(pack, scene, cell, run.intervals)
    audit_failure = None if audit.passed else (
        f"{name}: the safety audit failed ({len(audit.violations)} violation(s)): {audit.violations[0].format()}")
    return RunCheck(run.complete, sum(i.outcome != "success" for i in run.intervals), run.makespan, audit_failure,
                   stall_of(name, run),
                   f"{name}: a safety rule stopped the run: {run.safety_stop}" if run.safety_stop else None,
                   tuple(run_problems(name, run, scene, to_the_end=False)))


def parse_seeds(text: str) -> range:
    """``A:B`` -> range(A, B), with 0 <= A < B."""
    first, colon, last = text.partition(":")
    try:
        seeds = range(int(first), int(last))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must be A:B with whole numbers A < B, got '{text}'") from None
    if not colon or seeds.start < 0 or not seeds:
        raise argparse.ArgumentTypeError(f"seeds must be A:B with 0 <= A < B, got '{text}'")
    return seeds


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0:100"), metavar="A:B",
                        help="the seeds A to B-1 of egrap.scene_generators.random_hdd (default: 0:100)")
    parser.add_argument("--per-seed", type=int, default=14,
                        help="scenes per seed, the kinds in turn (default: %(default)s)")
    parser.add_argument("--min-screws", type=int, default=8, help="fewest screws per scene (default: %(default)s)")
    parser.add_argument("--max-screws", type=int, default=24, help="most screws per scene (default: %(default)s)")
    parser.add_argument("--faults", default=DEFAULT_FAULTS, metavar="NAME=RATE,...",
                        help="fault rates per primitive run, comma-separated (default: %(default)s; faults: "
                             f"{', '.join(f.name for f in fields(FaultRates))})")
    parser.add_argument("--rollout", action="store_true",
                        help="follow the order rollouts plan on the fault-free model (as egrap plan --schedule)")
    parser.add_argument("--smoke", action="store_true", help=f"{SMOKE_HELP} (--seeds {SMOKE_SEEDS})")
    args = parser.parse_args(argv)
    if args.smoke:
        args.seeds = parse_seeds(SMOKE_SEEDS)
    if args.per_seed < 1 or not 0 <= args.min_screws <= args.max_screws:
        parser.error("--per-seed must be at least 1, and 0 <= --min-screws <= --max-screws")
    try:
        args.fault_rates = parse_fault_rates([item.strip() for item in args.faults.split(",") if item.strip()])
    except UsageError as exc:
        parser.error(f"--faults: {exc}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    pack, cell = load_pack(PACK).without_counts(), load_cell()  # no full drives: see above
    faults: FaultRates = args.fault_rates
    rates = ", ".join(f"{f.name} {getattr(faults, f.name):g}" for f in fields(FaultRates))
    print(f"eGRAP fault sweep: pack {PACK}, cell '{cell.name}', seeds {args.seeds.start}:{args.seeds.stop}, "
          f"{args.per_seed} scenes per seed, {args.min_screws}-{args.max_screws} screws each")
    print(f"Faults per primitive run: {rates}." + (" Each run follows the order rollouts planned on the "
                                                   "fault-free model." if args.rollout else ""))
    print("Makespans are SIMULATED by the kinematic executor (with travel); the wall time is measured.\n")
    started = time.perf_counter()
    outcomes: list[RunCheck] = []
    for seed in args.seeds:
        seed_started = time.perf_counter()
        these = [run_scene(pack, cell, f"seed {seed} {name}", scene, seed * 100 + k, faults, args.rollout)
                 for k, (name, scene) in enumerate(instances(args.per_seed, seed, args.min_screws, args.max_screws))]
        outcomes += these
        print(f"seed {seed}: {len(these)} runs, {sum(o.complete for o in these)} complete, "
              f"{sum(bool(o.audit_failure) for o in these)} audit failure(s), {sum(bool(o.stall) for o in these)} "
              f"stall(s), {time.perf_counter() - seed_started:.1f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - started

    makespans = [o.makespan for o in outcomes]
    failed = [o.failed_actions for o in outcomes]
    rows = [("runs", f"{len(outcomes)}"),
            ("complete", f"{sum(o.complete for o in outcomes)}"),
            ("incomplete (blocked after retries)", f"{sum(o.blocked_only for o in outcomes)}"),
            ("audit failures", f"{sum(bool(o.audit_failure) for o in outcomes)}"),
            ("stalls", f"{sum(bool(o.stall) for o in outcomes)}"),
            ("safety stops", f"{sum(bool(o.safety_stop) for o in outcomes)}"),
            ("failed actions per run", f"median {statistics.median(failed):g}, max {max(failed)}, total {sum(failed)}"),
            ("makespan (simulated)", f"total {sum(makespans):.1f} s, median {statistics.median(makespans):.1f} s"),
            ("wall time (measured)", f"{wall:.1f} s, {wall / len(outcomes) * 1000:.0f} ms per run")]
    for label, value in rows:
        print(f"{label:<36}{value}")
    return finish([failure for o in outcomes for failure in o.failures])


if __name__ == "__main__":
    sys.exit(main())
