"""Policies a test hands the ``Scheduler`` in place of its own, to show what the real ones keep
from happening or that a shortcut changes nothing (as py_trees ships its test behaviours)."""
from __future__ import annotations

import math
from collections.abc import Iterable, Iterator

from engine.actions.factory import Action
from engine.actions.workspace import Box
from engine.geometry import Vec3
from engine.scheduling.decisions import Decisions
from engine.scheduling.reservations import Reservations
from engine.scheduling.state import Spaces, Start
from engine.spatial import PointGrid


class ReservesNothing(Reservations):
    """Forgets workspaces: every action's space is empty, so both arms may start side by side."""

    def spaces(self, arm: str, actions: Iterable[Action], here: Vec3 | None = None) -> Spaces:
        return tuple(() for _ in actions)


class ForgetsIdleArms(Reservations):
    """Forgets where an idle arm stands (as the scheduler once did)."""

    def standing(self) -> dict[str, Box]:
        return {}


class ChecksInFull(Reservations):
    """Tests every candidate's space in full, however often a decision has turned it down."""

    def still_turned_down(self, key: tuple[str, str, str | None, int], busy: list[Box], stands: set[str]) -> bool:
        return False


class FarthestFirst(Decisions):
    """Takes the part farthest from the arm first: a valid, needlessly long order."""

    def nearest_first(self, grid: PointGrid[str], arm: str, job_end: Vec3 | None,
                      tool: str | None) -> Iterator[tuple[float, str]]:
        """The parts of ``grid`` farthest from ``arm`` first, all of them, whatever the arm reaches;
        ``job_end`` and ``tool`` (see ``Decisions.nearest_first``) are not read."""
        here = self.state.pose[arm]
        return iter(sorted(((0.0, p) for p in grid), key=lambda item: -math.dist(here, grid.point(item[1]))))


class ChangesOnNeed(Decisions):
    """Changes tool only as the job that needs it starts (no change ahead of need, as the scheduler
    did before ``engine.scheduling.ahead``)."""

    def changes_ahead(self, decided: list[Start], idle: list[str]) -> list[Start]:
        return []
