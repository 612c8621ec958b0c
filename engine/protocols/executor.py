"""The Executor protocol: what a back-end (kinematic, pybullet, real arms) promises the scheduler.

``Executor`` is the concurrent protocol every back-end implements; ``DiscreteEventExecutor`` is the
base of the back-ends that compute an action whole when it starts (those whose calls block derive
from ``executors.threaded.ThreadedExecutor``).
"""
from __future__ import annotations

import heapq
import itertools
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, replace
from typing import Any, Self

from engine.actions.factory import Action
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.pack.model import Pack
from engine.protocols.plugins import check_options
from engine.records import FailureReason, Outcome
from engine.scene.model import PartInstance


class UnsupportedAction(EgrapError):
    """An executor was asked to run a primitive it does not declare."""


class ExecutorStopped(EgrapError):
    """The executor stopped every arm; it runs nothing more until it is set up again."""


@dataclass(frozen=True)
class Device:
    """The device in the cell as the scheduler knows it: the pack it is taken apart by and every
    part physically there, on every side (those the camera will only see later included)."""

    pack: Pack
    parts: tuple[PartInstance, ...]


class Executor(ABC):
    """Base of every executor; subclasses implement ``_start`` and declare ``primitives``.

    The protocol is concurrent: ``start`` begins an action on an idle arm and returns at once,
    ``wait_next`` hands back the next Outcome of any running action in the order they finish,
    ``stop_all`` stops every arm, and ``clock`` is the back-end's own time, which the timeline uses.
    Every back-end implements it, so one scheduler drives them all; ``execute`` (start one action and
    wait for it) is the one-arm synchronous helper for tests and tools.

    An executor declares the primitives it supports; the public ``start`` checks them before the
    back-end's own ``_start`` runs (as unified-planning's engines do). Construction never connects
    to anything: ``setup()`` does, ``shutdown()`` undoes.
    """

    name: str = ""
    primitives: frozenset[str] = frozenset()
    simulated: bool = True  # False only for back-ends that move real hardware
    options: tuple[str, ...] = ()  # what ``from_options`` reads

    def __init__(self) -> None:
        self.cell: Cell | None = None
        self.device: Device | None = None

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> Executor:
        """Build from command-line options; an executor that takes none refuses any given."""
        check_options("executor", cls.name, cls.options, options)
        return cls()

    def supports(self, action: Action) -> bool:
        return all(step.primitive in self.primitives for step in action.steps)

    def setup(self, cell: Cell) -> None:
        """Connect to (or build) the world; called once before the first action."""
        self.cell = cell

    def load_device(self, pack: Pack, parts: Sequence[PartInstance]) -> None:
        """Hand the back-end the device about to be taken apart; called at the start of every run
        (the scheduler hands it the device in the cell), and ``start()`` refuses until it has one.
        A back-end with a truth of its own (a simulator built from a device model, real arms) may
        check the parts against it; the kinematic one takes them as the truth."""
        self.device = Device(pack, tuple(parts))

    def shutdown(self) -> None:  # noqa: B027 - a hook: a back-end with nothing to disconnect keeps it
        """Stop the arms and disconnect; safe to call twice."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()

    # -- the concurrent protocol -----------------------------------------------------------------
    def start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        """Begin ``action`` on the idle ``arm`` from ``start_pose`` and return at once; its Outcome
        comes back through ``wait_next``. A failed action is an Outcome, never an exception."""
        if self.cell is None:
            raise EgrapError(f"executor '{self.name}' was not set up; call setup(cell) first")
        if self.device is None:
            raise EgrapError(f"executor '{self.name}' has no device; call load_device(pack, parts) "
                             f"before running {action.id}")
        if not self.supports(action):
            missing = sorted({s.primitive for s in action.steps} - self.primitives)
            raise UnsupportedAction(f"executor '{self.name}' cannot run {', '.join(missing)} "
                                    f"(action {action.id})")
        if self.stopped:
            raise ExecutorStopped(f"executor '{self.name}' stopped every arm: {self.stop_reason}; "
                                  f"nothing more is sent")
        if arm.name in self.busy_arms():
            raise EgrapError(f"arm '{arm.name}' is busy; it cannot start {action.id}")
        self._start(arm, action, start_pose)

    @abstractmethod
    def _start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        """The back-end's own start of a supported action on an idle arm."""

    @abstractmethod
    def wait_next(self, timeout: float | None = None) -> Outcome | None:
        """The next Outcome of any running action, in the order they finish; None if nothing runs
        or ``timeout`` seconds (of this executor's clock) pass first."""

    @abstractmethod
    def stop_all(self, reason: str) -> None:
        """Stop every arm now: running actions end as ``FailureReason.STOPPED``, and nothing more
        is started until the next ``setup``."""

    @abstractmethod
    def clock(self) -> float:
        """This executor's time in seconds since ``setup``: simulated or the wall clock."""

    @abstractmethod
    def busy_arms(self) -> AbstractSet[str]:
        """The arms running an action now."""

    @property
    @abstractmethod
    def stopped(self) -> bool:
        """Whether ``stop_all`` (or the back-end itself) has stopped every arm."""

    @property
    @abstractmethod
    def stop_reason(self) -> str:
        """Why every arm was stopped ("" while running)."""

    # -- the synchronous helper ------------------------------------------------------------------
    def execute(self, arm: Arm, action: Action, start_pose: Vec3) -> Outcome:
        """Run ``action`` alone on ``arm`` and wait for it (tests, one-arm tools)."""
        if self.busy_arms():
            raise EgrapError(f"execute() runs one action alone, but {', '.join(sorted(self.busy_arms()))} "
                             f"{'is' if len(self.busy_arms()) == 1 else 'are'} busy; use start/wait_next")
        self.start(arm, action, start_pose)
        outcome = self.wait_next()
        if outcome is None:  # a back-end that loses a started action is broken, never quietly
            raise EgrapError(f"executor '{self.name}' gave no outcome for {action.id}")
        return outcome


