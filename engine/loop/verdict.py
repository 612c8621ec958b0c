"""Whether a teardown emptied the device, asked of the world, not of what the run believed.

An executor that knows its device's truth (``KnowsTruth``: the sim's bodies, the kinematic
executor's device) says which parts are still not in a bin at the end; any such part makes the run
incomplete, whatever the scans saw and whatever the audit says. An executor without one (a real
cell) has no truth to ask: the verdict falls back to the pack's own expectations, and a label seen
fewer times than its ``expected_count`` fails it.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from engine.loop.expectations import shortfalls
from engine.pack.model import Pack
from engine.scene.model import PartInstance

NO_TRUTH = "no ground truth: the pack's expected counts against the parts the scans saw"


@dataclass(frozen=True)
class PartLeft:
    """A part of the device the world still holds outside every bin."""

    part: str   # the world's own id (a device model's), not a perceived one
    label: str
    where: str  # e.g. "in the device", "on the tool of arm 'left'", "in no bin"

    def format(self) -> str:
        return f"{self.part} ({self.label}) {self.where}"


@dataclass(frozen=True)
class DeviceTruth:
    """What the world holds at the end: how many parts its device had, and those left."""

    source: str                   # whose truth it is, labelled (never perception)
    parts: int
    left: tuple[PartLeft, ...]
    instances: tuple[PartInstance, ...] = ()  # the device's parts as loaded, under the world's ids (the audit's truth)


@runtime_checkable
class KnowsTruth(Protocol):
    """An executor that knows its device's truth (a simulator; a real cell does not)."""

    def device_truth(self) -> DeviceTruth:
        """The device's parts as the world has them now, and those left outside every bin."""
        ...


@dataclass(frozen=True)
class Verdict:
    """Whether the device is empty: by the world's count where there is a truth, else by the
    pack's expected counts; ``failures`` say why not, one line each."""

    source: str
    failures: tuple[str, ...]
    truth: DeviceTruth | None = None

    @property
    def passed(self) -> bool:
        return not self.failures

    def stop_reason(self) -> str:
        """Why the arms are stopped when the device is not empty, in one line."""
        return f"the device is not empty ({self.source}): {'; '.join(self.failures)}"

    def summary(self) -> str:
        if self.truth is not None:
            left = len(self.truth.left)
            return f"{left} of {self.truth.parts} parts left ({self.truth.source})"
        return f"{'passed' if self.passed else 'failed'} ({self.source})"


def judge(executor: object, pack: Pack, seen: Iterable[PartInstance], device: str | None = None) -> Verdict:
    """The verdict on the device ``executor`` worked on, the run having seen ``seen``; with no truth,
    by the counts ``pack`` expects of ``device`` (a device family; None: its default counts)."""
    if isinstance(executor, KnowsTruth):
        truth = executor.device_truth()
        return Verdict(truth.source, tuple(f"left: {p.format()}" for p in truth.left), truth)
    return Verdict(NO_TRUTH, tuple(s.format() for s in shortfalls(pack, device, seen)))
