"""What the loop sees: the Scanner protocol, and what a run tells whoever listens.

A ``Scanner`` reports the parts a camera sees now on the side that is up: world frame, the
pack's labels, ids that stay the same from one scan to the next (a tracker's job for a real
detector). The loop (``engine.loop.teardown``) asks it at the start, after every turn of the device,
after every failed job and whenever the arms run out of ready work; parts enter the graph from
its scans only. After a removal that may reveal parts, a scanner that ``ScansArea`` is asked for
the removed part's footprint only (the first look at a layer and the side's last stay whole scans).
``source`` says what it is; a simulated ground truth says so there.

A ``RunListener`` is told every action's start and end, every scan's start and end, and every change
of what is known (a part done, seen, re-opened, vanished, a turn); the journal and the progress
display are listeners.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from engine.actions.factory import Action
from engine.records import Interval, Outcome
from engine.scene.model import PartInstance


@runtime_checkable
class Scanner(Protocol):
    """Perception as the loop consumes it."""

    source: str  # what produces the parts, e.g. "oracle (simulated ground truth): device model 'seagate'"

    def scan(self, side: str) -> Sequence[PartInstance]:
        """The parts seen now on ``side`` (the side up), not covered by another part."""
        ...


@runtime_checkable
class LooksAgain(Protocol):
    """A scanner that can look for parts missed so far from viewpoints other than its scan's (the
    loop asks it when parts the pack expects are still unseen)."""

    def look_again(self, side: str) -> Sequence[PartInstance]:
        """The parts seen now on ``side``, as ``scan`` reports them, looked for from the other viewpoints."""
        ...


@runtime_checkable
class ScansArea(Protocol):
    """A scanner that can look at part of the device only: the area a removal revealed (the loop
    asks it there instead of a whole scan)."""

    def scan_area(self, side: str, bbox: tuple[float, float, float, float], height: float) -> Sequence[PartInstance]:
        """The parts seen now on ``side``, as ``scan`` reports them, from the views that cover the world
        x/y box ``bbox`` (xmin, ymin, xmax, ymax) at ``height``; parts elsewhere may be left out."""
        ...


class RunListener:
    """Hooks a run calls as it goes; each does nothing unless overridden."""

    def started(self, arm: str, action: Action, at: float) -> None:
        """``action`` is about to be sent to ``arm`` (its intent, before it starts)."""

    def finished(self, action: Action, outcome: Outcome) -> None:
        """``action`` ended with ``outcome``."""

    def held(self, interval: Interval) -> None:
        """A holding arm's wait ended (its interval, on the executor's clock)."""

    def removed(self, part_id: str, at: float) -> None:
        """The part's last action succeeded: it is out of the device."""

    def turned(self, side: str, at: float) -> None:
        """The device was turned over: ``side`` is up."""

    def seen(self, parts: Sequence[PartInstance], at: float) -> None:
        """Parts seen for the first time by a scan (they enter the graph)."""

    def reopened(self, part_id: str, why: str, at: float) -> None:
        """A part reported done is still seen in the device: it is worked on again."""

    def vanished(self, part_id: str, at: float) -> None:
        """A part in the graph that nothing worked on is no longer seen: it leaves the graph."""

    def recovered(self, part_id: str, how: str, at: float) -> None:
        """A failure the loop recovered from (a re-scan found why, the part waits and retries)."""

    def scanning(self, side: str, at: float) -> None:
        """A scan of ``side`` begins (the loop waits for it; ``scanned`` follows)."""

    def scanned(self, side: str, start: float, end: float) -> None:
        """The scan of ``side`` ended (what it found comes as ``seen``, ``reopened``, ``vanished``);
        it held the cell from ``start`` to ``end``: the camera's moves and views, the other arm taken
        out of the view and back, the wait for running actions to end before it looked."""
