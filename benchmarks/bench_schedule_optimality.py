"""Schedule optimality: the dual-arm scheduler's makespan against an exact CP-SAT optimum.

For the four hdd_3_5 scenes and ``--instances`` seeded random HDD-like scenes (30 to 100
actions) it runs ``engine.scheduler.Scheduler`` over the kinematic executor with
``include_travel=False`` (every action's duration is then independent of where the arm comes
from), and builds an exact CP-SAT model of the same problem from the run's own data:

* tasks: the run's successful action intervals, with their durations (no faults are injected),
  each fixed to the only arm of the cell that has its capability;
* a part's actions run in order; consecutive actions on one arm (one scheduler job, e.g. unscrew
  then drop the screw held on the bit) run back to back (``--job-gaps`` relaxes that to: next
  start >= previous end, which lets the arm slip other work in between);
* part edges (``RunResult.edges``, source -> target): the target's first activity (for a held
  action: the holder's take) starts after the source's last action ends;
* hold-operate: the holding arm is occupied by one interval from the take's start to the
  release's end; the take ends when the operation starts and the release starts when it ends;
* one no-overlap per arm over everything that occupies the arm;
* workspace non-interference: two intervals of different parts, on different arms, whose
  workspace boxes (``engine.workspace.action_boxes``: tool radius, tool length and the cell's
  margin) overlap, must not overlap in time;
* the reorientation (flip), when a scene has two sides: after everything of the first side,
  before everything of the second.

It minimises the makespan (``--time-limit`` seconds, ``--workers`` workers per solve) and prints
one row per instance, then the median, p90 and worst ratio (scheduler / optimum) against the
targets (<= 1.05 at the median, <= 1.10 at worst). Every time is simulated by the kinematic
executor; none is measured. The targets are informational. What is checked (exit status 1 if
not): every run finishes cleanly and the model can be read off it; the solver finds the model
valid and feasible; the scheduler's own schedule meets every constraint of the model (the model
is meant as a relaxation of what the scheduler may do); no proven optimum lies above the
scheduler's makespan or below engine.quality's lower bound.

Needs OR-Tools (in the ``test`` and ``bench`` extras: ``pip install -e .[test]``); without it
the script says so and exits 0 without figures. Run from the repository root::

    .venv/bin/python benchmarks/bench_schedule_optimality.py
    .venv/bin/python benchmarks/bench_schedule_optimality.py --instances 10 --time-limit 5 --seed 3
    .venv/bin/python benchmarks/bench_schedule_optimality.py --reserve-operator   # as the scheduler holds
    .venv/bin/python benchmarks/bench_schedule_optimality.py --smoke   # a few seconds: 2 small random instances
"""
from __future__ import annotations

import argparse
import itertools
import math
import random
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from graphlib import TopologicalSorter
from typing import Any

from _shared import ROOT, SMOKE_HELP, finish, nearest_rank

try:
    from ortools.sat.python import cp_model
    ORTOOLS_MISSING = ""
except ImportError as exc:  # OR-Tools (in the "test" and "bench" extras) is not installed
    ORTOOLS_MISSING = str(exc)

from engine.actions import Action, ActionFactory
from engine.cell import Cell, load_cell
from engine.pack_loader import load_pack
from engine.pack_model import Pack
from engine.quality import measure_quality
from engine.roles import Role
from engine.scene import PartInstance, Scene, load_scene
from engine.scheduler import RunResult, Scheduler
from engine.timeline import Interval
from engine.workspace import Box, action_boxes, any_overlap
from executors.kinematic.executor import KinematicExecutor, KinematicSettings

PACK = "hdd_3_5"
SCENES_DIR = ROOT / "device_packs" / PACK / "scenes"
HDD_SCENES = ("l1_lid", "l2_internals", "l3_bottom", "full_teardown")
START = (0.0, -0.25, 0.20)  # the HDD scenes' start pose

