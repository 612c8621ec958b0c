"""Schedule optimality: the dual-arm scheduler's makespan against an exact CP-SAT model, with travel.

For the four hdd_3_5 scenes, three laptop_14 scenes on the laptop's cell (with its tool rack) and
``--instances`` seeded random HDD scenes of every kind a detector produces (stray screws, two
actuators, stacked platters, missing parts, shifted and rotated devices, and mixes of them;
``egrap.scene_generators.random_hdd``), it runs
``engine.scheduling.scheduler.Scheduler``, following the order rollouts plan first
(``egrap.scheduling.rollout_order``, as ``egrap plan --schedule``; the scheduler alone is shown
beside it), over the kinematic executor with travel (an action's time depends on where its arm
comes from) and the pack's own rules, then builds an exact CP-SAT model of the same problem from
the run's data (``egrap.cpsat``) and minimises the makespan. The model is like for like with the
cell: what an arm does is what the scheduler's arm did (the same jobs, holds and flip, per-arm
sequences with the travel between them), under the same safety rules the
scheduler obeys: part order and edges, the tools each arm carries (a tool change, which the model may
move, mounts its tool; work that needs a rack tool runs with it on), the flip between the sides, and workspaces as
``engine.actions.workspace`` boxes them (tool radius and length, the cell's margin): two things of
different arms whose boxes overlap never run at once, where each action sweeps its own box and the
move onto it from where its arm stood, a retreat its move home, and an idle arm the box of its tool
where it stands, from the end of its last unit until it leaves. An arm in the way of the other must
move: on to its next unit, or home by a retreat (an optional move home the model places where it
helps, as the scheduler's ``retreat``). As in ``engine.audit.checks``, the holder's wait and a held part's
own actions, and its take and let-go and the held operation, may share space. For the solver's
bound the model also carries redundant constraints that forbid nothing these rules allow
(``egrap.cpsat.ImpliedBounds`` and the package's docstring): arcs no schedule can take left out,
each arrival as a sum over the arcs into its unit, each arm's load, the two arms' overlaps,
no-overlaps over pieces that can never run at once, and heads, tails and one-machine bounds with
the arrivals' assignment. CP-SAT interleaves its portfolio on the workers it gets.

It prints one row per instance: the scheduler's makespan, the solver's best and its proven bound,
whether the optimum is proven, the ratio to the best and to the bound, engine.audit.quality's lower
bound, the dual-arm speed-up over one arm, the share of the makespan in which both arms work and
the seconds of tool changes on the critical path (``engine.audit.quality.critical_tool_changes``) of
the scheduler's run and of the solver's best; then the median, p90 and worst ratio against the
targets (median <= 1.01, worst <= 1.05), over proven optima and, separately, against the solver's
bound for the unproven ones. The targets are judged over proven optima, and need at least 100 of
them; the laptop's scenes have a target of their own: median ratio to the best found <= 1.05. By
default the random scenes are small (4 to 6 screws, 6 to 16 parts; a full HDD has about 30), where
CP-SAT proves most optima in 30 s; on larger ones (``--min-screws 8 --max-screws 30``) it proves few
within minutes, and the figures there are against the best found and the bound. Every makespan is
simulated by the kinematic executor; solver times are measured.

Checks (exit status 1 if one fails): every run finishes cleanly and passes the safety audit; the
model admits the scheduler's own schedule (its units, arrivals, retreats, where its idle arms
stood, and the redundant heads, tails and bound), so no optimum can lie above it, and the CP-SAT
model, redundant constraints included, takes it as a solution; the solver finds the model valid
and feasible; no schedule the solver finds lies below engine.audit.quality's lower bound (the bound is
a bound). Needs OR-Tools (``pip install -e .[test]``); without it the script says so and exits 0.
CP-SAT runs on the CPU: keep ``--workers`` low on a shared machine. Run from the repository root::

    .venv/bin/python benchmarks/bench_schedule_optimality.py --workers 1     # 160 random + 4 HDD + 3 laptop scenes
    .venv/bin/python benchmarks/bench_schedule_optimality.py --min-screws 8 --max-screws 30 --time-limit 5
    .venv/bin/python benchmarks/bench_schedule_optimality.py --smoke         # a few seconds
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish, nearest_rank
from egrap.cpsat import Problem, Solution, build_problem, schedule_violations
from egrap.cpsat.child import solve_apart
from egrap.scene_generators.random_hdd import KINDS, instances

try:
    import ortools
    ORTOOLS_MISSING = ""
except ImportError as exc:  # OR-Tools (in the "test" and "bench" extras) is not installed
    ORTOOLS_MISSING = str(exc)

from egrap.scheduling import rollout_order
from engine.audit.checks import AuditReport, audit_run
from engine.audit.quality import ScheduleQuality, critical_tool_changes, measure_quality
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.pilot import MAX_PARTS, PlannedOrder
from engine.scheduling.scheduler import Scheduler
from executors.kinematic.executor import KinematicExecutor

PACK = "hdd_3_5"
SCENES_DIR = ROOT / "device_packs" / PACK / "scenes"
HDD_SCENES = ("l1_lid", "l2_internals", "l3_bottom", "full_teardown")
LAPTOP, LAPTOP_CELL = "laptop_14", ROOT / "device_packs" / "cells" / "laptop_cell.yaml"
LAPTOP_SCENES = ("l1_base_cover", "l2_internals", "full_teardown")  # the scenes its run completes cleanly
SMOKE_LAPTOP = ("l2_internals",)  # two tool changes on the laptop's rack
TARGET_LAPTOP = 1.05  # the laptop's median ratio to the best found
TARGET_MEDIAN = 1.01
TARGET_WORST = 1.05
TARGET_PROVEN = 100  # proven optima the targets are judged over
SMOKE_WORK = 0.1  # CP-SAT deterministic time per instance in a smoke run (about half a second on a quiet core)


def run_scheduler(pack: Pack, cell: Cell, scene: Scene) -> tuple[RunResult, PlannedOrder, float]:
    """One run with travel and no faults, following the order rollouts plan first (as ``egrap plan
    --schedule`` does), with the plan and its planning time; it must finish and pass the audit."""
    planning = time.perf_counter()
    plan = rollout_order(pack, cell, scene)
    planning = time.perf_counter() - planning
    if plan is None:
        raise RuntimeError(f"no rollout plan: the scene has more than {MAX_PARTS} parts")
    executor = KinematicExecutor()
    executor.setup(cell)
    run = Scheduler(pack, cell, executor, order=plan.ranks).run(scene)
    if not run.complete or any(i.outcome != "success" for i in run.intervals):
        raise RuntimeError(f"the run did not finish cleanly:\n{run.summary()}")
    audit = audit_run(pack, scene, cell, run.intervals)
    if not audit.passed:
        raise RuntimeError(f"the safety audit failed: {audit.violations[0].format()}")
    return run, plan, planning


@dataclass(frozen=True)
class Row:
    kind: str
    problem: Problem
    quality: ScheduleQuality
    solution: Solution
    violations: tuple[str, ...]
    solver_audit: AuditReport  # the safety audit of the solver's best schedule
    plan: PlannedOrder         # the order the run followed; its ``unplanned`` is the scheduler alone
    planning: float            # seconds the rollouts took (measured)
    tool_changes: float        # seconds of tool changes on the scheduler's critical path

    @property
    def solver_tool_changes(self) -> float:
        """Seconds of tool changes on the critical path of the solver's best schedule."""
        return critical_tool_changes(self.solution.schedule)

    @property
    def ratio(self) -> float | None:
        best = self.solution.best
        return self.problem.scheduler_makespan / best if best else None

    @property
    def alone_ratio(self) -> float | None:
        """The scheduler alone (no rollout order) against the solver's best."""
        return self.plan.unplanned / self.solution.best if self.solution.best else None

    @property
    def ratio_to_bound(self) -> float | None:
        bound = self.solution.bound
        return self.problem.scheduler_makespan / bound if bound > 0 else None


