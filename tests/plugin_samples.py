"""Executor plugins for the registry and teardown tests: two usable, one that is not an Executor."""
from __future__ import annotations

from engine.actions.factory import Action
from engine.cell.model import Arm
from engine.geometry import Vec3
from engine.pack.primitives import CORE_PRIMITIVES
from engine.protocols.executor import DiscreteEventExecutor
from engine.records import Outcome


class DryRunExecutor(DiscreteEventExecutor):
    """Reports every action as done instantly: a plugin as a third party would write one."""

    name = "dry_run"
    primitives = frozenset({"approach", "release"})

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        return Outcome(action.id, arm.name, True, 0.0, start_pose)


NOT_AN_EXECUTOR = object()


class SecondPerActionExecutor(DiscreteEventExecutor):
    """Every core primitive, each action a second where it starts: a plugin that can take a whole
    device apart (in a teardown, seen through the device model's truth)."""

    name = "second_per_action"
    primitives = CORE_PRIMITIVES

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        end = next((step.pose for step in reversed(action.steps) if step.pose is not None), start_pose)
        return Outcome(action.id, arm.name, True, 1.0, end, started_at=start_time)
