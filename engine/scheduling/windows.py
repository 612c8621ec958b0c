"""Time windows kept (pack format 3 ``within``): from the start of the job that opens a part's
window to the start of the action that must follow within it, one arm that can run that action is
kept for the part and given no other work."""
from __future__ import annotations

from collections.abc import Iterable

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.pack.model import Window
from engine.scheduling.state import RunState, Start

Span = tuple[int, int, Window]  # (index of the opening action, index of the windowed one, the window)


class Windows:
    """The windows of the run's parts and the arms kept for them (``RunState.kept_for``)."""

    def __init__(self, state: RunState):
        self.state = state
        self.spans = {label: state.pack.windows(label) for label in state.pack.labels}
        self.any = any(self.spans.values())  # a pack without windows pays nothing

    def _done_by(self, part_id: str, job: Iterable[Action]) -> range:
        """The indices in the part's chain of the actions ``job`` runs (tool changes are not in it)."""
        first = self.state.progress[part_id].index
        return range(first, first + sum(1 for action in job if action.role is Role.OPERATE))

    def opened(self, part_id: str, job: Iterable[Action]) -> Span | None:
        """The first window of the part that ``job`` opens and leaves open (the action that must
        follow within it comes in a later job), or None."""
        if not self.any:
            return None
        done = self._done_by(part_id, job)
        label = self.state.graph.instance(part_id).label
        return next((span for span in self.spans[label] if span[0] in done and span[1] not in done), None)

    def keeper(self, part_id: str, span: Span, arm: str, holder: str | None, spare: Iterable[str]) -> str | None:
        """The arm to keep for the window ``span`` of a job of ``arm`` (held by ``holder``) on
        ``part_id``: that arm or its holder where it can run the windowed action, else the first of
        the ``spare`` arms (idle and not yet given work) that can; None when none can, so the job waits."""
        label = self.state.graph.instance(part_id).label
        capability = self.state.pack.templates[self.state.pack.labels[label].actions[span[1]]].capability
        arms = self.state.arms
        return next((a for a in (arm, holder, *spare)
                     if a is not None and self.may_take(a, part_id) and capability in arms[a].capabilities), None)

    def may_take(self, arm: str, part_id: str) -> bool:
        """Whether ``arm`` may work on ``part_id``: it is kept for no window, or for that part's."""
        return self.state.kept_for.get(arm, part_id) == part_id

    def started(self, start: Start) -> None:
        """A job starts: the arm it keeps is kept for its part; a job that runs a windowed action of
        its part gives back the arms kept for it."""
        part = start.part
        if part is None or not self.any:
            return
        done = self._done_by(part, start.actions)
        label = self.state.graph.instance(part).label
        if any(span[1] in done for span in self.spans[label]):
            for arm in [a for a, kept in self.state.kept_for.items() if kept == part]:
                del self.state.kept_for[arm]
        if start.keeps is not None:
            self.state.kept_for[start.keeps] = part

    def tidy(self) -> None:
        """Give back the arms kept for parts that wait no more: no job works on the part and it is
        not ready, blocked, or out of its windows (the job that was to open one failed)."""
        state = self.state
        working = state.worked_on()
        for arm, part in list(state.kept_for.items()):
            if part in working:
                continue
            if part not in state.graph.ready or part in state.blocked or not self._is_open(part):
                del state.kept_for[arm]

    def _is_open(self, part_id: str) -> bool:
        """Whether the part's next action lies inside one of its windows (after its opening action)."""
        index = self.state.progress[part_id].index
        label = self.state.graph.instance(part_id).label
        return any(opening < index <= end for opening, end, _ in self.spans[label])
