"""Detector back-ends by name: the built-ins plus plugins from the ``egrap.detectors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not a Detector subclass is
reported in ``problems``; it is never dropped in silence."""
from __future__ import annotations

from collections.abc import Iterable
from importlib.metadata import EntryPoint

from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.oracle import OracleDetector
from egrap.perception.torch_detector import TorchDetector
from engine.perception import Detector
from engine.plugins import Plugins, load_plugins

ENTRY_POINT_GROUP = "egrap.detectors"
DEFAULT_DETECTOR = "torch"
BUILTIN: dict[str, type[Detector]] = {"torch": TorchDetector, "onnx": OnnxDetector, "oracle": OracleDetector}


class DetectorRegistry(Plugins[Detector]):
    """The detectors by name (``get``), where each came from, and the plugins refused."""

    @property
    def detectors(self) -> dict[str, type[Detector]]:
        return self.found


def load_detector_registry(plugins: Iterable[EntryPoint] | None = None) -> DetectorRegistry:
    found = load_plugins("detector", Detector, "a Detector", BUILTIN, ENTRY_POINT_GROUP, plugins)
    return DetectorRegistry(found.kind, found.found, found.origins, found.problems)
