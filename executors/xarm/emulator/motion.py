"""The emulated arm's motion model: straight-line and joint moves on a trapezoidal profile.

Positions are millimetres, angles radians, in the arm's base frame, as on the wire. A linear move
takes the rest-to-rest time of its longer part: the travel at the commanded speed and
acceleration, or the turn of the tool at ``TURN_SPEED`` and ``TURN_ACCELERATION``. A joint move
takes the time of its largest joint change. There is no kinematics: a joint move leaves the
reported pose as it was, and a linear move leaves the joint angles as they were.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from engine.actions.travel import move_time

Pose = tuple[float, float, float, float, float, float]  # x, y, z (mm), roll, pitch, yaw (rad)
TURN_SPEED = 1.0          # rad/s: how fast the tool's orientation turns in a linear move
TURN_ACCELERATION = 2.7   # rad/s²: the SDK's default rotation acceleration


def _angle_step(start: float, end: float) -> float:
    """The shortest signed turn from ``start`` to ``end`` (rad)."""
    return (end - start + math.pi) % (2 * math.pi) - math.pi


def profile_fraction(elapsed: float, duration: float) -> float:
    """How far along its path (0..1) a rest-to-rest move is after ``elapsed`` of ``duration``;
    a smooth ease in and out stands in for the exact trapezoid."""
    if duration <= 0 or elapsed >= duration:
        return 1.0
    k = max(0.0, elapsed / duration)
    return k * k * (3 - 2 * k)


@dataclass(frozen=True)
class LinearMove:
    start: Pose
    target: Pose
    speed: float         # mm/s
    acceleration: float  # mm/s²

    @property
    def duration(self) -> float:
        travel = math.dist(self.start[:3], self.target[:3])
        turn = max(abs(_angle_step(a, b)) for a, b in zip(self.start[3:], self.target[3:], strict=True))
        return max(move_time(travel, self.speed, self.acceleration),
                   move_time(turn, TURN_SPEED, TURN_ACCELERATION))

    def at(self, fraction: float) -> Pose:
        """The pose ``fraction`` (0..1) of the way along the line."""
        xyz = [a + fraction * (b - a) for a, b in zip(self.start[:3], self.target[:3], strict=True)]
        rpy = [a + fraction * _angle_step(a, b) for a, b in zip(self.start[3:], self.target[3:], strict=True)]
        return (xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2])


@dataclass(frozen=True)
class JointMove:
    start: tuple[float, ...]
    target: tuple[float, ...]
    speed: float         # rad/s
    acceleration: float  # rad/s²

    @property
    def duration(self) -> float:
        largest = max(abs(b - a) for a, b in zip(self.start, self.target, strict=True))
        return move_time(largest, self.speed, self.acceleration)

    def at(self, fraction: float) -> tuple[float, ...]:
        return tuple(a + fraction * (b - a) for a, b in zip(self.start, self.target, strict=True))


def exit_fraction(move: LinearMove, low: tuple[float, float, float], high: tuple[float, float, float]) -> float | None:
    """The fraction of ``move`` at which its tool point leaves the box ``low``..``high`` (mm);
    0 if it starts outside, None if it stays inside."""
    start, end = move.start[:3], move.target[:3]
    if any(not low[i] <= start[i] <= high[i] for i in range(3)):
        return 0.0
    leave = 1.0
    for i in range(3):
        delta = end[i] - start[i]
        if delta > 0 and end[i] > high[i]:
            leave = min(leave, (high[i] - start[i]) / delta)
        elif delta < 0 and end[i] < low[i]:
            leave = min(leave, (low[i] - start[i]) / delta)
    return None if leave >= 1.0 and all(low[i] <= end[i] <= high[i] for i in range(3)) else leave
