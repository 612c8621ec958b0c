"""Time windows kept (pack format 3 ``within``): from the start of the job that opens a part's
window (on the part itself, or on a related part the graph puts before it) to the start of the
action that must follow within it, one arm that can run that action is kept for the window and
given no work but that of the two parts."""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

from engine.actions.factory import Action
from engine.actions.roles import Role
from engine.scheduling.state import Kept, RunState, Start


class Windows:
    """The windows of the run's parts and the arms kept for them (``RunState.kept_for``)."""

    def __init__(self, state: RunState):
        self.state = state
        pack = state.pack
        self.own = {label: pack.windows(label) for label in pack.labels}
        self.related: dict[str, list[tuple[str, int]]] = {}  # opening template -> (label, windowed index)
        for label in pack.labels:
            for end, window in pack.related_windows(label):
                self.related.setdefault(window.after, []).append((label, end))
        self.any = any(self.own.values()) or bool(self.related)  # a pack without windows pays nothing

    def _done_by(self, part_id: str, job: Iterable[Action]) -> range:
        """The indices in the part's chain of the actions ``job`` runs (tool changes are not in it)."""
        first = self.state.progress[part_id].index
        return range(first, first + sum(1 for action in job if action.role is Role.OPERATE))

    def opened(self, part_id: str, job: Iterable[Action]) -> Kept | None:
        """The first window that ``job`` (on ``part_id``) opens and leaves open: one of the part's own
        whose windowed action comes in a later job, else one of a part the graph puts after it (the
        first by id); its ``arm`` is still to be chosen (``keeper``). None when it opens none."""
        if not self.any:
            return None
        done = self._done_by(part_id, job)
        label = self.state.graph.instance(part_id).label
        chain = self.state.pack.labels[label].actions
        own = next((span for span in self.own[label] if span[0] in done and span[1] not in done), None)
        if own is not None:
            return Kept("", part_id, part_id, own[0], own[1])
        return next(self._related(part_id, [(i, chain[i]) for i in done]), None)

    def _related(self, opener: str, run: list[tuple[int, str]]) -> Iterator[Kept]:
        """The windows that the actions ``run`` (index, template) of ``opener`` open on the parts the
        graph puts after it, by part id."""
        graph = self.state.graph
        for index, template in run:
            for label, end in self.related.get(template, ()):
                for part in sorted((p for p in graph.instances() if p.label == label), key=lambda p: p.id):
                    if any(edge.source == opener for edge in graph.predecessors(part.id)):
                        yield Kept("", part.id, opener, index, end)

    def keeper(self, kept: Kept, arm: str, holder: str | None, spare: Iterable[str]) -> str | None:
        """The arm to keep for the window ``kept`` opened by a job of ``arm`` (held by ``holder``): that
        arm or its holder where it can run the windowed action, else the first of the ``spare`` arms
        (idle and not yet given work) that can, each kept for no other window; None when none can,
        so the job waits."""
        pack, state = self.state.pack, self.state
        capability = pack.templates[pack.labels[state.graph.instance(kept.part).label].actions[kept.end]].capability
        parts = (kept.part, kept.opener)
        return next((a for a in (arm, holder, *spare) if a is not None and capability in state.arms[a].capabilities
                     and (a not in state.kept_for or (state.kept_for[a].part, state.kept_for[a].opener) == parts)),
                    None)

    def started(self, start: Start) -> None:
        """A job starts: the arm it keeps is kept for its window; a job that runs a windowed action
        gives back the arm kept for it."""
        part = start.part
        if part is None or not self.any:
            return
        done = self._done_by(part, start.actions)
        for arm, kept in list(self.state.kept_for.items()):
            if kept.part == part and kept.end in done:
                del self.state.kept_for[arm]
        if start.keeps is not None:
            self.state.kept_for[start.keeps.arm] = start.keeps

    def tidy(self) -> None:
        """Give back the arms kept for windows that wait no more: while no job works on either part,
        a window stays kept only where its opening action has run, its windowed action is still to
        come, neither part is blocked and the part is ready or waits for its opener (still there)."""
        state = self.state
        working = state.worked_on()
        for arm, kept in list(state.kept_for.items()):
            if kept.part not in working and kept.opener not in working and not self._waits(kept):
                del state.kept_for[arm]

    def _waits(self, kept: Kept) -> bool:
        """Whether the window still waits for its windowed action (see ``tidy``)."""
        state = self.state
        opener_there = kept.opener in state.graph
        opened = not opener_there or (kept.opener in state.progress
                                      and state.progress[kept.opener].index > kept.opening)
        to_come = kept.part in state.graph and (kept.part not in state.progress
                                                or state.progress[kept.part].index <= kept.end)
        waits_for = kept.part in state.graph.ready or (kept.opener != kept.part and opener_there)
        blocked = kept.part in state.blocked or kept.opener in state.blocked
        return opened and to_come and waits_for and not blocked

    def with_arm(self, kept: Kept, arm: str) -> Kept:
        """``kept`` given its arm."""
        return replace(kept, arm=arm)
