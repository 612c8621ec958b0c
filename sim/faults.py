"""Faults the paper saw, injected at seeded rates (``--fault vacuum_leak=0.2``)."""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from engine.fault_rates import parse_rates

FAULTS: dict[str, str] = {
    "vacuum_leak": "per vacuum pick: the seal leaks and the part slips back during the lift",
    "dim_light": "per fine alignment: the micro-camera's light dims, frames too dark to find the recess",
    "screw_not_out": "per unscrew: the last thread stays engaged, the screw stays in what it holds",
    "missing_screw": "per screw of the model, at setup: the screw is absent from the device",
    "reflections": "per rendered frame: a specular flare saturates the image and blanks depth on metal",
}


@dataclass(frozen=True)
class SimFaults:
    """Probability of each fault per occasion (see FAULTS); absent names never happen."""

    rates: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    @staticmethod
    def parse(items: Iterable[str]) -> SimFaults:
        """From ``["vacuum_leak=0.1", ...]``; a usage error names the valid faults."""
        return SimFaults(MappingProxyType(parse_rates(items, list(FAULTS))))

    def rate(self, name: str) -> float:
        if name not in FAULTS:
            raise KeyError(f"unknown sim fault '{name}'")
        return float(self.rates.get(name, 0.0))


class FaultDice:
    """Seeded draws of the configured faults; one stream per world, so a run is reproducible."""

    def __init__(self, faults: SimFaults, rng: np.random.Generator):
        self.faults, self.rng = faults, rng
        self.struck: list[tuple[str, str]] = []  # (fault, where) in the order they happened

    def roll(self, name: str, where: str) -> bool:
        rate = self.faults.rate(name)
        if rate > 0 and self.rng.random() < rate:
            self.struck.append((name, where))
            return True
        return False