class DiscreteEventExecutor(Executor):
    """A back-end that works out an action's whole Outcome when it starts, on a simulated clock:
    outcomes are queued at their end times and ``wait_next`` moves the clock to the next one.

    Back-ends whose actions can be computed whole when they start (a discrete-event simulation)
    derive from it and implement ``_simulate``; back-ends whose calls block (real arms) derive from
    ``executors.threaded.ThreadedExecutor`` instead."""

    def __init__(self) -> None:
        super().__init__()
        self._now = 0.0
        self._queued: list[tuple[float, int, Outcome]] = []
        self._running: dict[str, int] = {}  # arm -> its queued outcomes (one while it runs)
        self._order = itertools.count()
        self._stopped = ""

    def setup(self, cell: Cell) -> None:
        super().setup(cell)
        self._now, self._queued, self._running, self._stopped = 0.0, [], {}, ""

    @property
    def stopped(self) -> bool:
        return bool(self._stopped)

    @property
    def stop_reason(self) -> str:
        return self._stopped

    def clock(self) -> float:
        return self._now

    def busy_arms(self) -> AbstractSet[str]:
        return self._running.keys()

    def _start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        outcome = self._simulate(arm, action, start_pose, self._now)
        if outcome.started_at != self._now:  # a back-end may leave the start time to this layer
            outcome = replace(outcome, started_at=self._now)
        heapq.heappush(self._queued, (outcome.finished_at, next(self._order), outcome))
        self._running[outcome.arm] = self._running.get(outcome.arm, 0) + 1

    def wait_next(self, timeout: float | None = None) -> Outcome | None:
        if not self._queued:
            return None
        ends = self._queued[0][0]
        if timeout is not None and ends > self._now + timeout:
            self._now += timeout
            return None
        _, _, outcome = heapq.heappop(self._queued)
        self._now = max(self._now, ends)
        left = self._running.pop(outcome.arm) - 1
        if left:
            self._running[outcome.arm] = left
        return outcome

    def stop_all(self, reason: str) -> None:
        """Every queued action ends now as stopped, at the clock's present time."""
        self._stopped = reason or "stopped"
        stopped = [replace(o, success=False, duration=self._now - o.started_at, end_pose=None,
                           reason=FailureReason.STOPPED, detail=f"stopped: {reason}", observations=())
                   for _, _, o in self._queued]
        self._queued = [(o.finished_at, next(self._order), o) for o in stopped]
        heapq.heapify(self._queued)

    @abstractmethod
    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        """The whole run of a supported action on ``arm`` starting at ``start_time`` (simulated s)."""