def print_header(cell: Cell, args: argparse.Namespace) -> None:
    lines = [
        (f"eGRAP schedule optimality: pack {PACK}, cell '{cell.name}', seed {args.seed}, {args.instances} random "
         f"instances ({', '.join(KINDS)} in turn), {args.min_screws}-{args.max_screws} screws each; "
         f"pack {LAPTOP} on its cell"),
        (f"CP-SAT (OR-Tools {getattr(ortools, '__version__', '?')}): {_limit(args)} and {args.workers} "
         "workers per solve, times rounded to 1 ms"),
        "",
        "All makespans are SIMULATED by the kinematic executor, with travel (an action's time includes the",
        "move from where its arm was). The model has the same travel (per-arm sequences from the arm's home),",
        "the same jobs, part order, edges, holds, flip and tool changes (each arm's work that needs a rack tool",
        "runs with it on; the model may move a change), and the cell's safety rules as the scheduler keeps",
        "them: workspace boxes of two arms never overlap in time, each action's box with the move onto it",
        "from where its arm stood, and an idle arm's tool where it stands; an arm in the way moves on or",
        "retreats home (optional moves the model places itself); and, as the scheduler, no action runs",
        "where its failure could trap its arm in the later space of the other arm's waiting job (no way",
        "home past that arm: each would wait for the other). Where it leaves the scheduler more room:",
        "  * reservations: the scheduler waits inside a job only for space another arm has, and a",
        "    deferred space goes to the job decided first (the model may wait between two actions of a",
        "    job of one arm wherever it pays);",
        "  * holds: the operating arm may do any other work while the other arm takes hold (the",
        "    scheduler lets it finish the job it is on, no more);",
        "  * it may delay or reorder anything the rules allow (the scheduler decides when an arm frees up).",
        "So the model admits every schedule the scheduler can make ('ok'), and the ratio is an upper",
        "bound of what the scheduler's decisions and reservations lose against any schedule the cell could",
        "run that a failure could not leave deadlocked.",
        "",
    ]
    print("\n".join(lines))


