"""What the world reports: each action's end (success or why not) on the sim clock, and collisions."""
from __future__ import annotations

from dataclasses import dataclass

from engine.geometry import Vec3
from engine.records import FailureReason, Outcome


@dataclass(frozen=True, slots=True)
class SimEvent:
    """An action finished (``success``) or stopped (``reason``), with sim-clock times in seconds."""

    action: str
    arm: str
    success: bool
    started: float
    finished: float
    end_pose: Vec3
    reason: FailureReason | None = None
    detail: str = ""
    primitive: str | None = None  # the step that failed
    steps: tuple[tuple[str, float], ...] = ()  # (primitive, sim seconds) of each step begun, in order
    frames: int = 0  # micro-camera frames its fine alignment took

    def __post_init__(self) -> None:
        if self.success == (self.reason is not None):
            raise ValueError("a SimEvent has a reason exactly when it is a failure")

    @property
    def duration(self) -> float:
        return self.finished - self.started

    def outcome(self) -> Outcome:
        """The engine's Outcome for this event (duration on the sim clock)."""
        return Outcome(self.action, self.arm, self.success, self.duration, self.end_pose, self.reason, self.detail,
                       steps=self.steps)


@dataclass(frozen=True, slots=True)
class Contact:
    """Two bodies closer than allowed: arm against arm (within the cell's margin) or arm against device."""

    time: float
    first: str
    second: str
    distance: float
    allowed: float

    def describe(self) -> str:
        return (f"{self.first} came within {self.distance * 1000:.1f} mm of {self.second} "
                f"(allowed {self.allowed * 1000:.1f} mm) at t={self.time:.2f} s")
