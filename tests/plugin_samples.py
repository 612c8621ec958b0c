"""Executor plugins for the registry tests: one usable, one that is not an Executor."""
from __future__ import annotations

from engine.actions import Action
from engine.cell import Arm
from engine.executor import DiscreteEventExecutor, Outcome
from engine.geometry import Vec3


class DryRunExecutor(DiscreteEventExecutor):
    """Reports every action as done instantly: a plugin as a third party would write one."""

    name = "dry_run"
    primitives = frozenset({"approach", "release"})

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        return Outcome(action.id, arm.name, True, 0.0, start_pose)


NOT_AN_EXECUTOR = object()