def _limit(args: argparse.Namespace) -> str:
    """What each solve may take, as the options set it."""
    if args.work_limit is not None:
        return f"{args.work_limit:g} of CP-SAT's deterministic time"
    return f"{args.time_limit:g} s"


def _fmt(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def print_table(rows: list[Row]) -> None:
    header = (f"{'instance':<20} {'actions':>7} {'alone s':>8} {'sched s':>8} {'CP-SAT s':>8} {'bound s':>8} "
              f"{'proven':>6} {'ratio':>6} {'r/bound':>7} {'eng LB':>7} {'speedup':>7} {'both':>5} {'tc s':>5} "
              f"{'tc opt':>6} {'solve s':>7} {'ok':>3}")
    print(header)
    print("-" * len(header))
    for r in rows:
        p, s, q = r.problem, r.solution, r.quality
        actions = f"{p.actions}{'+f' if p.flips else ''}"
        print(f"{p.name:<20} {actions:>7} {r.plan.unplanned:>8.1f} {p.scheduler_makespan:>8.1f} {_fmt(s.best):>8} "
              f"{s.bound:>8.1f} {'yes' if s.optimal else 'no':>6} {_fmt(r.ratio, '.3f'):>6} "
              f"{_fmt(r.ratio_to_bound, '.3f'):>7} "
              f"{q.lower_bound:>7.1f} {q.speedup:>6.2f}x {q.parallel_share:>5.0%} {r.tool_changes:>5.1f} "
              f"{r.solver_tool_changes:>6.1f} {s.seconds:>7.2f} "
              f"{'yes' if not r.violations else 'NO':>3}")
    print()
    print("actions   part actions (+f: plus the flip); holds are not counted")
    print("alone s   the scheduler's makespan on its own; sched s: following the order rollouts planned")
    print("CP-SAT s  the best makespan the solver found")
    print("bound s   the solver's proven lower bound (= CP-SAT s when proven)")
    print("ratio     sched / CP-SAT; r/bound: sched / the solver's bound (never better than the true ratio)")
    print("eng LB    engine.audit.quality's lower bound (travel no order can beat); speedup: single arm / dual arm;")
    print("both      the share of the makespan in which both arms work; ok: the model admits the schedule")
    print("tc s      seconds of tool changes on the critical path of the scheduler's run; tc opt: of the solver's best")


def _line(label: str, ratios: list[float], judged: bool = True) -> str:
    """Median, p90 and worst of ``ratios``; ``judged``: marked against the targets (else shown only)."""
    if not ratios:
        return f"  {label:<34} n=0"
    median, p90, worst = statistics.median(ratios), nearest_rank(ratios, 0.9), max(ratios)

    def mark(met: bool) -> str:
        return (" [met]" if met else " [MISSED]") if judged else ""
    return (f"  {label:<34} n={len(ratios):<4} median {median:.3f}{mark(median <= TARGET_MEDIAN)}   "
            f"p90 {p90:.3f}   worst {worst:.3f}{mark(worst <= TARGET_WORST)}")


def print_summary(rows: list[Row]) -> None:
    """Ratios over proven optima, and against the bound where unproven, per kind and overall."""
    print(f"\nRatio scheduler / CP-SAT (targets: median <= {TARGET_MEDIAN:.2f}, worst <= {TARGET_WORST:.2f})")
    proven = [r for r in rows if r.solution.optimal]
    unproven = [r for r in rows if not r.solution.optimal]
    print(f"  proven optimal: {len(proven)} of {len(rows)} (the targets need at least {TARGET_PROVEN}) "
          f"[{'met' if len(proven) >= TARGET_PROVEN else 'MISSED'}]")
    if proven:
        print(_line("against proven optima", [r.ratio for r in proven if r.ratio is not None]))
    if unproven:
        print(_line("unproven, against the best found", [r.ratio for r in unproven if r.ratio is not None]))
        print(_line("unproven, against the solver's bound", [r.ratio_to_bound for r in unproven
                                                              if r.ratio_to_bound is not None]))
    alone = [r.alone_ratio for r in rows if r.alone_ratio is not None]
    print(_line("no rollout order, against the best", alone, judged=False))  # what the plan adds: no target
    gains = [r.plan.gain for r in rows]
    times = [r.planning for r in rows]
    print(f"  rollout order: shorter by median {statistics.median(gains):.2%}, at most {max(gains):.2%}; "
          f"{statistics.median(r.plan.rollouts for r in rows):.0f} rollouts and {statistics.median(times):.2f} s "
          f"to plan (median; at most {max(times):.2f} s, measured)")
    every = [r.ratio if r.solution.optimal else r.ratio_to_bound for r in rows]
    print(_line("all (proven: optimum; else: bound)", [x for x in every if x is not None]))
    print("\nPer kind (proven: against the optimum; unproven: against the solver's bound), speed-up, both busy")
    for kind in ("hdd", "laptop", *KINDS):
        group = [r for r in rows if r.kind == kind]
        if not group:
            continue
        ratios = [r.ratio if r.solution.optimal else r.ratio_to_bound for r in group]
        values = [x for x in ratios if x is not None] or [float("nan")]
        print(f"  {kind:<14} n={len(group):<3} proven {sum(r.solution.optimal for r in group):>3}   median "
              f"{statistics.median(values):.3f}   worst {max(values):.3f}   speed-up "
              f"{statistics.median(r.quality.speedup for r in group):.2f}x   both busy "
              f"{statistics.median(r.quality.parallel_share for r in group):.0%}")
    laptop = [r for r in rows if r.kind == "laptop" and r.ratio is not None]
    if laptop:
        median = statistics.median(r.ratio for r in laptop if r.ratio is not None)
        print(f"\nLaptop ({LAPTOP}, with its tool rack): median ratio to the best found {median:.3f} "
              f"(target <= {TARGET_LAPTOP:.2f}) [{'met' if median <= TARGET_LAPTOP else 'MISSED'}]; tool changes "
              f"on the critical path {sum(r.tool_changes for r in laptop):.1f} s in the scheduler's runs, "
              f"{sum(r.solver_tool_changes for r in laptop):.1f} s in the solver's best (simulated)")


def row_failures(row: Row) -> list[str]:
    """The checks one instance breaks."""
    p, s, found = row.problem, row.solution, []
    slack = 2e-3 * p.scheduler_makespan + 0.01  # times are rounded to 1 ms in the model
    if row.violations:
        found.append(f"{p.name}: the scheduler's schedule breaks the model in {len(row.violations)} "
                     f"place(s), e.g. {row.violations[0]}")
    if not s.admits_run:
        found.append(f"{p.name}: the CP-SAT model (its redundant bounds included) did not take the scheduler's "
                     "own schedule as a solution")
    if s.status in ("MODEL_INVALID", "INFEASIBLE"):
        found.append(f"{p.name}: CP-SAT says {s.status}, though the scheduler found a schedule")
    if s.optimal and s.best is not None and s.best > p.scheduler_makespan + slack and not row.violations:
        found.append(f"{p.name}: proven optimum {s.best:.3f} s above the scheduler's {p.scheduler_makespan:.3f} s, "
                     "though the model admits the scheduler's schedule")
    if s.schedule and not row.solver_audit.passed:
        found.append(f"{p.name}: the solver's best schedule fails the safety audit: "
                     f"{row.solver_audit.violations[0].format()}")
    if s.best is not None and s.best < row.quality.lower_bound - slack:
        found.append(f"{p.name}: CP-SAT found a schedule of {s.best:.3f} s, below engine.audit.quality's lower bound "
                     f"{row.quality.lower_bound:.3f} s")
    return found


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="seed of the random instances (default: %(default)s)")
    parser.add_argument("--instances", type=int, default=160,
                        help="random instances besides the four HDD scenes (default: %(default)s)")
    parser.add_argument("--min-screws", type=int, default=4, help="(default: %(default)s)")
    parser.add_argument("--max-screws", type=int, default=6, help="(default: %(default)s)")
    parser.add_argument("--time-limit", type=float, default=30.0,
                        help="CP-SAT seconds per instance (default: %(default)s)")
    parser.add_argument("--work-limit", type=float, default=None,
                        help="CP-SAT deterministic time per instance, in place of --time-limit: counted from the "
                             "solver's work, not the clock, so with --workers 1 the figures are the same on any "
                             "machine, loaded or not")
    parser.add_argument("--workers", type=int, default=2, help="CP-SAT workers (default: %(default)s)")
    parser.add_argument("--no-hdd", action="store_true", help="leave out the four shipped HDD scenes")
    parser.add_argument("--no-laptop", action="store_true", help="leave out the laptop's scenes")
    parser.add_argument("--smoke", action="store_true",
                        help=f"{SMOKE_HELP} (--instances {len(KINDS)} --min-screws 5 --max-screws 8 "
                             f"--work-limit {SMOKE_WORK} --workers 1, the laptop's {', '.join(SMOKE_LAPTOP)}: "
                             "the same figures on any machine)")
    args = parser.parse_args(argv)
    args.laptop = () if args.no_laptop else SMOKE_LAPTOP if args.smoke else LAPTOP_SCENES
    if args.smoke:
        args.instances, args.min_screws, args.max_screws = len(KINDS), 5, 8
        args.work_limit, args.workers = SMOKE_WORK, 1
    if args.instances < 0:
        parser.error("--instances must be 0 or more")
    if args.min_screws < 1 or args.max_screws < args.min_screws:
        parser.error("need 1 <= --min-screws <= --max-screws")
    if args.time_limit <= 0 or (args.work_limit is not None and args.work_limit <= 0) or args.workers < 1:
        parser.error("--time-limit and --work-limit must be positive and --workers at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if ORTOOLS_MISSING:
        print(f"bench_schedule_optimality: SKIPPED, no figures: OR-Tools is not installed ({ORTOOLS_MISSING}), "
              "so there is no exact model to compare with; install it (pip install -e '.[test]') and run again.")
        return 0
    wall = time.perf_counter()
    pack, cell = load_pack(PACK), load_cell()
    laptop, laptop_cell = load_pack(LAPTOP), load_cell(LAPTOP_CELL)
    print_header(cell, args)
    cases: list[tuple[str, str, Scene, Pack, Cell]] = [] if args.no_hdd else [
        ("hdd", name, load_scene(SCENES_DIR / f"{name}.yaml", pack), pack, cell) for name in HDD_SCENES]
    laptop_scenes = ROOT / "device_packs" / LAPTOP / "scenes"
    cases += [("laptop", f"laptop {name}", load_scene(laptop_scenes / f"{name}.yaml", laptop), laptop, laptop_cell)
              for name in args.laptop]
    cases += [(scene.source, name, scene, pack, cell)
              for name, scene in instances(args.instances, args.seed, args.min_screws, args.max_screws)]
    rows, failures = [], []
    for count, (kind, name, scene, pack, cell) in enumerate(cases, 1):
        print(f"[{count}/{len(cases)}] {name}: scheduling, then CP-SAT for up to {_limit(args)}",
              file=sys.stderr, flush=True)  # progress (the table comes at the end)
        try:
            run, plan, planning = run_scheduler(pack, cell, scene)
            problem = build_problem(name, pack, cell, scene, run)
        except RuntimeError as exc:  # the run failed, or the model cannot be read off it
            failures.append(f"{name}: {exc}")
            continue
        quality = measure_quality(run.intervals, run.edges, cell, run.moves)
        wall_limit = None if args.work_limit is not None else args.time_limit
        solution = solve_apart(problem, wall_limit, args.workers, args.seed, args.work_limit)
        if not isinstance(solution, Solution):
            failures.append(f"{name}: the CP-SAT child process died (exit {solution}; -6 is an abort in "
                            "OR-Tools' native code); no row for it")
            continue
        rows.append(Row(kind, problem, quality, solution, tuple(schedule_violations(problem)),
                        audit_run(pack, scene, cell, solution.schedule), plan, planning,
                        critical_tool_changes(run.intervals)))
    print_table(rows)
    if rows:
        print_summary(rows)
    print(f"\nTotal wall time {time.perf_counter() - wall:.1f} s (measured; the makespans are simulated)")
    return finish(failures + [f for row in rows for f in row_failures(row)])


if __name__ == "__main__":
    sys.exit(main())
