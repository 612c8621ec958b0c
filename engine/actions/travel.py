"""Travel: how long an arm takes to reach an action from a pose, on the cell's motion model.

An action's time splits into its *arrival* (the move from wherever the arm was to the first
pose of the action, which depends on the order of the work) and the rest, which does not.
The model is the one the kinematic executor simulates: a rest-to-rest trapezoidal profile at
the step's speed, capped by the arm's and the cell's limits, and the arm's acceleration.
The scheduler uses it to weigh moves, ``engine.audit.quality`` to bound what any order can reach.
"""
from __future__ import annotations

import math

from engine.actions.factory import Action, ResolvedStep
from engine.cell.model import Arm, Cell
from engine.geometry import Vec3


def move_time(distance: float, speed: float, acceleration: float) -> float:
    """Time for a rest-to-rest move with a trapezoidal (or triangular) velocity profile."""
    if distance <= 0:
        return 0.0
    if distance >= speed * speed / acceleration:
        return distance / speed + speed / acceleration
    return 2 * math.sqrt(distance / acceleration)


def step_speed(cell: Cell | None, arm: Arm, step: ResolvedStep) -> float:
    """The speed a step moves at: its own, capped by the arm's and the cell's limits."""
    speed = min(float(step.params.get("speed", arm.speed)), arm.speed)
    cap = cell.max_speed if cell else None
    return min(speed, cap) if cap else speed


def first_move(action: Action) -> ResolvedStep | None:
    """The step that moves the arm onto the action (the first with a pose), if any."""
    return next((s for s in action.steps if s.pose is not None), None)


def end_pose(action: Action, start: Vec3) -> Vec3:
    """Where the arm is when ``action`` has succeeded (its last pose; ``start`` if it has none)."""
    return next((s.pose for s in reversed(action.steps) if s.pose is not None), start)


def arrival_time(cell: Cell | None, arm: Arm, action: Action, start: Vec3) -> float:
    """Seconds of ``action`` spent moving from ``start`` to its first pose, on ``arm`` (its speed and
    acceleration) within ``cell``'s speed limit (none without a ``cell``)."""
    step = first_move(action)
    if step is None or step.pose is None:
        return 0.0
    return move_time(math.dist(start, step.pose), step_speed(cell, arm, step), arm.acceleration)
