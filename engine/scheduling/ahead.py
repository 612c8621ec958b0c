"""Tools ahead of need: an arm the decision leaves idle changes now to the tool its likely next job needs.

The scheduler puts a tool change in front of the job it is for (``Decisions.with_tool_change``),
so an arm that idles while the other works, then changes tool once its part is ready, changes on
the critical path. Here an arm the decision gives nothing looks at what it will most likely do
next, the way the decisions will choose it:

1. of each part under way (the other arms' jobs, running or decided now), the first later action
   of its chain the arm can take part in (operate, or hold for), the fewest actions away first: a
   part waiting out a dwell or a heat soak on the other arm, whose next step is this arm's;
2. else, of the parts held back only by parts under way and the ready parts the arm could run but
   for the space they need now, the one the queue ranks first (``Decisions.part_key``).

Where that work needs a rack tool other than the one the arm carries, the arm changes tool now, as
a job of its own for no part (nothing is done to a part before its rules allow it). It changes only
where that delays nothing: no other arm can mount the tool (so it is never needed there), the arm
is not kept for a time window, and the change's move to the rack is clear of every reserved space
and of where the other arms stand (``Reservations.clear_alone``). A change that fails leaves the
arm its old tool, and that arm makes no change to that tool ahead again: the job changes tool
itself when it starts.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence

from engine.actions.factory import Action, ActionFactory
from engine.actions.roles import Role
from engine.pack.model import Template
from engine.scheduling.reservations import Reservations
from engine.scheduling.state import RunState, Start

Need = tuple[str | None, str]  # the tool a job needs (None: none) and the capability it works with


class ToolsAhead:
    """The tool changes idle arms make ahead of their likely next jobs."""

    def __init__(self, state: RunState, reservations: Reservations, factory: ActionFactory,
                 part_key: Callable[[str], tuple[int, ...]]):
        """``part_key``: the queue's key of a part, best first (``Decisions.part_key``)."""
        self.state, self.reservations, self.factory, self.part_key = state, reservations, factory, part_key

    def has_rack(self, arm: str) -> bool:
        """Whether the cell's rack has a tool ``arm`` can mount (else it never changes tool)."""
        return any(self.state.cell.can_mount(arm, tool) for tool in self.state.cell.tool_slots())

    def changes(self, idle: Mapping[str, Sequence[str]], decided: Sequence[Start]) -> list[Start]:
        """The changes the free arms this decision gives nothing make now: ``idle`` maps each to the
        ready parts it could run but for the space they need; ``decided``: this decision's starts."""
        state, reservations = self.state, self.reservations
        taken = [*reservations.busy(claims=False), *(box for start in decided for box in start.boxes)]
        moving = {a for start in decided for a in (start.arm, start.holder) if a}
        later = reservations.deferred_space(decided, "")
        changes = []
        for arm in sorted(idle):
            need = None if arm in state.kept_for else self.likely_need(arm, decided, idle[arm])
            if need is None:
                continue
            tool, capability = need
            if tool is None or tool == state.tools[arm] or (arm, tool) in state.jammed \
                    or not state.cell.can_mount(arm, tool) \
                    or any(state.cell.can_mount(other, tool) for other in state.arms if other != arm):
                continue
            change = self.factory.ahead_change(arm, tool, capability)
            spaces = reservations.clear_alone(arm, change, change.target, taken, moving, later)
            if spaces is not None:
                changes.append(Start(arm, None, (change,), None, spaces))
                taken.extend(box for space in spaces for box in space)
                moving.add(arm)
        return changes

    def likely_need(self, arm: str, decided: Sequence[Start], waiting: Iterable[str] = ()) -> Need | None:
        """The tool ``arm``'s likely next job needs (None in it: no tool) and the capability it works
        with there; None when there is no such job. ``waiting``: the ready parts it could run but for
        the space they need."""
        state = self.state
        under_way = {job.part: job.actions for job in (*state.running.values(), *state.holding.values())
                     if job.part is not None}
        under_way |= {start.part: start.actions for start in decided if start.part is not None}
        later = sorted(found for part_id, actions in under_way.items()
                       if (found := self._later(arm, part_id, actions)) is not None)
        if later:
            return later[0][2]
        pool = sorted({*waiting, *self._held_back_by(set(under_way))}, key=lambda p: (self.part_key(p), p))
        for part_id in pool:
            progress = state.progress.get(part_id)
            chain = state.pack.labels[state.graph.instance(part_id).label].actions
            need = self._needs(arm, state.pack.templates[progress.template(chain) if progress else chain[0]])
            if need is not None:
                return need
        return None

    def _later(self, arm: str, part_id: str, actions: tuple[Action, ...]) -> tuple[int, str, Need] | None:
        """The first action of the part's chain after its job under way (``actions``) that ``arm``
        can take part in: how many actions away it is, the part, what it needs there."""
        state = self.state
        progress = state.progress.get(part_id)
        if progress is None:
            return None
        chain = state.pack.labels[state.graph.instance(part_id).label].actions
        after = progress.index + sum(1 for action in actions if action.role is Role.OPERATE)
        for steps, name in enumerate(chain[after:]):
            need = self._needs(arm, state.pack.templates[name])
            if need is not None:
                return steps, part_id, need
        return None

    def _held_back_by(self, under_way: set[str]) -> Iterable[str]:
        """The parts not ready whose every part that must go first is under way."""
        graph = self.state.graph
        for part in graph.instances():
            if part.id in graph.ready or part.id in under_way:
                continue
            blockers = graph.predecessors(part.id)
            if blockers and all(edge.source in under_way for edge in blockers):
                yield part.id

    def _needs(self, arm: str, template: Template) -> Need | None:
        """The tool and the capability ``arm`` needs to take part in ``template`` (operate it, or hold
        for it); None when it can take no part in it."""
        capabilities = self.state.arms[arm].capabilities
        if template.capability in capabilities:
            return template.tool, template.capability
        if template.hold is not None and template.hold.capability in capabilities:
            return template.hold.tool, template.hold.capability
        return None
