"""The threaded Executor base: after a stop, an action still finishing on its arm's worker does
not keep ``wait_next`` waiting for an outcome that will never come."""
from __future__ import annotations

import threading

from engine.actions.factory import Action, ActionFactory
from engine.cell.loader import load_cell
from engine.cell.model import Arm
from engine.geometry import Vec3
from engine.pack.model import Pack
from engine.records import FailureReason, Outcome
from executors.threaded import ThreadedExecutor
from tests.conftest import next_outcome


class SlowToStop(ThreadedExecutor):
    """A back-end whose arm goes on with its call after it is told to stop, until ``let_go`` is
    set (a controller that answers a move once the arm has braked)."""

    name = "slow-to-stop"
    primitives = frozenset({"approach"})

    def __init__(self) -> None:
        super().__init__()
        self.entered, self.let_go = threading.Event(), threading.Event()
        self.stops: list[str] = []

    def _execute(self, arm: Arm, action: Action, start_pose: Vec3) -> Outcome:
        self.entered.set()
        self.let_go.wait(timeout=10)
        return Outcome(action.id, arm.name, True, 0.0, arm.home)

    def _stop_arm(self, arm: Arm, reason: str) -> None:
        self.stops.append(arm.name)


def test_after_a_stop_nothing_is_waited_for_that_will_not_come(hdd_pack: Pack) -> None:
    cell = load_cell()
    executor = SlowToStop()
    executor.setup(cell)
    executor.load_device(hdd_pack, ())
    try:
        arm = cell.arms["tooling"]
        executor.start(arm, ActionFactory.retreat(arm, 1), arm.home)
        assert executor.entered.wait(timeout=5)
        executor.stop_all("an operator's stop")
        assert next_outcome(executor, timeout=5).reason is FailureReason.STOPPED
        assert sorted(executor.stops) == sorted(cell.arms)
        answer: list[Outcome | None] = []
        waiter = threading.Thread(target=lambda: answer.append(executor.wait_next()), daemon=True)
        waiter.start()
        waiter.join(timeout=5)  # the arm is still in its call: nothing more will come of it
        assert not waiter.is_alive() and answer == [None]
        assert executor.busy_arms() == frozenset({"tooling"})  # the arm itself is not done yet
    finally:
        executor.let_go.set()
        executor.shutdown()
