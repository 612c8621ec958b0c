"""The concurrent Executor protocol over any blocking back-end: one worker thread per arm.

A back-end implements the blocking ``_execute(arm, action, start_pose)`` (one arm, one action),
``_stop_arm(arm, reason)`` (stop that arm now, called from any thread) and, optionally,
``_health(arm)`` (what is wrong with an arm's link, or None). This layer adds ``start`` /
``wait_next`` / ``stop_all`` / ``clock``: each arm's worker runs one ``_execute`` at a time and puts
its Outcome on a queue that ``wait_next`` takes back in completion order.

A watchdog thread stops every arm when a running action makes no progress (the back-end calls
``_progress(arm)`` each time its hardware answers) for ``cell.watchdog`` seconds, or when
``_health`` reports a problem. After a stop, the actions that were running end with
``FailureReason.STOPPED`` (the arm whose fault caused the stop keeps its own reason), and
``start`` (and so ``execute``) refuses with ExecutorStopped: nothing more is sent.
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from abc import abstractmethod
from dataclasses import dataclass, replace
from typing import Any

from engine.actions.factory import Action
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.protocols.executor import Executor, ExecutorStopped
from engine.records import FailureReason, Outcome

log = logging.getLogger(__name__)
WATCHDOG_TICKS = 10  # watchdog looks this many times per watchdog period


@dataclass
class _Job:
    action: Action
    started_at: float
    abandoned: bool = False  # a stop already answered for it; the worker's late outcome is dropped


class ThreadedExecutor(Executor):
    """Base of back-ends whose hardware calls block: concurrency, stop and watchdog done once."""

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._stop_reason = ""
        self._outcomes: queue.Queue[tuple[str, Outcome | BaseException]] = queue.Queue()
        self._running: dict[str, _Job] = {}
        self._inboxes: dict[str, queue.Queue[Any]] = {}
        self._threads: list[threading.Thread] = []
        self._last_progress: dict[str, float] = {}
        self._t0 = time.monotonic()

    # -- the back-end's part ---------------------------------------------------------------------
    @abstractmethod
    def _execute(self, arm: Arm, action: Action, start_pose: Vec3) -> Outcome:
        """Run ``action`` on ``arm`` and block until it ends; called on that arm's worker thread."""

    @abstractmethod
    def _stop_arm(self, arm: Arm, reason: str) -> None:
        """Stop ``arm`` now; called once per arm by stop_all, from whichever thread stops."""

    def _health(self, arm: Arm) -> str | None:
        """What is wrong with the link to ``arm`` right now (None: nothing)."""
        return None

    def _progress(self, arm: Arm) -> None:
        """The back-end heard from ``arm``'s hardware: the watchdog's heartbeat."""
        self._last_progress[arm.name] = time.monotonic()

    # -- lifecycle -------------------------------------------------------------------------------
    def setup(self, cell: Cell) -> None:
        super().setup(cell)
        self._t0 = time.monotonic()
        self._stop.clear()
        self._stop_reason = ""
        self._start_threads(cell)

    def _start_threads(self, cell: Cell) -> None:
        for arm in cell.arms.values():
            inbox: queue.Queue[Any] = queue.Queue()
            self._inboxes[arm.name] = inbox
            self._threads.append(threading.Thread(target=self._work, args=(arm, inbox),
                                                  name=f"{self.name}-{arm.name}", daemon=True))
        self._threads.append(threading.Thread(target=self._watch, args=(cell,), name=f"{self.name}-watchdog",
                                              daemon=True))
        for thread in self._threads:
            thread.start()

    def shutdown(self) -> None:
        """Stop every arm (if not stopped yet) and end the threads; safe to call twice."""
        if self.cell is not None and not self._stop.is_set():
            self._stop_everything("shutdown: the run ended", cause=None, routine=True)
        for inbox in self._inboxes.values():
            inbox.put(None)
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=5)
        self._inboxes, self._threads = {}, []

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None and self.cell is not None and not self._stop.is_set():
            why = "interrupted (Ctrl-C)" if issubclass(exc_type, KeyboardInterrupt) else \
                f"{exc_type.__name__}: {exc}"
            self.stop_all(why)
        self.shutdown()

    # -- the concurrent protocol -----------------------------------------------------------------
    def clock(self) -> float:
        """Seconds since setup, on the wall clock."""
        return time.monotonic() - self._t0

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    @property
    def stop_reason(self) -> str:
        return self._stop_reason

    def busy_arms(self) -> frozenset[str]:
        with self._lock:
            return frozenset(self._running)

    def _start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        """Hand ``action`` to ``arm``'s worker and return at once."""
        with self._lock:
            if self._stop.is_set():  # a stop that came after Executor.start looked
                raise self._stopped_error()
            if arm.name in self._running:
                raise EgrapError(f"arm '{arm.name}' is busy with {self._running[arm.name].action.id}; "
                                 f"it cannot start {action.id}")
            self._begin(arm, action)
        self._inboxes[arm.name].put((arm, action, start_pose))

    def wait_next(self, timeout: float | None = None) -> Outcome | None:
        """The next Outcome of any running action; None after ``timeout`` s or if nothing runs. An
        action a stop already answered for (its STOPPED outcome queued then) counts as over, though
        its arm may still be finishing the call: no other outcome of it will come."""
        with self._lock:
            if self._outcomes.empty() and all(job.abandoned for job in self._running.values()):
                return None
        try:
            _, result = self._outcomes.get(timeout=timeout)
        except queue.Empty:
            return None
        if isinstance(result, BaseException):
            raise result
        return result

    def stop_all(self, reason: str) -> None:
        """Stop every arm now; running actions end as STOPPED; nothing is sent afterwards."""
        self._stop_everything(reason, cause=None)

    def _stop_everything(self, reason: str, cause: str | None, routine: bool = False) -> None:
        with self._lock:
            if self._stop.is_set():
                return
            self._stop.set()
            self._stop_reason = reason
            now = self.clock()
            for name, job in self._running.items():
                if name != cause and not job.abandoned:
                    job.abandoned = True
                    self._outcomes.put((name, Outcome(job.action.id, name, False, now - job.started_at, None,
                                                      FailureReason.STOPPED, f"stopped: {reason}",
                                                      started_at=job.started_at)))
        log.log(logging.INFO if routine else logging.WARNING, "stopping every arm: %s", reason)
        for arm in self.cell.arms.values() if self.cell else ():
            try:
                self._stop_arm(arm, reason)
            except Exception:
                log.exception("stopping arm '%s' failed", arm.name)

    # -- internals -------------------------------------------------------------------------------
    def _stopped_error(self) -> ExecutorStopped:
        return ExecutorStopped(f"executor '{self.name}' stopped every arm: {self._stop_reason}; "
                               f"nothing more is sent")

    def _begin(self, arm: Arm, action: Action) -> _Job:
        job = self._running[arm.name] = _Job(action, self.clock())
        self._last_progress[arm.name] = time.monotonic()
        return job

    def _work(self, arm: Arm, inbox: queue.Queue[Any]) -> None:
        while (item := inbox.get()) is not None:
            _, action, start_pose = item
            result: Outcome | BaseException
            try:
                result = self._execute(arm, action, start_pose)
            except BaseException as exc:
                self._stop_everything(f"{type(exc).__name__} on arm '{arm.name}': {exc}", cause=arm.name)
                result = exc
            with self._lock:
                job = self._running.pop(arm.name)
                if job.abandoned:
                    continue
                if isinstance(result, Outcome):
                    result = replace(result, started_at=job.started_at)
                self._outcomes.put((arm.name, result))

    def _watch(self, cell: Cell) -> None:
        period = cell.watchdog
        while not self._stop.wait(period / WATCHDOG_TICKS):
            if not self._inboxes:
                return
            for arm in cell.arms.values():
                problem = self._health(arm)
                with self._lock:
                    running = arm.name in self._running
                silent = time.monotonic() - self._last_progress.get(arm.name, time.monotonic())
                if problem is None and running and silent > period:
                    problem = f"watchdog: arm '{arm.name}' made no progress for {silent:.1f} s " \
                              f"(limit {period:g} s)"
                if problem is not None:
                    self._stop_everything(problem, cause=None)
                    return
