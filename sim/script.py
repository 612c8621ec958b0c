"""Run a plan in the world one action at a time, with each template's retry policy: the reference
sequence for tests and the benchmark (the concurrent executor lives in executors/)."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from engine.actions.factory import Action, ActionFactory
from engine.order.planner import Plan, PlanStep
from engine.scene.model import PartInstance
from sim.events import SimEvent
from sim.poses import vec3
from sim.testbed import SimWorld


@dataclass
class ScriptLog:
    events: list[SimEvent] = field(default_factory=list)
    unfinished: list[str] = field(default_factory=list)  # plan entries given up on

    @property
    def failures(self) -> list[SimEvent]:
        return [e for e in self.events if not e.success]


class PlanRunner:
    """Runs actions on the first arm with their capability; retries re-resolve the template at the
    next attempt, as the scheduler does."""

    def __init__(self, world: SimWorld, factory: ActionFactory, instances: Iterable[PartInstance]):
        self.world, self.factory = world, factory
        self.instances = {p.id: p for p in instances}
        self.log = ScriptLog()

    def arm_for(self, action: Action) -> str:
        return self.world.cell.arms_with(action.capability)[0].name

    def _clear_the_way(self, arm: str) -> None:
        """Send every other idle arm that is not holding the device home first."""
        for other in self.world.cell.arms:
            if other != arm and other not in self.world.resting and not self.world.at_home(other):
                self.log.events.append(self.world.run(other, self.world.home_action(other)))

    def _once(self, action: Action) -> SimEvent:
        world = self.world
        self._clear_the_way(self.arm_for(action))
        if action.hold is None:
            event = world.run(self.arm_for(action), action)
            self.log.events.append(event)
            return event
        take, let_go = self.factory.hold_pair(action)
        self._clear_the_way(self.arm_for(take))
        self.log.events.append(world.run(self.arm_for(take), take))
        event = world.run(self.arm_for(action), action)
        self.log.events.append(event)
        self._clear_the_way(self.arm_for(let_go))
        self.log.events.append(world.run(self.arm_for(let_go), let_go))
        return event

    def run_action(self, action: Action) -> bool:
        """One action (with the other arm's hold around it when it asks for one), retried per its policy."""
        while True:
            event = self._once(action)
            if event.success:
                return True
            if event.reason is None or event.reason.value not in action.retry.on \
                    or action.attempt + 1 >= action.retry.tries:
                return False
            action = self._retry(action)

    def _retry(self, action: Action) -> Action:
        template = self.factory.pack.templates[action.template]
        if action.part is not None:
            return self.factory.resolve(template, self.instances[action.part], action.attempt + 1)
        origin = vec3([a - b for a, b in zip(action.target, template.retry.offset_for(action.attempt), strict=True)])
        return self.factory.resolve(template, None, action.attempt + 1, position=origin, turn=action.turn)

    def run_plan(self, plan: Plan, after_step: Callable[[PlanStep], None] | None = None) -> ScriptLog:
        """Every step of ``plan`` in order; a step whose action fails for good is given up (and logged)."""
        for step in plan.steps:
            for action in step.actions:
                if not self.run_action(action):
                    self.log.unfinished.append(step.name)
                    break
            if after_step is not None:
                after_step(step)
        return self.log