TARGET_MEDIAN = 1.05
TARGET_WORST = 1.10
SCALE = 1000  # CP-SAT time unit: 1 ms
SUBSOLVERS = ("lb_tree_search", "default_lp")  # the full-problem workers, in this order
TOLERANCE = 1e-6  # s, when checking the scheduler's own schedule against the model

# Hosts of the random scenes, where the HDD scenes put them: (position, footprint extent).
LID = ((0.0, 0.0, 0.026), (0.147, 0.1016))
HOLDER = ((-0.035, 0.0, 0.021), (0.032, 0.032))
PLATTER = ((-0.035, 0.0, 0.016), (0.095, 0.095))
ACTUATOR = ((0.04, 0.018, 0.018), (0.06, 0.034))
PCB = ((0.01, -0.005, 0.027), (0.1, 0.07))
CASE = ((0.0, 0.0, 0.0), (0.147, 0.1016))
# Screw kinds: label, host, z, footprint extent.
SCREW_KINDS = (("screw", LID, 0.027, 0.006),
               ("platter_holder_screw", HOLDER, 0.022, 0.005),
               ("actuator_screw", ACTUATOR, 0.020, 0.005),
               ("case_bottom_screw", PCB, 0.028, 0.006))
FIXED_PARTS = (("lid", LID), ("platter_holder", HOLDER), ("platter", PLATTER),
               ("actuator", ACTUATOR), ("pcb", PCB), ("case", CASE))
SCREW_INSET = 0.003  # screws stay this far inside their host's footprint
SCREW_GAP = 0.006    # preferred distance between two screws of one host
PLACEMENT_TRIES = 40


# -- instances ---------------------------------------------------------------------------------
def _place_screw(rng: random.Random, host: tuple[tuple[float, float, float], tuple[float, float]],
                 taken: list[tuple[float, float]]) -> tuple[float, float]:
    """A point inside the host's footprint, at least SCREW_GAP from the others if one is found."""
    (cx, cy, _), (ex, ey) = host
    hx, hy = ex / 2 - SCREW_INSET, ey / 2 - SCREW_INSET
    best, best_gap = (cx, cy), -1.0
    for _ in range(PLACEMENT_TRIES):
        p = (cx + rng.uniform(-hx, hx), cy + rng.uniform(-hy, hy))
        gap = min((math.dist(p, q) for q in taken), default=math.inf)
        if gap >= SCREW_GAP:
            return p
        if gap > best_gap:
            best, best_gap = p, gap
    return best


