"""Detector back-ends by name: the built-ins plus plugins from the ``egrap.detectors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not a Detector subclass is
reported in ``problems``; it is never dropped in silence."""
from __future__ import annotations

from collections.abc import Iterable
from importlib.metadata import EntryPoint

from engine.protocols.perception import Detector
from engine.protocols.plugins import Plugins, load_plugins

ENTRY_POINT_GROUP = "egrap.detectors"
DEFAULT_DETECTOR = "torch"
BUILTIN = {"torch": "egrap.perception.torch_detector:TorchDetector",  # imported when asked for (torch, OpenCV)
           "onnx": "egrap.perception.onnx_detector:OnnxDetector",
           "oracle": "egrap.perception.oracle:OracleDetector"}


class DetectorRegistry(Plugins[Detector]):
    """The detectors by name (``get``), where each came from, and the plugins refused."""

    @property
    def detectors(self) -> dict[str, type[Detector]]:
        return self.found


def load_detector_registry(plugins: Iterable[EntryPoint] | None = None) -> DetectorRegistry:
    found: Plugins[Detector] = load_plugins("detector", Detector, "a Detector", BUILTIN, ENTRY_POINT_GROUP, plugins)
    return DetectorRegistry(found.kind, found.entries, found.origins, found.problems)
