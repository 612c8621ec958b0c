"""A planned order: the scheduler's own decisions, searched by rollouts on a motion model.

``plan_order`` searches it before a run of a known scene (the pilot method with a beam);
``PlannedOrder`` is what the scheduler then follows. Safety never depends on the plan.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from engine.cell.model import Cell
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.records import RunResult
from engine.scene.model import Scene
from engine.scheduling.decisions import Order
from engine.scheduling.scheduler import Scheduler

ALTERNATIVES = 6  # later jobs a step of the search tries in place of a rollout's own next one
MAX_ROLLOUTS = 400  # rollouts one plan may take (the plain search of a 30-part HDD scene takes about 170)
MAX_WIDTH = 8  # rollouts the beam keeps at most
MAX_PARTS = 150  # scenes with more parts are not planned: each rollout runs the whole scene


@dataclass(frozen=True)
class PlannedOrder:
    """The order to follow, and what the search found on the model (simulated seconds).

    ``ranks``: a rank per (arm, part), the order the best rollout started its jobs in, which the
    scheduler follows (``Scheduler(order=...)``): at each decision the ready job ranked first goes
    first where its space is clear, and the scheduler's own rules decide the rest. Safety never
    depends on the plan: every start still passes the scheduler's workspace, precedence and hold
    checks, whatever the order says. The makespans here are the model's (simulated); on another
    executor the plan is a good order, not a promise.
    """

    ranks: Order
    unplanned: float  # the model's makespan of the scheduler's own run, no plan followed
    planned: float    # the model's makespan following ``ranks``
    rollouts: int
    width: int = 1    # the beam's width

    @property
    def gain(self) -> float:
        """How much shorter the planned rollout is, as a share of the unplanned one."""
        return 1.0 - self.planned / self.unplanned if self.unplanned > 0 else 0.0


def ranks_of(started: Iterable[tuple[str, str]]) -> dict[tuple[str, str], int]:
    """The rank of each part's first job (arm, part), in the order they started."""
    ranks: dict[tuple[str, str], int] = {}
    seen: set[str] = set()
    for arm, part in started:
        if part not in seen:
            seen.add(part)
            ranks[(arm, part)] = len(ranks)
    return ranks


def plan_order(pack: Pack, cell: Cell, scene: Scene, model: Callable[[], Executor], *,
               alternatives: int = ALTERNATIVES, max_rollouts: int = MAX_ROLLOUTS,
               width: int | None = None, progress: Callable[[int, int], None] | None = None) -> PlannedOrder | None:
    """Search the order to follow for ``scene`` in the run's ``pack`` and ``cell``; ``model`` makes a
    fresh, set-up executor per rollout.

    It runs the scheduler on the *model* (an executor that simulates the cell, such as the kinematic
    executor, fault-free) and improves its choices one decision at a time, the pilot method with a
    beam. It keeps a few complete rollouts (the beam): with the first ``k`` jobs of each fixed, it
    tries each of its next few jobs (on either arm) as job ``k + 1`` and lets the scheduler decide the
    rest on its own. The beam then holds the plain pilot's own best (the shortest rollout of its
    lead's tries, or the lead itself) and the shortest of all the others. A beam of one is the plain
    pilot method; since the wider beam walks the plain path too, it never ends later where the budget
    lets it finish, and it follows detours that pay only after two or three changed decisions (a
    component lifted between two screws near it).

    ``alternatives``: how many later jobs a step of the search tries in place of a rollout's own next
    one; ``max_rollouts``: the budget, which bounds the search, so planning time grows with the scene
    only up to that bound. ``width`` is the beam's (None: as wide as the rollout budget allows, up to
    ``MAX_WIDTH``, see ``beam_width``). Only complete rollouts count: a plan never trades finishing
    for speed. A scene the model cannot finish gets an empty plan (the scheduler decides alone); one
    of more than MAX_PARTS parts none at all (None), with no rollout run. ``progress(done, budget)``
    is told after every rollout. The budget is counted in rollouts, never in seconds: the same input
    plans the same order on any machine."""
    if len(scene.instances) > MAX_PARTS:
        return None
    rollouts = 0

    def rollout(order: Order) -> RunResult:
        nonlocal rollouts
        rollouts += 1
        with model() as executor:
            run = Scheduler(pack, cell, executor, order=order).run(scene)
        if progress is not None:
            progress(rollouts, max_rollouts)
        return run

    unplanned = rollout({})
    if not unplanned.complete:
        return PlannedOrder({}, unplanned.makespan, unplanned.makespan, rollouts)
    own = list(ranks_of(unplanned.started))
    jobs = len(own)  # every complete rollout starts the same parts
    tries = [len(_alternatives(own, fixed, cell, pack, scene, alternatives)) for fixed in range(jobs)]
    beam = width or beam_width(tries, max_rollouts)
    lead, kept = unplanned, [unplanned]  # lead: the plain pilot's own best, always kept
    for fixed in range(jobs):
        if rollouts >= max_rollouts:
            break
        found = {_key(run): run for run in kept}
        next_lead = lead
        for run in kept:
            starts = list(ranks_of(run.started))
            for job in _alternatives(starts, fixed, cell, pack, scene, alternatives):
                if rollouts >= max_rollouts:
                    break
                tried = rollout(ranks_of([*starts[:fixed], job]))
                if not tried.complete:
                    continue
                found.setdefault(_key(tried), tried)
                if run is lead and tried.makespan < next_lead.makespan:
                    next_lead = tried
        lead, lead_key = next_lead, _key(next_lead)
        others = sorted((run for key, run in found.items() if key != lead_key), key=lambda run: run.makespan)
        kept = [lead, *others[:beam - 1]]  # sorted is stable: of equal rollouts the older stays
    best = min(kept, key=lambda run: run.makespan)
    return PlannedOrder(ranks_of(best.started), unplanned.makespan, best.makespan, rollouts, beam)


def _key(run: RunResult) -> tuple[tuple[str, str], ...]:
    """A rollout's order: its parts' first jobs as they started."""
    return tuple(ranks_of(run.started))


def beam_width(tries: Sequence[int], max_rollouts: int) -> int:
    """The widest beam, up to MAX_WIDTH, whose search fits ``max_rollouts``: ``tries`` is how many
    jobs a kept rollout tries at each step (as the scheduler's own rollout has them: fewer near its
    end, and a part only one arm can take has no other arm to try). Nothing to try: a beam of one."""
    per_rollout = sum(tries)
    if per_rollout == 0:
        return 1
    return max(1, min(MAX_WIDTH, max_rollouts // per_rollout))


def _alternatives(starts: Sequence[tuple[str, str]], fixed: int, cell: Cell, pack: Pack, scene: Scene,
                  alternatives: int) -> list[tuple[str, str]]:
    """The jobs to try as the next one after the first ``fixed``: the best run's next few jobs after
    its own next one, and its own next part on another arm that can start it."""
    arm, part = starts[fixed]
    label = next(p.label for p in scene.instances if p.id == part)
    capability = pack.templates[pack.labels[label].actions[0]].capability
    others = [(a, part) for a, spec in cell.arms.items() if a != arm and capability in spec.capabilities]
    return [*starts[fixed + 1:fixed + 1 + alternatives], *others]