def random_scene(rng: random.Random, min_actions: int, max_actions: int) -> Scene:
    """An HDD-like, two-sided scene: one of each host part, a random number of each screw kind.

    Every part has two actions, so the part count is drawn from [min/2, max/2]; the screws are
    split over the four kinds (at least one each) and jittered inside their hosts' footprints,
    so the pack's rules link each screw to its host.
    """
    parts_total = rng.randint(math.ceil(min_actions / 2), max_actions // 2)
    screws = parts_total - len(FIXED_PARTS)
    cuts = sorted(rng.sample(range(1, screws), len(SCREW_KINDS) - 1))
    counts = [b - a for a, b in zip([0, *cuts], [*cuts, screws], strict=True)]
    parts = [PartInstance.make(label, label, position, extent) for label, (position, extent) in FIXED_PARTS]
    for (label, host, z, size), count in zip(SCREW_KINDS, counts, strict=True):
        taken: list[tuple[float, float]] = []
        for k in range(count):
            x, y = _place_screw(rng, host, taken)
            taken.append((x, y))
            parts.append(PartInstance.make(f"{label}_{k + 1}", label, (x, y, z), (size, size)))
    return Scene(tuple(parts), side="top", start=START, source="random")


def instances(pack: Pack, count: int, seed: int, min_actions: int, max_actions: int) -> list[tuple[str, Scene]]:
    """The four HDD scenes, then ``count`` random scenes from one seeded generator."""
    found = [(name, load_scene(SCENES_DIR / f"{name}.yaml", pack)) for name in HDD_SCENES]
    rng = random.Random(seed)
    found += [(f"random_{k:02d}", random_scene(rng, min_actions, max_actions)) for k in range(count)]
    return found


# -- the problem, from a run -------------------------------------------------------------------
@dataclass(frozen=True)
class Task:
    """Something that occupies one arm for a fixed time: an action, a flip, or a hold."""

    name: str
    arm: str
    part: str | None
    side: str | None
    duration: float  # s (simulated)
    start: float     # where the scheduler put it
    boxes: tuple[Box, ...]

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Hold:
    """A held operation: the holder's occupation is take + operation + release, rigidly."""

    occupation: str
    operation: str
    take: float
    release: float


@dataclass(frozen=True)
class Problem:
    name: str
    tasks: dict[str, Task]
    after: tuple[tuple[str, str, bool], ...]  # (a, b, tight): b starts when (tight) or after a ends
    holds: tuple[Hold, ...]
    conflicts: tuple[tuple[str, str], ...]    # must not overlap in time (shared workspace)
    actions: int                              # part actions (flips not counted)
    flips: int
    scheduler_makespan: float
    engine_bound: float                       # engine.quality's lower bound for the run


def sole_arms(cell: Cell) -> dict[str, str]:
    """capability -> the one arm that has it; raises if a capability is on several arms."""
    shared = {c: [a.name for a in cell.arms_with(c)] for c in cell.capabilities}
    several = {c: arms for c, arms in shared.items() if len(arms) != 1}
    if several:
        raise SystemExit(f"cell '{cell.name}' has capabilities on several arms ({several}); "
                         "this model fixes every task to one arm")
    return {c: arms[0] for c, arms in shared.items()}


def _carried_on(op: Task, release: Interval, chain: list[Interval], tasks: dict[str, Task]) -> Task:
    """The scheduler lets go once the operating arm has moved off the part (its next action of
    the job has ended): model the operation and that next action as one task the hold wraps."""
    if release.start - (op.start + op.duration) <= TOLERANCE:
        return op
    nxt = next((i for i in chain if abs(i.start - (op.start + op.duration)) <= TOLERANCE and i.arm == op.arm), None)
    if nxt is None or abs(release.start - nxt.end) > TOLERANCE:
        return op
    chain.remove(nxt)
    carried = tasks.pop(nxt.action)
    return replace(op, duration=op.duration + carried.duration, boxes=op.boxes + carried.boxes)


def run_scheduler(pack: Pack, cell: Cell, scene: Scene) -> RunResult:
    """One run with sequence-independent durations (no travel from the previous pose)."""
    executor = KinematicExecutor(KinematicSettings(include_travel=False))
    executor.setup(cell)
    run = Scheduler(pack, cell, executor).run(scene)
    if not run.complete or any(i.outcome != "success" for i in run.intervals):
        raise RuntimeError(f"the run did not finish cleanly:\n{run.summary()}")
    return run


def precedence_closure(tasks: dict[str, Task], after: Sequence[tuple[str, str, bool]]) -> dict[str, set[str]]:
    """For each task, every task the precedences keep from starting before it ends (a workspace
    conflict between two such tasks needs no constraint of its own)."""
    successors: dict[str, set[str]] = {name: set() for name in tasks}
    for a, b, _ in after:
        successors[a].add(b)
    order = TopologicalSorter({name: successors[name] for name in tasks}).static_order()
    reach: dict[str, set[str]] = {}
    for name in order:  # successors come first
        reach[name] = set().union(*({nxt} | reach[nxt] for nxt in successors[name]))
    return reach


def build_problem(name: str, pack: Pack, cell: Cell, scene: Scene, run: RunResult,
                  contiguous_jobs: bool) -> Problem:
    """The exact model's data, read off the run (durations, arms, edges) and the scene (boxes)."""
    arm_of = sole_arms(cell)
    factory = ActionFactory(pack, cell.bins)
    parts = {p.id: p for p in scene.instances}
    tasks: dict[str, Task] = {}
    pieces: dict[str, dict[Role, Interval]] = {}
    chains: dict[str, list[Interval]] = {}
    resolved: dict[str, Action] = {}
    flips: list[str] = []
    for iv in run.intervals:
        if iv.role.is_hold:
            pieces.setdefault(iv.held, {})[iv.role] = iv  # type: ignore[arg-type]
            continue
        if arm_of[iv.capability] != iv.arm:
            raise RuntimeError(f"{iv.action} ran on {iv.arm}, not on the arm with {iv.capability}")
        if iv.role is Role.REORIENT:  # the reorientation: separated in time from everything, so no boxes
            tasks[iv.action] = Task(iv.action, iv.arm, None, None, iv.duration, iv.start, ())
            flips.append(iv.action)
            continue
        part = parts[iv.part]
        action = factory.resolve(pack.templates[iv.template], part, iv.attempt)
        if action.id != iv.action:
            raise RuntimeError(f"rebuilt {action.id}, the run has {iv.action}")
        resolved[iv.action] = action
        boxes = action_boxes((action,), cell.arms[iv.arm].tool, cell.margin)
        tasks[iv.action] = Task(iv.action, iv.arm, iv.part, pack.side_of(part.label), iv.duration, iv.start, boxes)
        chains.setdefault(iv.part, []).append(iv)

    holds: list[Hold] = []
    occupation_of: dict[str, str] = {}  # part -> its holder occupation (first activity)
    for operation, got in pieces.items():
        op, take, release = tasks[operation], got[Role.TAKE_HOLD], got[Role.LET_GO]
        if arm_of[take.capability] != take.arm or take.arm == op.arm:
            raise RuntimeError(f"{operation}: held by {take.arm}, which the model cannot reproduce")
        op = tasks[operation] = _carried_on(op, release, chains[op.part], tasks)  # type: ignore[index]
        if abs(take.end - op.start) > TOLERANCE or abs(release.start - op.end) > TOLERANCE:
            raise RuntimeError(f"{operation}: the hold does not wrap the operation as modelled")
        boxes = action_boxes(factory.hold_pair(resolved[operation]), cell.arms[take.arm].tool, cell.margin)
        occupation = f"{operation}/occupation"
        tasks[occupation] = Task(occupation, take.arm, op.part, op.side,
                                 take.duration + op.duration + release.duration, take.start, boxes)
        holds.append(Hold(occupation, operation, take.duration, release.duration))
        occupation_of[op.part] = occupation  # type: ignore[index]

    after: list[tuple[str, str, bool]] = []
    for chain in chains.values():
        chain.sort(key=lambda i: i.start)
        for a, b in itertools.pairwise(chain):
            after.append((a.action, b.action, contiguous_jobs and a.capability == b.capability))
    for edge in run.edges:
        last = chains[edge.source][-1].action
        after.append((last, chains[edge.target][0].action, False))
        if edge.target in occupation_of:
            after.append((last, occupation_of[edge.target], False))
    if len(flips) > 1:
        raise RuntimeError("more than one reorientation: not modelled")
    first_side = scene.side or pack.layers[0].side
    for flip in flips:
        for task in tasks.values():
            if task.side is not None:
                after.append((task.name, flip, False) if task.side == first_side else (flip, task.name, False))

    ordered = precedence_closure(tasks, after)
    wrapped = {h.operation: tasks[h.occupation].arm for h in holds}  # operation -> its holder's arm

    def implied(a: str, b: str) -> bool:
        """Kept apart anyway: by precedences, or because one lies inside a hold on the other's arm."""
        return (b in ordered[a] or a in ordered[b]
                or wrapped.get(a) == tasks[b].arm or wrapped.get(b) == tasks[a].arm)

    names = sorted(t for t in tasks if tasks[t].boxes)
    conflicts = tuple((a, b) for i, a in enumerate(names) for b in names[i + 1:]
                      if tasks[a].arm != tasks[b].arm and tasks[a].part != tasks[b].part
                      and any_overlap(tasks[a].boxes, tasks[b].boxes) and not implied(a, b))
    bound = measure_quality(run.intervals, run.edges, cell).lower_bound
    return Problem(name, tasks, tuple(after), tuple(holds), conflicts,
                   sum(len(c) for c in chains.values()), len(flips), run.makespan, bound)


def schedule_violations(problem: Problem, reserve_operator: bool) -> list[str]:
    """Where the scheduler's own schedule breaks the model (empty: the model admits it)."""
    tasks, found = problem.tasks, []
    for a, b, tight in problem.after:
        gap = tasks[b].start - tasks[a].end
        if gap < -TOLERANCE or (tight and gap > TOLERANCE):
            found.append(f"{b} starts {gap:+.3f} s after {a} ends")
    for hold in problem.holds:
        shift = tasks[hold.occupation].start - (tasks[hold.operation].start - hold.take)
        if abs(shift) > TOLERANCE:
            found.append(f"{hold.occupation} is off by {shift:+.3f} s")
    spans: dict[str, list[tuple[float, float, str]]] = {}
    for task in tasks.values():
        spans.setdefault(task.arm, []).append((task.start, task.end, task.name))
    if reserve_operator:
        for hold in problem.holds:
            op = tasks[hold.operation]
            spans[op.arm].append((op.start - hold.take, op.start, f"{hold.operation}/reserved"))
    for arm, items in spans.items():
        items.sort()
        for (_, end, a), (start, _, b) in itertools.pairwise(items):
            if start < end - TOLERANCE:
                found.append(f"{a} and {b} overlap on {arm}")
    for a, b in problem.conflicts:
        x, y = tasks[a], tasks[b]
        if x.start < y.end - TOLERANCE and y.start < x.end - TOLERANCE:
            found.append(f"{a} and {b} share workspace and overlap in time")
    return found


# -- the exact model ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Solution:
    status: str
    best: float | None   # s: the best makespan found
    bound: float         # s: the best proven lower bound
    seconds: float       # solver wall time

    @property
    def optimal(self) -> bool:
        return self.status == "OPTIMAL"


def _ticks(seconds: float) -> int:
    return round(seconds * SCALE)


def solve(problem: Problem, time_limit: float, workers: int, seed: int, reserve_operator: bool) -> Solution:
    """Minimise the makespan of ``problem`` with CP-SAT (durations rounded to 1 ms)."""
    model = cp_model.CpModel()
    tasks = problem.tasks
    holds = {h.occupation: h for h in problem.holds}
    size = {n: _ticks(t.duration) for n, t in tasks.items() if n not in holds}
    for h in problem.holds:  # the parts, rounded one by one, so the occupation wraps the operation
        size[h.occupation] = _ticks(h.take) + size[h.operation] + _ticks(h.release)
    horizon = sum(size.values())
    start: dict[str, Any] = {}
    interval: dict[str, Any] = {}
    for name, ticks in size.items():
        if name not in holds:
            start[name] = model.new_int_var(0, horizon, name)
            interval[name] = model.new_fixed_size_interval_var(start[name], ticks, name)
            model.add_hint(start[name], _ticks(tasks[name].start))
    per_arm: dict[str, list[Any]] = {}
    for h in problem.holds:
        op_start, take = start[h.operation], _ticks(h.take)
        model.add(op_start >= take)
        start[h.occupation] = op_start - take
        interval[h.occupation] = model.new_fixed_size_interval_var(op_start - take, size[h.occupation],
                                                                   h.occupation)
        if reserve_operator:  # the operating arm waits while the other arm takes hold
            per_arm.setdefault(tasks[h.operation].arm, []).append(
                model.new_fixed_size_interval_var(op_start - take, take, f"{h.operation}/reserved"))
    for name, task in tasks.items():
        per_arm.setdefault(task.arm, []).append(interval[name])
    for items in per_arm.values():
        model.add_no_overlap(items)
    for a, b in problem.conflicts:
        model.add_no_overlap([interval[a], interval[b]])
    for a, b, tight in problem.after:
        if tight:
            model.add(start[b] == start[a] + size[a])
        else:
            model.add(start[b] >= start[a] + size[a])
    makespan = model.new_int_var(0, horizon, "makespan")
    for name in tasks:
        model.add(makespan >= start[name] + size[name])
    model.minimize(makespan)

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit
    solver.parameters.num_workers = workers
    # on these models lb_tree_search raises the lower bound far faster than default_lp (which,
    # with 2 workers, would otherwise be the only full-problem worker); default_lp finds solutions
    solver.parameters.subsolvers.extend(SUBSOLVERS)
    solver.parameters.random_seed = seed
    status = solver.solve(model)
    found = status in (cp_model.OPTIMAL, cp_model.FEASIBLE)
    return Solution(solver.status_name(status), solver.objective_value / SCALE if found else None,
                    solver.best_objective_bound / SCALE, solver.wall_time)


# -- report ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Row:
    problem: Problem
    solution: Solution
    violations: tuple[str, ...]

    @property
    def ratio(self) -> float | None:
        best = self.solution.best
        return self.problem.scheduler_makespan / best if best else None

    @property
    def ratio_to_bound(self) -> float | None:
        bound = self.solution.bound
        return self.problem.scheduler_makespan / bound if bound > 0 else None


def print_header(cell: Cell, args: argparse.Namespace) -> None:
    """What is compared, and where the model and the scheduler differ."""
    mapping = ", ".join(f"{c} -> {a}" for c, a in sorted(sole_arms(cell).items()))
    jobs = (["  * --job-gaps: the model lets a part's same-arm actions have gaps (next start >= previous",
             "    end), so the arm may slip other work in between (e.g. unscrew the next screw before",
             "    dropping the last one, which the screw held on the bit rules out); the scheduler runs",
             "    such a job back to back;"]
            if args.job_gaps else
            ["  * a part's same-arm actions (one scheduler job: unscrew, then drop the screw held on the",
             "    bit) run back to back in both (--job-gaps relaxes that in the model);"])
    grip = (["  * the operating arm waits while the other arm takes hold, in both (--reserve-operator);"]
            if args.reserve_operator else
            ["  * the model lets the operating arm work while the other arm takes hold; the scheduler",
             "    reserves it from the take's start (--reserve-operator makes the model do so);"])
    lines = [
        (f"eGRAP schedule optimality: pack {PACK}, cell '{cell.name}', seed {args.seed}, "
         f"{args.instances} random instances of {args.min_actions}-{args.max_actions} actions"),
        (f"CP-SAT (OR-Tools {_ortools_version()}): {args.time_limit:g} s and {args.workers} workers per "
         f"solve ({' + '.join(SUBSOLVERS)}), durations rounded to 1 ms"),
        "",
        "All times are SIMULATED by the kinematic executor (include_travel=False: a duration does not",
        "depend on where the arm comes from); none is measured, except the solver's and the total wall time.",
        f"Every capability is on exactly one arm of this cell ({mapping}),",
        "so each task is fixed to that arm. Random instances are two-sided, like full_teardown: lid side,",
        "flip, case-bottom side. The flip is one manipulation task after everything of the top side",
        "(holds included) and before everything of the bottom side; it has no workspace box, as",
        "nothing can overlap it in time.",
        "",
        "Where the model and the scheduler differ:",
        "  * the scheduler is a greedy, non-delay dispatcher: at each decision it takes the best ready",
        "    action by class priority, retries, critical path and short move (the pack's priorities and",
        "    tie-breaks); the model keeps only the hard constraints and may order or delay anything;",
        "  * workspaces: the scheduler keeps a whole job's boxes (e.g. unscrew + drop) clear for the",
        "    whole job; the model keeps each action's own box clear during that action only;",
        *jobs,
        *grip,
        "  * both keep the holding arm's take/hold/release boxes clear of other work (the scheduler for",
        "    the whole job, the model per interval); the 'sched ok' column says whether the scheduler's",
        "    own schedule meets every constraint of the model (if not, the model is stricter somewhere,",
        "    the ratio could drop below 1, and the run fails).",
        "So the model is a relaxation of what the scheduler may do, and the ratio is an upper bound of",
        "what the scheduler loses against any schedule that obeys the same rules.",
        "",
    ]
    print("\n".join(lines))


def _ortools_version() -> str:
    import ortools
    return getattr(ortools, "__version__", "?")


def _fmt(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def print_table(rows: list[Row]) -> None:
    header = (f"{'instance':<14} {'actions':>7} {'sched s':>8} {'CP-SAT s':>8} {'bound s':>8} "
              f"{'status':<9} {'ratio':>6} {'r/bound':>7} {'eng LB':>7} {'solve s':>7} {'sched ok':>8}")
    print(header)
    print("-" * len(header))
    for r in rows:
        p, s = r.problem, r.solution
        actions = f"{p.actions}{'+f' if p.flips else ''}"
        print(f"{p.name:<14} {actions:>7} {p.scheduler_makespan:>8.1f} {_fmt(s.best):>8} {s.bound:>8.1f} "
              f"{s.status:<9} {_fmt(r.ratio, '.3f'):>6} {_fmt(r.ratio_to_bound, '.3f'):>7} "
              f"{p.engine_bound:>7.1f} {s.seconds:>7.2f} {'yes' if not r.violations else 'NO':>8}")
    print()
    print("actions   part actions (+f: plus the flip); holds are not counted")
    print("sched s   the scheduler's makespan; CP-SAT s: the best makespan the solver found")
    print("bound s   the solver's proven lower bound (= CP-SAT s when the status is OPTIMAL)")
    print("ratio     sched / CP-SAT; r/bound: sched / bound (the ratio can be no worse than this)")
    print("eng LB    engine.quality.measure_quality's lower bound for the same run")


def print_summary(rows: list[Row]) -> None:
    """Median, p90 (nearest rank) and worst ratio, per group and overall, against the targets."""
    groups = {"HDD scenes": [r for r in rows if not r.problem.name.startswith("random_")],
              "random": [r for r in rows if r.problem.name.startswith("random_")],
              "all": rows}
    print(f"\nRatio scheduler / CP-SAT (targets: median <= {TARGET_MEDIAN:.2f}, worst <= {TARGET_WORST:.2f})")
    for label, group in groups.items():
        ratios = [r.ratio for r in group if r.ratio is not None]
        if not ratios:
            continue
        median, p90, worst = statistics.median(ratios), nearest_rank(ratios, 0.9), max(ratios)
        print(f"  {label:<11} n={len(ratios):<3} median {median:.3f} "
              f"[{'met' if median <= TARGET_MEDIAN else 'MISSED'}]   p90 {p90:.3f}   worst {worst:.3f} "
              f"[{'met' if worst <= TARGET_WORST else 'MISSED'}]")
    unproven = [r for r in rows if not r.solution.optimal]
    print(f"\nProved optimal: {len(rows) - len(unproven)} of {len(rows)}")
    to_bound = [r.ratio_to_bound for r in rows if r.ratio_to_bound is not None]
    if unproven and to_bound:
        print(f"  against the best bound instead (pessimistic): median {statistics.median(to_bound):.3f}   "
              f"p90 {nearest_rank(to_bound, 0.9):.3f}   worst {max(to_bound):.3f}")
    below = [r for r in rows if r.ratio is not None and r.ratio < 1 - 1e-3 and not r.solution.optimal]
    for r in below:
        print(f"  {r.problem.name}: ratio {r.ratio:.4f} < 1: CP-SAT's best so far is worse than the "
              f"scheduler's schedule (not proven optimal within the time limit)")


def row_failures(row: Row) -> list[str]:
    """The checks one instance breaks: the model must admit the scheduler's schedule, be solvable,
    and its proven optimum lie between engine.quality's lower bound and the scheduler's makespan."""
    p, s, found = row.problem, row.solution, []
    slack = 1e-3 * p.scheduler_makespan  # durations are rounded to 1 ms in the model
    if row.violations:
        found.append(f"{p.name}: the scheduler's schedule breaks the model in {len(row.violations)} "
                     f"place(s), e.g. {row.violations[0]}")
    if s.status in ("MODEL_INVALID", "INFEASIBLE"):
        found.append(f"{p.name}: CP-SAT says {s.status}, though the scheduler found a schedule")
    if s.optimal and s.best is not None and s.best > p.scheduler_makespan + slack and not row.violations:
        found.append(f"{p.name}: proven optimum {s.best:.3f} s above the scheduler's {p.scheduler_makespan:.3f} s, "
                     "though the model admits the scheduler's schedule")
    if s.optimal and s.best is not None and s.best < p.engine_bound - slack:
        found.append(f"{p.name}: proven optimum {s.best:.3f} s below engine.quality's lower bound "
                     f"{p.engine_bound:.3f} s")
    return found


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="seed of the random instances (default: %(default)s)")
    parser.add_argument("--instances", type=int, default=50,
                        help="random instances besides the four HDD scenes (default: %(default)s)")
    parser.add_argument("--min-actions", type=int, default=30, help="(default: %(default)s)")
    parser.add_argument("--max-actions", type=int, default=100, help="(default: %(default)s)")
    parser.add_argument("--time-limit", type=float, default=10.0,
                        help="CP-SAT seconds per instance (default: %(default)s)")
    parser.add_argument("--workers", type=int, default=2, help="CP-SAT workers (default: %(default)s)")
    parser.add_argument("--job-gaps", action="store_true",
                        help="let a part's consecutive same-arm actions have gaps (next start >= previous "
                             "end) instead of running back to back as in the scheduler")
    parser.add_argument("--reserve-operator", action="store_true",
                        help="the operating arm waits while the other arm takes hold, as in the scheduler")
    parser.add_argument("--smoke", action="store_true",
                        help=f"{SMOKE_HELP} (--instances 2 --min-actions 20 --max-actions 40 --time-limit 0.5)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.instances, args.min_actions, args.max_actions, args.time_limit = 2, 20, 40, 0.5
    if args.instances < 0:
        parser.error("--instances must be 0 or more")
    if args.min_actions < 2 * (len(FIXED_PARTS) + len(SCREW_KINDS)) or args.max_actions < args.min_actions + 1:
        parser.error(f"need {2 * (len(FIXED_PARTS) + len(SCREW_KINDS))} <= --min-actions < --max-actions")
    if args.time_limit <= 0 or args.workers < 1:
        parser.error("--time-limit must be positive and --workers at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if ORTOOLS_MISSING:
        print(f"bench_schedule_optimality: SKIPPED, no figures: OR-Tools is not installed ({ORTOOLS_MISSING}), "
              "so there is no exact model to compare with; install it (pip install -e '.[test]') and run again.")
        return 0
    wall = time.perf_counter()
    pack, cell = load_pack(PACK), load_cell()
    print_header(cell, args)
    rows, failures = [], []
    for name, scene in instances(pack, args.instances, args.seed, args.min_actions, args.max_actions):
        try:
            run = run_scheduler(pack, cell, scene)
            problem = build_problem(name, pack, cell, scene, run, not args.job_gaps)
        except RuntimeError as exc:  # the run failed, or the model cannot be read off it
            failures.append(f"{name}: {exc}")
            continue
        solution = solve(problem, args.time_limit, args.workers, args.seed, args.reserve_operator)
        rows.append(Row(problem, solution, tuple(schedule_violations(problem, args.reserve_operator))))
    print_table(rows)
    print_summary(rows)
    print(f"\nTotal wall time {time.perf_counter() - wall:.1f} s (measured; the makespans are simulated)")
    return finish(failures + [f for row in rows for f in row_failures(row)])


if __name__ == "__main__":
    sys.exit(main())
