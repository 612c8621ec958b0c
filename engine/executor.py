"""The Executor protocol: what a back-end (kinematic, pybullet, real arms) promises the scheduler.

An executor declares the primitives it supports; the public call checks them
before the back-end's own ``_execute`` runs (as unified-planning's engines do).
Construction never connects to anything: ``setup()`` does, ``shutdown()`` undoes.
Before each run the scheduler hands the back-end the device in the cell
(``load_device``); ``execute()`` refuses until it has one.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import Enum
from typing import Any, Mapping, Sequence

from engine.actions import Action
from engine.cell import Arm, Cell
from engine.errors import EgrapError, UsageError
from engine.geometry import Vec3
from engine.pack_model import Pack
from engine.scene import PartInstance


class FailureReason(str, Enum):
    """Why an action did not succeed; the values are the names retry policies use."""

    FAILED_ENGAGEMENT = "failed_engagement"
    SLIP = "slip"
    RESISTANCE_STOP = "resistance_stop"
    LOST_SUCTION = "lost_suction"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    STOPPED = "stopped"  # the cell was stopped (stop_all) while the action ran


@dataclass(frozen=True, slots=True)
class Outcome:
    """What happened when an arm ran an action."""

    action: str
    arm: str
    success: bool
    duration: float                      # seconds the arm was busy with it
    end_pose: Vec3 | None                # where the tool ended up
    reason: FailureReason | None = None  # set exactly when success is False
    detail: str = ""
    observations: tuple[PartInstance, ...] = ()  # parts seen for the first time during the action
    started_at: float = 0.0              # executor clock (s) when the action started

    def __post_init__(self) -> None:
        if self.success == (self.reason is not None):
            raise ValueError("an Outcome has a reason exactly when it is a failure")


class UnsupportedAction(EgrapError):
    """An executor was asked to run a primitive it does not declare."""


@dataclass(frozen=True)
class Device:
    """The device in the cell as the scheduler knows it: the pack it is taken apart by and every
    part physically there, on every side (those the camera will only see later included)."""

    pack: Pack
    parts: tuple[PartInstance, ...]


class Executor(ABC):
    """Base of every executor; subclasses implement ``_execute`` and declare ``primitives``."""

    name: str = ""
    primitives: frozenset[str] = frozenset()
    simulated: bool = True  # False only for back-ends that move real hardware

    def __init__(self) -> None:
        self.cell: Cell | None = None
        self.device: Device | None = None

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> "Executor":
        """Build from command-line options; an executor that takes none refuses any given."""
        given = sorted(k for k, v in options.items() if v)
        if given:
            raise UsageError(f"executor '{cls.name}' takes no options (given: {', '.join(given)})")
        return cls()

    def supports(self, action: Action) -> bool:
        return all(step.primitive in self.primitives for step in action.steps)

    def setup(self, cell: Cell) -> None:
        """Connect to (or build) the world; called once before the first action."""
        self.cell = cell

    def load_device(self, pack: Pack, parts: Sequence[PartInstance]) -> None:
        """Hand the back-end the device about to be taken apart; called at the start of every run.
        A back-end with a truth of its own (a simulator built from a device model, real arms) may
        check the parts against it; the kinematic one takes them as the truth."""
        self.device = Device(pack, tuple(parts))

    def shutdown(self) -> None:
        """Stop the arms and disconnect; safe to call twice."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()

    def execute(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        """Run ``action`` on ``arm`` from ``start_pose``, starting at ``start_time`` on the run's
        clock (seconds); never raises for a failed action."""
        if self.cell is None:
            raise EgrapError(f"executor '{self.name}' was not set up; call setup(cell) first")
        if self.device is None:
            raise EgrapError(f"executor '{self.name}' has no device; call load_device(pack, parts) "
                             f"before running {action.id}")
        if not self.supports(action):
            missing = sorted({s.primitive for s in action.steps} - self.primitives)
            raise UnsupportedAction(f"executor '{self.name}' cannot run {', '.join(missing)} "
                                    f"(action {action.id})")
        return self._execute(arm, action, start_pose, start_time)

    @abstractmethod
    def _execute(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        """The back-end's own run of a supported action."""
