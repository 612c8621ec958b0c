"""The paper's testbed in pybullet: the world (``sim.world``) with the primitives acting on it
(``sim.primitives``). An executor starts an action on an arm with ``begin()`` and calls ``step()`` to
advance every running action by one tick of the shared sim clock."""
from __future__ import annotations

from engine.actions.factory import Action
from engine.errors import UsageError
from sim.defaults import ACTED_OUT
from sim.events import SimEvent
from sim.primitives.dispatch import orientation_for, run_action
from sim.world import Running, SimError, World


class SimWorld(World):
    """The testbed: the world that runs actions; see the module docstring for the protocol."""

    primitives = ACTED_OUT

    def begin(self, arm: str, action: Action) -> None:
        """Start ``action`` on ``arm`` at the current sim time; it runs as ``step()`` is called."""
        self.require_setup()
        if arm not in self.rigs:
            raise UsageError(f"no arm '{arm}' in cell '{self.cell.name}' (arms: {', '.join(self.rigs)})")
        if arm in self.running:
            raise SimError(f"arm '{arm}' is busy with {self.running[arm].action.id}")
        unknown = sorted({s.primitive for s in action.steps} - self.primitives)
        if unknown:
            raise SimError(f"the sim cannot run {', '.join(unknown)} (action {action.id})")
        if action.capability not in self.cell.arms[arm].capabilities:
            raise SimError(f"arm '{arm}' lacks capability '{action.capability}' for {action.id}")
        run = Running(action, self.time, self.time)
        run.orientation = orientation_for(self, arm, action)
        run.task = run_action(self, arm, run)
        self.running[arm] = run

    def run(self, arm: str, action: Action, limit: float = 600.0) -> SimEvent:
        """Run one action to its end while nothing else starts (for tests and one-arm scripts)."""
        self.begin(arm, action)
        deadline = self.time + limit
        while self.time < deadline:
            for event in self.step():
                if event.action == action.id:
                    return event
        raise SimError(f"action {action.id} did not end within {limit} s of sim time")
