"""Rest-to-rest motion profiles and joint-space paths sampled on the shared sim clock."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Trapezoid:
    """Trapezoidal (or, for short moves, triangular) velocity profile over ``distance``."""

    distance: float
    speed: float
    acceleration: float

    @property
    def ramp(self) -> float:
        """Time spent accelerating (and, the same, decelerating)."""
        if self.distance <= 0:
            return 0.0
        return min(self.speed / self.acceleration, math.sqrt(self.distance / self.acceleration))

    @property
    def duration(self) -> float:
        if self.distance <= 0:
            return 0.0
        ramp = self.ramp
        cruise = self.acceleration * ramp
        return 2 * ramp + (self.distance - cruise * ramp) / cruise

    def position(self, t: float) -> float:
        """Distance covered after ``t`` seconds."""
        if self.distance <= 0:
            return 0.0
        ramp, total = self.ramp, self.duration
        peak = self.acceleration * ramp
        t = min(max(t, 0.0), total)
        if t < ramp:
            return 0.5 * self.acceleration * t * t
        if t <= total - ramp:
            return 0.5 * peak * ramp + peak * (t - ramp)
        left = total - t
        return self.distance - 0.5 * self.acceleration * left * left


@dataclass(frozen=True)
class JointPath:
    """Joint vectors from IK at waypoints along a tool path, linear in between; ``at(s)`` for s in [0, 1]."""

    fractions: np.ndarray  # (n,) increasing from 0 to 1
    joints: np.ndarray     # (n, dof)

    def at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), 1.0)
        i = int(np.searchsorted(self.fractions, s, side="right")) - 1
        i = min(max(i, 0), len(self.fractions) - 2)
        span = self.fractions[i + 1] - self.fractions[i]
        u = 0.0 if span <= 0 else (s - self.fractions[i]) / span
        return self.joints[i] + u * (self.joints[i + 1] - self.joints[i])
