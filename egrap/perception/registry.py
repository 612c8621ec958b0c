"""Detector back-ends by name: the built-ins plus plugins from the ``egrap.detectors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not a Detector subclass is
reported in ``problems``; it is never dropped in silence."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint

from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.oracle import OracleDetector
from egrap.perception.torch_detector import TorchDetector
from engine.errors import UsageError
from engine.perception import Detector
from engine.plugins import load_plugins
from engine.suggest import did_you_mean

ENTRY_POINT_GROUP = "egrap.detectors"
DEFAULT_DETECTOR = "torch"
BUILTIN: dict[str, type[Detector]] = {"torch": TorchDetector, "onnx": OnnxDetector, "oracle": OracleDetector}


@dataclass
class DetectorRegistry:
    detectors: dict[str, type[Detector]] = field(default_factory=dict)
    origins: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def get(self, name: str) -> type[Detector]:
        if name not in self.detectors:
            raise UsageError(f"no detector '{name}'{did_you_mean(name, self.detectors)} "
                             f"(available: {', '.join(sorted(self.detectors))})")
        return self.detectors[name]


def load_detector_registry(plugins: Iterable[EntryPoint] | None = None) -> DetectorRegistry:
    found = load_plugins("detector", Detector, "a Detector", BUILTIN, ENTRY_POINT_GROUP, plugins)
    return DetectorRegistry(found.found, found.origins, found.problems)
